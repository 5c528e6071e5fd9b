"""Work bounds of the state gates (issue 23, class 7): settings whose filtered input would
take unbounded work are refused at construction (horizon, ``n * horizon``) or at binding
(the product with the state size), with a one-line ArgumentError naming the limit; settings
at the limits bind and filter one input within the deadline.

Every case is counted (:mod:`tests.cases`); the table closes the run.
"""

import numpy as np
import pytest

from mpc_koopman import gating
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.shared.safety import (
    MAX_FILTER_ENTRIES,
    MAX_GATE_HORIZON,
    MAX_SAMPLED_HOLDS,
    MAX_SAMPLED_WORK,
    SafetyFilter,
    SampledFilter,
)
from tests.cases import Cases

CASES = Cases("shared: state gate limits")
run_case, _refused = CASES.run, CASES.refused
_report_cases = CASES.fixture()


class _Model:
    """A stable model x+ = A x + B u with nx states and nu inputs."""

    def __init__(self, nx, nu, seed=0):
        rng = np.random.default_rng(seed)
        self.A = 0.95 * np.eye(nx) + 0.01 * rng.normal(size=(nx, nx))
        self.B = 0.1 * rng.normal(size=(nx, nu))
        self.c = np.zeros(nx)


def _safe_set(nx, m=4):
    """m rows bounding the first states (cycling through them when m > 2 nx)."""
    E = np.eye(nx)[np.arange(m // 2) % nx]
    H = np.vstack([E, -E])
    return H, np.full(len(H), 0.1)


def _bind(gate, nx, nu, m=4):
    return gate.bind(_Model(nx, nu), _safe_set(nx, m), -np.ones(nu), np.ones(nu))


@pytest.mark.parametrize(
    "spec, match",
    [
        # the issue's examples
        ("safety-filter:horizon=1000", f"must be <= MAX_GATE_HORIZON = {MAX_GATE_HORIZON}"),
        ("sampled-filter:n=10000000", f"more than MAX_SAMPLED_HOLDS = {MAX_SAMPLED_HOLDS}"),
        # variants: other horizons, other options alongside, the product of n and horizon
        (f"safety-filter:horizon={MAX_GATE_HORIZON + 1}", "MAX_GATE_HORIZON"),
        ("safety-filter:horizon=10000,weight=0.1,penalty=10", "MAX_GATE_HORIZON"),
        (f"sampled-filter:horizon={MAX_GATE_HORIZON + 1}", "MAX_GATE_HORIZON"),
        ("sampled-filter:n=1,horizon=5000", "MAX_GATE_HORIZON"),
        (f"sampled-filter:n={MAX_SAMPLED_HOLDS + 1},horizon=1", "MAX_SAMPLED_HOLDS"),
        (f"sampled-filter:n={MAX_SAMPLED_HOLDS // 30 + 1}", "MAX_SAMPLED_HOLDS"),
        ("sampled-filter:n=40000,horizon=30,seed=3", "MAX_SAMPLED_HOLDS"),
        (f"sampled-filter:n=5001,horizon={MAX_GATE_HORIZON}", "MAX_SAMPLED_HOLDS"),
        ("sampled-filter:n=100000000000", "MAX_SAMPLED_HOLDS"),
    ],
)
def test_a_setting_beyond_the_work_bound_is_refused_at_construction(spec, match):
    _refused(lambda: gating.get(spec), ArgumentError, match)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: SafetyFilter(horizon=1000), "MAX_GATE_HORIZON"),
        (lambda: SampledFilter(n=10_000_000), "MAX_SAMPLED_HOLDS"),
        (lambda: SampledFilter(n=10, horizon=MAX_GATE_HORIZON * 2), "MAX_GATE_HORIZON"),
        (lambda: SafetyFilter(horizon=10**9), "horizon"),
        (lambda: SampledFilter(n=0), "`n == 0`, must be >= 1"),
    ],
)
def test_the_classes_refuse_as_the_specs_do(make, match):
    _refused(make, ArgumentError, match)


@pytest.mark.parametrize(
    "gate, nx, nu, m, match",
    [
        # the QP filter: its matrices grow with the horizon squared times nx, nu and m
        (SafetyFilter(horizon=MAX_GATE_HORIZON), 60, 10, 4, "MAX_FILTER_ENTRIES"),
        (SafetyFilter(horizon=100), 8, 2, 400, "MAX_FILTER_ENTRIES"),
        # the sampled filter: n * horizon * nx * (nx + m)
        (SampledFilter(n=MAX_SAMPLED_HOLDS // 30, horizon=30), 40, 2, 4, "MAX_SAMPLED_WORK"),
        (SampledFilter(n=1000, horizon=100), 10, 1, 2000, "MAX_SAMPLED_WORK"),
    ],
)
def test_a_binding_beyond_the_work_bound_is_refused_before_anything_is_built(gate, nx, nu, m,
                                                                              match):
    _refused(lambda: _bind(gate, nx, nu, m), ArgumentError, match)


@pytest.mark.parametrize(
    "gate, nx, nu",
    [
        (SafetyFilter(horizon=MAX_GATE_HORIZON), 6, 2),
        (SafetyFilter(horizon=50), 12, 3),
        (SampledFilter(n=MAX_SAMPLED_HOLDS // 30, horizon=30), 6, 2),
        (SampledFilter(n=MAX_SAMPLED_HOLDS // MAX_GATE_HORIZON, horizon=MAX_GATE_HORIZON), 6, 2),
        (SampledFilter(n=1, horizon=MAX_GATE_HORIZON), 30, 2),
    ],
)
def test_a_gate_at_its_limits_binds_and_filters_within_the_deadline(gate, nx, nu):
    """One filtered input at the limit finishes under the hang deadline, in the box."""
    bound = _bind(gate, nx, nu)
    X = np.full((1, nx), 1.0)  # outside the safe set: the input is filtered
    u = np.ones((1, nu))
    run_case(lambda: bound.apply(u, u, X)[0],
             ok=lambda out: np.isfinite(out).all() and np.abs(out).max() <= 1.0)


def test_the_limits_are_consistent():
    """The default settings sit far inside the bounds."""
    assert SafetyFilter().horizon * 10 <= MAX_GATE_HORIZON
    sampled = SampledFilter()
    assert sampled.n * sampled.horizon * 3 <= MAX_SAMPLED_HOLDS
    assert sampled.n * sampled.horizon * 6 * (6 + 4) <= MAX_SAMPLED_WORK
    assert MAX_FILTER_ENTRIES >= 20 * 6 * 20 * 2 + 20 * 4 * (20 * 2 + 4)


@pytest.mark.parametrize("gate", ["safety-filter:horizon=1000", "sampled-filter:n=10000000"])
def test_the_study_refuses_the_issue_examples_before_flying(tmp_path, capsys, gate):
    from mpc_koopman.cli import main

    out = tmp_path / "study"
    code = run_case(lambda: main(["study", "--participants", "1", "--trials", "1",
                                  "--observed", "2", "--general", "1", "--max-training", "2",
                                  "--gate", gate, "--no-progress", "--out", str(out)]))
    assert code == ("accepted", 2)
    err = capsys.readouterr().err
    assert "MAX_GATE_HORIZON" in err or "MAX_SAMPLED_HOLDS" in err
    assert not list(out.rglob("*.npz")) if out.exists() else True
