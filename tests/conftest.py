"""Shared fixtures: seeded generators and known systems; hypothesis' profiles.

Property tests (hypothesis) run under one of two profiles registered here. ``ci``, selected
when the environment variable ``CI`` is set to anything but ``""``, ``0`` or ``false`` (.ci/run
exports ``CI=true``, as most CI services do): derandomised, so every run draws the same
examples and no submission fails or lands by chance; no example database (nothing carried over
from an earlier run); a failure prints the blob that reproduces it. ``dev``, the default
elsewhere: random draws (finding new failures), without a database either, so that a run here
does not depend on files left by an earlier one. A draw that once failed is kept as an explicit
case beside its test (e.g. the dt cases of tests/core/test_file_fuzz.py). Another profile
can be chosen with ``--hypothesis-profile``.
"""

import os

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", database=None)
settings.load_profile(
    "ci" if os.environ.get("CI", "").strip().lower() not in ("", "0", "false") else "dev"
)

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def random_affine_system(rng, nx=6, nu=2, rho=0.97):
    """A stable affine system (A, B, c) with spectral radius ``rho``."""
    A = np.eye(nx) + 0.05 * rng.standard_normal((nx, nx))
    A *= rho / max(abs(np.linalg.eigvals(A)))
    B = 0.1 * rng.standard_normal((nx, nu))
    c = 0.05 * rng.standard_normal(nx)
    return A, B, c


def simulate_episodes(step, rng, nx, nu, n_episodes=5, T=60):
    """Episodes (X, U) of ``step(x, u)`` from random starts under uniform random inputs."""
    episodes = []
    for _ in range(n_episodes):
        X = np.zeros((T + 1, nx))
        U = rng.uniform(-1, 1, (T, nu))
        X[0] = rng.standard_normal(nx)
        for t in range(T):
            X[t + 1] = step(X[t], U[t])
        episodes.append((X, U))
    return episodes


def pytest_sessionfinish(session):
    """On an xdist worker: hand the hardening counts to the controller, which prints them."""
    from tests import tally

    if hasattr(session.config, "workeroutput"):
        session.config.workeroutput["tally"] = tally.dump()


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """On the xdist controller: add a finished worker's hardening counts."""
    from tests import tally

    tally.merge(getattr(node, "workeroutput", {}).get("tally", {}))


def pytest_terminal_summary(terminalreporter):
    """The hardening suites' case counts (tests/tally.py), when any ran."""
    from tests.tally import table

    lines = table()
    if lines:
        terminalreporter.section("hardening cases")
        for line in lines:
            terminalreporter.write_line(line)


# tests/data holds golden files and the script that makes them (make_golden.py), no tests;
# --doctest-modules would otherwise import that script as a top-level module.
collect_ignore = ["data"]
