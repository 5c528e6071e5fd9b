"""``mpc-koopman bench edmd``: the chunked EDMD fit against the materialise-and-lstsq floor.

Data: 1,000,000 transitions of an 8-dimensional z = [x (6), u (2)] from a stable random
linear system with noise, in 1,000 episodes. For each basis (``linear``, ``poly:degree=3``
with 165 features) the fit is timed and its peak traced memory measured, beside the floor
measured in the same run: lift every pair once and call one ``numpy.linalg.lstsq`` for the
whole operator. Reported as ratios (time: fit / floor, memory: fit / floor).
"""

from __future__ import annotations

import argparse
import functools
import gc
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mpc_koopman.models.basis import Basis
from mpc_koopman.models.basis import get as get_basis
from mpc_koopman.models.edmd import EDMD


def make_data(
    n_samples: int, n_episodes: int, seed: int = 0, nx: int = 6, nu: int = 2
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Episodes of a stable random linear system with process noise, simulated in a batch."""
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.05 * rng.standard_normal((nx, nx))
    A *= 0.98 / max(abs(np.linalg.eigvals(A)))
    B = 0.2 * rng.standard_normal((nx, nu))
    T = n_samples // n_episodes
    X = np.empty((n_episodes, T + 1, nx))
    U = rng.uniform(-1, 1, (n_episodes, T, nu))
    X[:, 0] = rng.standard_normal((n_episodes, nx))
    for t in range(T):
        X[:, t + 1] = X[:, t] @ A.T + U[:, t] @ B.T + 0.01 * rng.standard_normal((n_episodes, nx))
    return [(X[k], U[k]) for k in range(n_episodes)]


def floor_fit(episodes: Sequence[tuple[np.ndarray, np.ndarray]], basis: Basis) -> np.ndarray:
    """The floor: materialise every lifted pair, one lstsq for the whole operator."""
    basis = basis.fit(np.hstack([episodes[0][0][:-1], episodes[0][1]]))
    Psi = np.vstack([basis.transform(np.hstack([X[:-2], U[:-1]])) for X, U in episodes])
    Psi_next = np.vstack([basis.transform(np.hstack([X[1:-1], U[1:]])) for X, U in episodes])
    result: np.ndarray = np.linalg.lstsq(Psi, Psi_next, rcond=None)[0]
    return result


def _measure(fn: Callable[[], object], repeats: int) -> tuple[float, int]:
    """(median seconds, peak traced bytes): time without tracing, memory in a traced run."""
    times = []
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    gc.collect()
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return float(np.median(times)), peak


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``bench edmd``: EDMD's fit time and peak memory against the floor (one lstsq on every
    lifted pair), for the linear and the cubic basis; ``args.quick`` makes it smaller."""
    n = 50_000 if args.quick else 1_000_000
    episodes = make_data(n, n // 1000)
    repeats = 1 if args.quick else 3
    rows: list[dict[str, Any]] = []
    for spec in ("linear", "poly:degree=3"):
        t_fit, m_fit = _measure(functools.partial(EDMD(spec).fit, episodes), repeats)
        floor = functools.partial(floor_fit, episodes, get_basis(spec))
        t_floor, m_floor = _measure(floor, repeats)
        rows.append(
            {
                "basis": spec,
                "features": get_basis(spec).fit(np.zeros((1, 8))).n_features,
                "samples": n,
                "fit_s": t_fit,
                "floor_s": t_floor,
                "time_ratio": t_fit / t_floor,
                "fit_peak_mb": m_fit / 2**20,
                "floor_peak_mb": m_floor / 2**20,
                "memory_ratio": m_fit / m_floor,
            }
        )
    print(f"EDMD fit on {n:,} samples of z in R^8 (median of {repeats}; floor = one lstsq)")
    print(
        f"{'basis':16s} {'m':>4s} {'fit s':>8s} {'floor s':>8s} {'time x':>7s} "
        f"{'fit MB':>8s} {'floor MB':>9s} {'mem x':>6s}"
    )
    for r in rows:
        print(
            f"{r['basis']:16s} {r['features']:4d} {r['fit_s']:8.2f} {r['floor_s']:8.2f} "
            f"{r['time_ratio']:7.2f} {r['fit_peak_mb']:8.1f} {r['floor_peak_mb']:9.1f} "
            f"{r['memory_ratio']:6.3f}"
        )
    print("targets: time x <= 1.5, mem x < 0.5")
    return {"rows": rows}
