"""``time_limit`` bounds every solve, the first included, on the back ends whose solver has no
time limit of its own (ProxQP and PIQP, directly and through qpsolvers): their iteration cap is
sized from it (solvers.base.QPBackend._capped_solve), the first solve's after a run of one
iteration has measured the pace.

The problems cannot be solved to the tolerance asked (1e-300) and the plain cap is a million
iterations, so a solve that ignored the limit would run for minutes: the tests ending at all,
with ``TIME_LIMIT``, is the check. No wall-clock time is asserted tightly.
"""

import numpy as np
import pytest

import solvers
from solvers import Status

CAPPED = [n for n in ("proxqp", "piqp", "qpsolvers:proxqp", "qpsolvers:piqp")
          if n in solvers.available()]
HUGE_CAP = 10**6


def hard_qp(n=150, m=100, seed=0):
    """A dense random QP (P (n, n) positive definite, A (m, n)) with boxes on z and A z."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    P = M @ M.T + 1e-3 * np.eye(n)
    A = rng.standard_normal((m, n))
    return dict(P=P, q=rng.standard_normal(n), A=A, l=-np.ones(m), u=np.ones(m),
                lb=np.full(n, -0.1), ub=np.full(n, 0.1))


@pytest.mark.parametrize("name", CAPPED)
@pytest.mark.parametrize("size", [(150, 100), (300, 200)])
def test_the_first_solve_and_the_next_stop_at_the_time_limit(name, size):
    qp = solvers.get(name, tol=1e-300, max_iter=HUGE_CAP, time_limit=0.2)
    qp.setup(**hard_qp(*size))
    for _ in range(2):  # the first solve (no pace known yet) and one after it
        res = qp.solve()
        assert res.status is Status.TIME_LIMIT, res.status
        assert res.iterations < HUGE_CAP  # (-1: qpsolvers does not tell)
        assert res.x.shape == (size[0],)


@pytest.mark.parametrize("name", CAPPED)
@pytest.mark.parametrize("seed", [0, 1])
def test_a_time_limit_that_is_long_enough_changes_no_answer(name, seed):
    problem = hard_qp(seed=seed)
    plain, timed = solvers.get(name), solvers.get(name, time_limit=30.0)
    for qp in (plain, timed):
        qp.setup(**problem)
    for _ in range(2):
        a, b = plain.solve(), timed.solve()
        assert a.status is b.status is Status.SOLVED
        np.testing.assert_allclose(b.x, a.x, atol=1e-6)


@pytest.mark.parametrize("name", CAPPED)
def test_a_solve_that_reaches_the_plain_cap_in_time_is_max_iter_not_time_limit(name):
    qp = solvers.get(name, tol=1e-300, max_iter=3, time_limit=30.0)
    qp.setup(**hard_qp())
    res = qp.solve()
    assert res.status is not Status.TIME_LIMIT and not res.status.ok
