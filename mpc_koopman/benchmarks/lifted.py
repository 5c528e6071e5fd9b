"""The lifted MPC's time per step against the number of basis functions (part of ``bench
mpc``): Korda and Mezic's Van der Pol oscillator, thin-plate RBF lifts of 10 to 200
functions, N = 30, the input box, DAQP on the condensed QP; the median over the calls of a
closed loop, each size in the same process."""

from __future__ import annotations

import time
from collections.abc import Iterable

import numpy as np

from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.control.mpc.lifted import LiftedMPC
from mpc_koopman.models.lifted import fit_lifted

__all__ = ["lifted_times", "SIZES"]

SIZES = (10, 50, 100, 200)


def lifted_times(
    sizes: Iterable[int] = SIZES, calls: int = 200, solver: str = "daqp"
) -> tuple[dict[int, float], float]:
    """``{n_centers: median seconds per control()}`` and the largest over the smallest."""
    data = van_der_pol.episodes(n=200, T=100, seed=0)
    out: dict[int, float] = {}
    for n in sizes:
        model = fit_lifted(data, f"rbf:n_centers={n},kind=thinplate", dt=van_der_pol.DT)
        ctrl = LiftedMPC(model, np.eye(2), 0.1 * np.eye(1), 30, -1.0, 1.0, solver=solver,
                         form="condensed")
        x, times = np.array([0.8, -0.6]), list[float]()
        for _ in range(calls):
            t0 = time.perf_counter()
            u = ctrl.control(x, np.zeros(2))
            times.append(time.perf_counter() - t0)
            x = van_der_pol.step(x, u)
        out[n] = float(np.median(times[10:]))
    return out, max(out.values()) / min(out.values())
