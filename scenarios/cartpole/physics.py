"""The cart-pole's physics on pymunk: a cart on a rail with end stops, a rod on a pin joint.

The model
---------
The cart is a body of mass ``CART_MASS`` that cannot turn (infinite moment), held on the
rail by a :class:`~pymunk.GrooveJoint` to the static body: the groove keeps its origin on
``y = 0`` and its ends, at ``x = +-STOP_X``, are the end stops (Chipmunk's groove is
one-sided at its ends: it stops the cart and lets it leave again). The pole is a uniform rod
(mass ``POLE_MASS``, moment ``m (2 l)^2 / 12`` about its centre) pinned at its lower end to
the cart's origin by a :class:`~pymunk.PivotJoint`; gravity pulls both down; the input is a
horizontal force on the cart. These are the bodies Florian's equations describe, so
pymunk's motion is theirs up to its integration error. Nothing collides: the bodies have no
shapes.

Reading Chipmunk's step as a leapfrog
-------------------------------------
One ``env.step`` of ``DT`` is ``substeps`` pymunk steps of ``h = DT / substeps``. A Chipmunk
step first moves the bodies with the velocities they have (a drift), then adds gravity and
forces and solves the joints on the velocities (a kick). Read with the positions one drift
ahead, as the lander reads it, that is symplectic Euler, a first-order method; this module
reads it as the leapfrog (Stormer-Verlet) it also is, which is second order:

* the velocities Chipmunk holds are taken as half-step velocities, ``v(t - h/2)``; a state
  is reported with the positions one drift ahead (``x + h v``, ``theta + h omega``) and the
  velocities half a kick ahead, ``v + (h/2) a``, with ``a`` the acceleration of the last
  substep (hence ``substeps >= 2``);
* a reset puts the bodies there: the velocities half a kick behind the start's, with the
  acceleration of one probing pymunk step from the start, and the positions one drift behind;
* the input is constant over a step, so the kick that straddles the boundary of two steps
  takes the mean of their forces (half of it falls in each).
* The pin corrects its whole position error at each substep (``error_bias = 0``):
  Chipmunk's default leaves 10 % of it every 1/60 s, and that lag is a first-order error.
  The rail keeps the default; it has no drift to correct along its straight groove, and at
  an end stop a whole correction would be a bounce (see below).

With these, the error against Florian's equations falls as ``h^2``
(tests/scenarios/test_cartpole_physics.py has the figures; docs/cartpole.md the table). Chipmunk's
solve of the two joints has converged by ``constants.ITERATIONS`` (docs/cartpole.md).

An end stop is a hard, inelastic stop: the substep in which the cart reaches it ends with
the cart's speed into it gone. The cart may have gone ``v h`` (a few millimetres) past it in
that substep's drift, and the rail's default correction takes that out over about 0.1 s
(correcting it in one substep would push the cart back at the speed it came with). The
half-kick reading assumes smooth motion, so the velocity reported for the step of an impact
is off by up to half the speed the impact took away; :attr:`CartPolePhysics.at_stop` says
when a stop acted.
"""

from __future__ import annotations

import math
from typing import Any

import pymunk

from mpc_koopman.core.validation import check_scalar
from scenarios.cartpole.constants import (
    CART_MASS,
    DT,
    GRAVITY,
    ITERATIONS,
    MAX_ITERATIONS,
    MAX_SUBSTEPS,
    POLE_HALF_LENGTH,
    POLE_MASS,
    POLE_MOMENT,
    STOP_X,
    SUBSTEPS,
)

__all__ = ["CartPolePhysics"]

# m: the farthest a cart can go in one step beyond its velocity's travel, a dt^2 / 2, for
# accelerations up to 500 m/s^2 (the 10 N push plus the pull of a pole spinning at 100 rad/s).
_STOP_MARGIN = 0.1


