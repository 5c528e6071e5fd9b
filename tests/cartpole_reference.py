"""The analytic cart-pole the pymunk one is measured against, and the table of its match.

Florian's equations (R. V. Florian, *Correct equations for the dynamics of the cart-pole
system*, 2007), in the frictionless form Gymnasium's ``CartPole`` integrates: with
``M = m_c + m_p``, ``temp = (F + m_p l theta_dot^2 sin theta) / M``,

    theta_ddot = (g sin theta - cos theta temp) / (l (4/3 - m_p cos^2 theta / M))
    x_ddot     = temp - m_p l theta_ddot cos theta / M

integrated here with classical RK4 at ``dt / 50``, the force held over each step. Written
from the equations, independently of ``scenarios.cartpole``; only the constants are shared.

``python -m tests.cartpole_reference`` prints the table of docs/cartpole.md.
"""

import math
import time

import numpy as np

from scenarios.cartpole.constants import (
    CART_MASS,
    DT,
    FORCE_MAG,
    GRAVITY,
    POLE_HALF_LENGTH,
    POLE_MASS,
)
from scenarios.cartpole.physics import CartPolePhysics

#: The acceptance check's starts: uniform in these half-widths about 0, and its input.
NEAR_UPRIGHT = np.array([0.5, 0.3, 0.2, 0.3])
#: Starts anywhere a swing-up goes: [-0.5, 0.5] m, +-2 m/s, any angle, +-5 rad/s.
WIDE = np.array([0.5, 2.0, math.pi, 5.0])


def florian(s, force):
    """``ds/dt`` of the state ``s = [x, x_dot, theta, theta_dot]`` under ``force`` (N)."""
    _, x_dot, theta, theta_dot = s
    sin, cos = math.sin(theta), math.cos(theta)
    m, l, M = POLE_MASS, POLE_HALF_LENGTH, CART_MASS + POLE_MASS
    temp = (force + m * l * theta_dot**2 * sin) / M
    theta_ddot = (GRAVITY * sin - cos * temp) / (l * (4.0 / 3.0 - m * cos**2 / M))
    return np.array([x_dot, temp - m * l * theta_ddot * cos / M, theta_dot, theta_ddot])


def rk4_step(s, force, dt=DT, n=50):
    """The state ``dt`` later under a held ``force``: ``n`` RK4 steps."""
    h = dt / n
    for _ in range(n):
        k1 = florian(s, force)
        k2 = florian(s + 0.5 * h * k1, force)
        k3 = florian(s + 0.5 * h * k2, force)
        k4 = florian(s + h * k3, force)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return s


def inputs(trial, amplitude, steps):
    """The acceptance check's inputs: ``amplitude * sin(0.7 k + trial)`` at step ``k``."""
    return amplitude * np.sin(0.7 * np.arange(steps) + trial)


def worst_error(physics, half_widths, amplitude, n_starts=20, seconds=1.0, seed=7):
    """The largest |pymunk - analytic| per state entry over ``seconds`` from ``n_starts``
    random starts (uniform within ``+-half_widths``), under :func:`inputs`.

    Returns
    -------
    ndarray, (4,)
        m, m/s, rad, rad/s.
    """
    rng = np.random.default_rng(seed)
    worst = np.zeros(4)
    steps = int(round(seconds / DT))
    for trial in range(n_starts):
        s = rng.uniform(-half_widths, half_widths)
        physics.reset(s)
        for u in inputs(trial, amplitude, steps):
            got = np.array(physics.step(u * FORCE_MAG))
            s = rk4_step(s, u * FORCE_MAG)
            worst = np.maximum(worst, np.abs(got - s))
    return worst


def table():
    """Rows (substeps, iterations, error near upright (4,), error wide (4,), us per step)."""
    rows = []
    for substeps, iterations in ((2, 5), (5, 5), (10, 1), (10, 5), (10, 10), (20, 5), (40, 5)):
        physics = CartPolePhysics(substeps, iterations)
        near = worst_error(physics, NEAR_UPRIGHT, 0.5)
        wide = worst_error(physics, WIDE, 1.0, seed=3)
        physics.reset([0.0, 0.0, 0.05, 0.0])
        t0 = time.perf_counter()
        for _ in range(2000):
            physics.step(0.0)
        rows.append((substeps, iterations, near, wide, (time.perf_counter() - t0) / 2000 * 1e6))
    return rows


if __name__ == "__main__":
    print("| substeps | iterations | near upright: x, x_dot, theta, theta_dot | "
          "wide: x, x_dot, theta, theta_dot | us/step |\n|---|---|---|---|---|")
    for substeps, iterations, near, wide, us in table():
        fmt = ", ".join
        print(f"| {substeps} | {iterations} | {fmt(f'{e:.1e}' for e in near)} | "
              f"{fmt(f'{e:.1e}' for e in wide)} | {us:.0f} |")