class CartPolePhysics:
    """The pymunk world of one cart-pole, reused across episodes.

    Parameters
    ----------
    substeps : int
        pymunk steps per step of ``DT``, 2 to ``constants.MAX_SUBSTEPS`` = 1000 (the reading
        takes the last substep's acceleration; a step's cost grows with them).
    iterations : int
        Chipmunk solver iterations per pymunk step, 1 to ``constants.MAX_ITERATIONS`` = 1000.

    Raises
    ------
    ArgumentError
        ``substeps`` or ``iterations`` not an integer in its range.

    Attributes
    ----------
    space : pymunk.Space
    cart, pole : pymunk.Body
    state : tuple of float, (4,)
        ``(x, x_dot, theta, theta_dot)`` after the last step or reset: the cart's position on
        the rail (m) and velocity (m/s), the pole's angle from upright (rad, positive leaning
        toward +x, not wrapped) and its rate (rad/s).
    at_stop : bool
        An end stop acted on the cart in the last step (or the start lies at a stop).
    """

    def __init__(self, substeps: int = SUBSTEPS, iterations: int = ITERATIONS) -> None:
        check_scalar(substeps, "substeps", low=2, high=MAX_SUBSTEPS, integer=True)
        check_scalar(iterations, "iterations", low=1, high=MAX_ITERATIONS, integer=True)
        self.substeps = int(substeps)
        self.h = DT / self.substeps
        space = pymunk.Space()
        space.iterations = int(iterations)
        space.gravity = (0.0, -GRAVITY)
        self.cart = pymunk.Body(CART_MASS, math.inf)
        self.pole = pymunk.Body(POLE_MASS, POLE_MOMENT)
        space.add(self.cart, self.pole)
        self.space = space
        self.joints: list[Any] = []
        self.state = (0.0, 0.0, 0.0, 0.0)
        self.at_stop = False
        self._force = 0.0           # N, the last step's force

    def _add_joints(self):
        """(Re)create the rail and the pin. Chipmunk warm-starts a joint with the impulse it
        applied in its last step and has no way to clear it, so a reset makes new joints, and
        an episode does not depend on the ones flown before."""
        self.space.remove(*self.joints)
        rail = pymunk.GrooveJoint(self.space.static_body, self.cart, (-STOP_X, 0.0),
                                  (STOP_X, 0.0), (0.0, 0.0))
        pin = pymunk.PivotJoint(self.cart, self.pole, (0.0, 0.0), (0.0, -POLE_HALF_LENGTH))
        pin.error_bias = 0.0  # correct the whole drift at each substep (see the docstring)
        self.joints = [rail, pin]
        self.space.add(*self.joints)

    def _place(self, x, x_dot, theta, theta_dot):
        """Put the cart at ``x`` and the pole at ``theta``, pinned, with these velocities."""
        l = POLE_HALF_LENGTH
        s, c = math.sin(theta), math.cos(theta)
        cart, pole = self.cart, self.pole
        cart.position, cart.velocity = (x, 0.0), (x_dot, 0.0)
        pole.angle, pole.angular_velocity = -theta, -theta_dot   # pymunk turns anticlockwise
        pole.position = (x + l * s, l * c)
        pole.velocity = (x_dot + l * theta_dot * c, -l * theta_dot * s)

    def _read(self):
        """``(x, x_dot, theta, theta_dot)`` of the bodies as Chipmunk holds them."""
        return (self.cart.position.x, self.cart.velocity.x, -self.pole.angle,
                -self.pole.angular_velocity)

    def reset(self, state: Any) -> None:
        """Put the cart-pole at ``state`` (see :attr:`state`), with no force applied before.

        Parameters
        ----------
        state : sequence of float, (4,)
            On the rail, ``|x| <= STOP_X``.
        """
        x, x_dot, theta, theta_dot = (float(v) for v in state)
        h = self.h
        self._add_joints()
        self._place(x, x_dot, theta, theta_dot)
        self.space.step(h)                        # the probe: the start's acceleration
        _, v, _, w = self._read()
        a, alpha = (v - x_dot) / h, (w - theta_dot) / h
        v, w = x_dot - 0.5 * h * a, theta_dot - 0.5 * h * alpha
        self._place(x - h * v, v, theta - h * w, w)
        self._force = 0.0
        self.state = (x, x_dot, theta, theta_dot)
        self.at_stop = abs(x) >= STOP_X

    def step(self, force: float) -> tuple[float, float, float, float]:
        """Push the cart with ``force`` (N, along +x) for one step of ``DT``.

        Returns
        -------
        tuple of float, (4,)
            The new :attr:`state`.
        """
        cart, pole, space, h = self.cart, self.pole, self.space, self.h
        # Only a cart that may reach a stop in this step is watched (reading a position
        # costs as much as half a substep).
        watch = abs(self.state[0]) + abs(self.state[1]) * DT + _STOP_MARGIN >= STOP_X
        at_stop = False
        push = 0.5 * (self._force + force)       # the kick straddling the two steps
        last = self.substeps - 1
        for k in range(self.substeps):
            if k == last:
                v0, w0 = cart.velocity.x, -pole.angular_velocity
            cart.force = (push, 0.0)              # Chipmunk clears forces after each step
            space.step(h)
            if watch and abs(cart.position.x) >= STOP_X:
                at_stop = True
            push = force
        x, v, theta, w = self._read()
        a, alpha = (v - v0) / h, (w - w0) / h
        self._force = force
        self.at_stop = at_stop
        self.state = state = (x + h * v, v + 0.5 * h * a, theta + h * w, w + 0.5 * h * alpha)
        return state
