"""The rowqp back end (solvers/rowqp_backend.py): the MPC's stage path (the Riccati interior
point, the exact polish, DAQP warm and last) on random state-bounded MPC problems of fixed
seeds against the cvxpy + Clarabel reference and the KKT conditions, cold and warm; the
polish on random QPs with soft and hard rows (from the reference's active set: the exact
answer; from a wrong one: a refusal or the exact answer, never another); the fallbacks and
the refusals."""

import cvxpy as cp
import numpy as np
import pytest

import solvers
from mpc_koopman.control.mpc import MPC
from mpc_koopman.models.linear import LinearModel
from solvers import Status
from solvers.rowqp_backend import kkt_residual, polish

SEEDS = [0, 1, 2]
KINDS = ["inside", "saturated", "outside", "open-sides"]
#: |u - u_ref| allowed against Clarabel at 1e-10 on these problems.
REF_TOL = 1e-5
#: The KKT residual allowed at a rowqp answer (an exact active-set point), relative.
KKT_TOL = 1e-7


def stage_problem(kind, seed):
    """(model, MPC keyword arguments, states (k, nx), reference (nx,)) of a random
    state-bounded MPC; outside the box and saturated: a reference beyond a state bound, so
    that a bound binds all along a closed loop (as the lander's flight box does)."""
    rng = np.random.default_rng(seed)
    nx, nu = 4, 2
    A = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
    A *= 0.98 / max(1.0, np.abs(np.linalg.eigvals(A)).max())
    B = 0.3 * rng.standard_normal((nx, nu))
    model = LinearModel(A, B, c=0.01 * rng.standard_normal(nx), dt=0.1)
    lo, hi = -np.full(nx, 1.0), np.full(nx, 1.0)
    scale = {"inside": 0.2, "saturated": 3.0, "outside": 1.5, "open-sides": 1.5}[kind]
    if kind == "open-sides":
        lo[0], hi[1] = -np.inf, np.inf
    states = scale * rng.uniform(-1, 1, (3, nx))
    kw = dict(Q=np.diag(rng.uniform(0.5, 2, nx)), R=np.eye(nu), horizon=10, u_min=-1.0,
              u_max=1.0, x_min=lo, x_max=hi, slack_weight=50.0)
    goal = np.zeros(nx)
    if kind in ("outside", "saturated"):
        goal[2] = 1.4
    return model, kw, states, goal


def along(mpc, model, states, goal, steps=2):
    """Each state and a closed loop of ``steps`` calls from it towards ``goal``: the
    inputs."""
    out = []
    for x in states:
        mpc.reset()
        for _ in range(steps):
            u = mpc.control(x, goal)
            assert mpc.status is Status.SOLVED, mpc.status
            out.append(u)
            x = model.step(x, u)
    return np.array(out)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", KINDS)
def test_the_stage_path_equals_the_reference_cold_and_warm(kind, seed):
    model, kw, states, goal = stage_problem(kind, seed)
    fast = MPC(model, **kw, solver="rowqp")
    assert fast.form == "condensed" and fast.formulation._staged
    ref = MPC(model, **kw, solver="cvxpy-clarabel", form="cvxpy",
              solver_options={"tol": 1e-10})
    got, want = along(fast, model, states, goal), along(ref, model, states, goal)
    np.testing.assert_allclose(got, want, rtol=0, atol=REF_TOL)
    # each cold call's answer is a KKT point of its QP (the plan's inputs: form.z)
    form, m = fast.formulation, fast.formulation.m
    for x in states:
        fast.reset()
        fast.control(x, goal)
        vec = form.vectors()  # (q and the rows' bounds at the state)
        args = (form.H, vec["q"], form.A_con, vec["l"], vec["u"], form.lb, form.ub,
                np.full(m, kw["slack_weight"]), np.ones(m))
        assert kkt_residual(*args, form.z) <= KKT_TOL * max(1.0, np.abs(vec["q"]).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_warm_and_cold_solves_give_the_same_answers(seed):
    model, kw, states, goal = stage_problem("outside", seed)
    warm = MPC(model, **kw, solver="rowqp")
    cold = MPC(model, **kw, solver="rowqp", solver_options={"warm_iterations": 0})
    paths = set()
    for x in states:
        warm.reset()
        for _ in range(4):
            u = warm.control(x, goal)
            if warm.iterations:
                paths.add(warm.formulation.backend.last_path)
            cold.reset()
            np.testing.assert_allclose(cold.control(x, goal), u, rtol=0, atol=1e-8)
            if cold.iterations:  # (not the shortcut)
                assert cold.formulation.backend.last_path == "ipm"
            x = model.step(x, u)
    assert "daqp" in paths and "ipm" in paths  # both paths taken


def test_an_interior_point_that_does_not_converge_hands_over_to_daqp():
    model, kw, states, goal = stage_problem("outside", 0)
    short = MPC(model, **kw, solver="rowqp", solver_options={"ipm_iterations": 1})
    full = MPC(model, **kw, solver="rowqp")
    handed = 0
    for x in states:
        short.reset(), full.reset()
        np.testing.assert_allclose(short.control(x, goal), full.control(x, goal), rtol=0,
                                   atol=1e-8)
        assert short.status is Status.SOLVED
        if short.iterations:  # (not the shortcut)
            assert short.formulation.backend.last_path == "daqp-fallback"
            handed += 1
    assert handed


def far_problem(seed):
    """(model, MPC keyword arguments, rng) of a random state-bounded MPC of the search that
    found the interior point's divisions by zero (states far outside the rows)."""
    rng = np.random.default_rng(seed)
    nx, nu = rng.integers(2, 6), rng.integers(1, 3)
    A, B = 0.6 * rng.standard_normal((nx, nx)), rng.standard_normal((nx, nu))
    model = LinearModel(A, B, 0.05 * rng.standard_normal(nx), 0.05)
    kw = dict(Q=np.diag(rng.uniform(0.1, 1.5, nx)), R=np.diag(rng.uniform(0.1, 1, nu)),
              u_min=-1.0, u_max=1.0, x_min=-rng.uniform(0.2, 2, nx),
              x_max=rng.uniform(0.2, 1, nx))
    kw["horizon"] = int(rng.integers(5, 25))
    return model, kw, rng


def test_an_interior_point_stopped_by_a_division_by_zero_hands_over_to_daqp():
    """A state far outside the rows on which numba's interior point divides by an exact
    zero (a multiplier at 0 on a step towards the boundary; found by a search over random
    problems): DAQP answers, as it does alone."""
    model, kw, rng = far_problem(298)
    nx = model.A.shape[0]
    x = rng.standard_normal(nx) * 10 ** rng.uniform(0, 2.5)
    x_ref = 0.3 * rng.standard_normal(nx)
    answers = {}
    for solver in ("daqp", "rowqp"):
        mpc = MPC(model, **kw, terminal=np.eye(nx), solver=solver)
        answers[solver] = mpc.control(x, x_ref)
        assert mpc.status is Status.SOLVED
    assert mpc.formulation.backend.last_path == "daqp-fallback"
    np.testing.assert_allclose(answers["rowqp"], answers["daqp"], rtol=0, atol=1e-8)


@pytest.mark.parametrize("seed", [3, 7])
def test_far_states_give_daqps_answers_whichever_path(seed):
    """Far states on random problems (the search above): every answer is DAQP's, by the
    interior point's verified polish or by DAQP itself."""
    model, kw, rng = far_problem(seed)
    nx = model.A.shape[0]
    mpcs = [MPC(model, **kw, terminal=np.eye(nx), solver=s) for s in ("daqp", "rowqp")]
    for _ in range(5):
        x = rng.standard_normal(nx) * 10 ** rng.uniform(0, 2.5)
        x_ref = 0.3 * rng.standard_normal(nx)
        got = []
        for mpc in mpcs:
            got.append(mpc.control(x, x_ref))
            assert mpc.status is Status.SOLVED
            mpc.reset()
        np.testing.assert_allclose(got[1], got[0], rtol=0, atol=1e-8)


@pytest.mark.parametrize("first_tol, final", [(1e-2, True), (1e-8, False)],
                         ids=["on-to-the-final-measure", "one-measure"])
def test_the_polish_from_the_first_measure_or_the_final_one_is_exact(first_tol, final):
    """The interior point hands its set to the polish at ``ipm_first_tol`` and, when the
    polish does not verify it, goes on to ``ipm_tol``: from a first measure so loose that
    the polish refuses some sets, the answers verified at the final measure and those at
    the first are both the reference's, and KKT points; with the first measure the final
    one, every set is the final one's."""
    measures = set()
    for kind, seed in [(k, s) for k in ("saturated", "outside") for s in SEEDS]:
        model, kw, states, goal = stage_problem(kind, seed)
        fast = MPC(model, **kw, solver="rowqp",
                   solver_options={"warm_iterations": 0, "ipm_first_tol": first_tol})
        ref = MPC(model, **kw, solver="cvxpy-clarabel", form="cvxpy",
                  solver_options={"tol": 1e-10})
        form, m = fast.formulation, fast.formulation.m
        for x in states:
            fast.reset(), ref.reset()
            u = fast.control(x, goal)
            np.testing.assert_allclose(u, ref.control(x, goal), rtol=0, atol=REF_TOL)
            if not fast.iterations:  # (the shortcut)
                continue
            backend = form.backend
            assert backend.last_path == "ipm"
            measures.add(backend.last_ipm_tol)
            vec = form.vectors()
            args = (form.H, vec["q"], form.A_con, vec["l"], vec["u"], form.lb, form.ub,
                    np.full(m, kw["slack_weight"]), np.ones(m))
            assert kkt_residual(*args, form.z) <= KKT_TOL * max(1.0, np.abs(vec["q"]).max())
    assert measures == ({first_tol, 1e-8} if final else {1e-8})


def lander_states(n, seed):
    """(model, MPC keyword arguments, n states in the soft flight box, goal) of the lander-like
    model of the solver comparison at N = 30."""
    from mpc_koopman.benchmarks.solver_compare import LANDER_BOX, Q, R, lander_like

    lo, hi = (np.asarray(b, dtype=float) for b in LANDER_BOX)
    states = np.random.default_rng(seed).uniform(lo, hi, (n, len(lo)))
    kw = dict(Q=Q, R=R, horizon=30, u_min=-1.0, u_max=1.0, x_min=lo, x_max=hi)
    return lander_like(), kw, states, 0.5 * (lo + hi)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_lander_from_random_states_equals_the_reference_cold_and_warm(seed):
    """rowqp, DAQP and the cvxpy reference from random states in the lander's soft flight
    box (bounds active: the flight ends outside it) at N = 30, cold (each state after a
    reset) and warm (a closed loop of three calls): the same inputs."""
    model, kw, states, goal = lander_states(3, seed)
    mpcs = {s: MPC(model, **kw, solver=s) for s in ("rowqp", "daqp")}
    mpcs["ref"] = MPC(model, **kw, solver="cvxpy-clarabel", form="cvxpy",
                      solver_options={"tol": 1e-10})
    paths, active = set(), 0
    for x0 in states:
        for mpc in mpcs.values():
            mpc.reset()
        x = x0
        for _ in range(3):
            got = {s: mpc.control(x, goal) for s, mpc in mpcs.items()}
            assert all(mpc.status is Status.SOLVED for mpc in mpcs.values())
            np.testing.assert_allclose(got["rowqp"], got["ref"], rtol=0, atol=REF_TOL)
            np.testing.assert_allclose(got["rowqp"], got["daqp"], rtol=0, atol=1e-8)
            if mpcs["rowqp"].iterations:
                paths.add(mpcs["rowqp"].formulation.backend.last_path)
                active += mpcs["ref"].max_slack > 1e-9
            x = model.step(x, got["ref"])
    assert {"ipm", "daqp"} <= paths and active  # cold and warm paths, a bound beyond


def random_qp(seed, soft):
    """(P, q, A, l, u, lb, ub, w, rho) of a random QP with two-sided rows, soft or hard."""
    rng = np.random.default_rng(seed)
    n, m = 12, 18
    X = rng.standard_normal((n, n))
    P = X @ X.T / n + np.eye(n)
    q = 3.0 * rng.standard_normal(n)
    A = rng.standard_normal((m, n))
    l, u = -rng.uniform(0.2, 1.0, m), rng.uniform(0.2, 1.0, m)
    lb, ub = -rng.uniform(0.3, 1.0, n), rng.uniform(0.3, 1.0, n)
    w = np.full(m, 2.0 if soft else np.inf)
    return P, q, A, l, u, lb, ub, w, np.ones(m)


def reference(P, q, A, l, u, lb, ub, w, rho):
    z, s = cp.Variable(len(q)), cp.Variable(len(l), nonneg=True)
    soft = np.isfinite(w)
    cost = 0.5 * cp.quad_form(z, cp.psd_wrap(P)) + q @ z
    cons = [z >= lb, z <= ub]
    if soft.all():
        cost += w @ s + rho @ cp.square(s)
        cons += [A @ z >= l - s, A @ z <= u + s]
    else:
        cons += [A @ z >= l, A @ z <= u]
    cp.Problem(cp.Minimize(cost), cons).solve(solver="CLARABEL", tol_gap_abs=1e-12,
                                              tol_gap_rel=1e-12, tol_feas=1e-12)
    return z.value


def active_set(A, l, u, lb, ub, z, tol=1e-6):
    r = A @ z
    box = np.where(z >= ub - tol, 1, np.where(z <= lb + tol, -1, 0))
    rows = np.where(r > u + tol, 2, np.where(r >= u - tol, 1,
                    np.where(r < l - tol, -2, np.where(r <= l + tol, -1, 0))))
    return box, rows


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("soft", [True, False], ids=["soft", "hard"])
def test_the_polish_gives_the_exact_answer_from_the_reference_active_set(seed, soft):
    qp = random_qp(seed, soft)
    z_ref = reference(*qp)
    ok, x, _ = polish(*qp, *active_set(*qp[2:7], z_ref))
    assert ok
    np.testing.assert_allclose(x, z_ref, rtol=0, atol=1e-6)
    assert kkt_residual(*qp, x) <= 1e-8 * max(1.0, np.abs(qp[1]).max())


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("soft", [True, False], ids=["soft", "hard"])
def test_the_polish_from_a_wrong_set_refuses_or_is_exact(seed, soft):
    """From the empty set, a single pass and a few: either no answer or the exact one."""
    qp = random_qp(seed, soft)
    z_ref = reference(*qp)
    n, m = len(qp[1]), len(qp[3])
    for passes in (1, 3, 50):
        ok, x, done = polish(*qp, np.zeros(n), np.zeros(m), passes=passes)
        assert done <= passes
        if ok:
            np.testing.assert_allclose(x, z_ref, rtol=0, atol=1e-6)
    assert not polish(*qp, np.zeros(n), np.zeros(m), passes=1)[0]  # (a bound binds)


def test_the_generic_path_is_daqps():
    qp = random_qp(4, True)
    P, q, A, l, u, lb, ub, w, rho = qp
    rows = solvers.get("rowqp")
    rows.setup(P, q, A, l, u, lb, ub, soft=(np.arange(len(l)), w, rho))
    daqp = solvers.get("daqp")
    daqp.setup(P, q, A, l, u, lb, ub, soft=(np.arange(len(l)), w, rho))
    a, b = rows.solve(), daqp.solve()
    assert a.status is b.status is Status.SOLVED
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_allclose(a.x, reference(*qp), rtol=0, atol=1e-5)
    hard = solvers.get("rowqp")  # rows no input in the box meets: DAQP's verdict
    l2 = np.full(len(l), 1e3)
    hard.setup(P, q, A, l2, l2 + 1.0, lb, ub)
    assert hard.solve().status is Status.INFEASIBLE


@pytest.mark.parametrize("setting, value", [("warm_iterations", -1), ("ipm_tol", 1.0),
                                            ("ipm_iterations", 0), ("polish_iterations", 0),
                                            ("ipm_tol", True), ("ipm_first_tol", 0.5),
                                            ("ipm_first_tol", 0.0)])
def test_settings_out_of_their_domain_are_refused(setting, value):
    with pytest.raises(solvers.SettingError, match=f"rowqp: setting {setting}"):
        solvers.get("rowqp", **{setting: value})


def test_set_stages_refuses_another_problem():
    qp = random_qp(5, False)
    backend = solvers.get("rowqp")
    backend.setup(*qp[:7])
    with pytest.raises(solvers.SolverUsageError, match="rowqp: set_stages takes"):
        backend.set_stages(np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(1), np.eye(2), 10,
                           np.array([0]))


def test_spawned_and_reset_controllers_give_the_same_answers():
    model, kw, states, goal = stage_problem("outside", 1)
    mpc = MPC(model, **kw, solver="rowqp")
    first = along(mpc, model, states, goal)
    other = mpc.spawn()
    assert other.formulation.backend._ipm_arrays["v"] is not (
        mpc.formulation.backend._ipm_arrays["v"])
    np.testing.assert_array_equal(along(other, model, states, goal), first)
    np.testing.assert_array_equal(along(mpc, model, states, goal), first)


@pytest.mark.parametrize("nx, N", [(2, 5), (3, 8)])
def test_a_state_held_equal_hands_daqp_no_dependent_set(nx, N):
    """A state bounded to one value (equality rows in DAQP's problem) from far away, where
    every input saturates: the interior point's active set beside the equality rows is more
    than n constraints, which DAQP must not be handed (it wrote out of its memory: a
    segfault, or a false INFEASIBLE). Each answer and status is DAQP's alone."""
    lo, hi = -np.ones(nx), np.ones(nx)
    lo[-1] = hi[-1] = 0.3
    A, B = 0.95 * np.eye(nx), 0.1 * np.ones((nx, 1))
    mpcs = [MPC(LinearModel(A, B, c=np.zeros(nx), dt=0.1), Q=np.eye(nx), R=np.eye(1),
                horizon=N, u_min=-1.0, u_max=1.0, x_min=lo, x_max=hi, solver=name)
            for name in ("rowqp", "daqp")]
    x = np.full(nx, 50.0)
    for k in range(8):
        if k >= 4:
            for mpc in mpcs:
                mpc.reset()
        ours, theirs = (mpc.control(x, np.zeros(nx)) for mpc in mpcs)
        assert mpcs[0].status is mpcs[1].status is Status.SOLVED
        np.testing.assert_allclose(ours, theirs, atol=1e-6)
        x = A @ x + B @ ours


@pytest.mark.parametrize("seed", [0, 1])
def test_daqp_handed_the_interior_points_set_verifies_it_at_once(seed):
    """The same state twice after a reset: the first call is the interior point's, the
    second starts DAQP from that call's polished active set, the optimum of the same
    problem, so DAQP only verifies it. That holds only when the set's soft rows held at
    their bound are handed as such (DAQP's slack-fixed flag); handed as beyond their bound,
    DAQP took a median of 114 iterations on the lander here, reaching the cap at some."""
    model, kw, states, goal = lander_states(6, seed)
    mpc = MPC(model, **kw, solver="rowqp")
    backend, handed = mpc.formulation.backend, 0
    for x in states:
        mpc.reset()
        first = mpc.control(x, goal)
        if backend.last_path != "ipm":
            continue
        held = np.count_nonzero(np.abs(backend._work_rs) == 1)
        again = mpc.control(x, goal)
        assert backend.last_path == "daqp" and mpc.status is Status.SOLVED
        assert mpc.iterations <= 2, (mpc.iterations, held)  # (DAQP's one, the check's one)
        np.testing.assert_allclose(again, first, rtol=0, atol=1e-9)
        handed += held > 0
    assert handed  # (sets with rows held at their bound were handed)


@pytest.mark.parametrize("seed", [3, 7, 8, 11])
@pytest.mark.parametrize("kind", ["saturated", "outside", "open-sides"])
def test_the_polish_takes_no_set_of_wrong_multipliers_beside_a_large_weight(kind, seed):
    """A slack weight of 1e6 beside costs of 1e-4 (the multipliers of the held rows about
    1e-4): the polish's sign test is relative to the gradient's own terms, not to the
    weight. With a tolerance of 1e-9 times the weight (1e-3), sets whose held rows had
    multipliers of -1.5e-4 were taken as optimal: first inputs up to 0.66 from DAQP's, at a
    cost 2.6 % higher. Every answer here is the interior point's (warm_iterations 0)."""
    model, kw, states, goal = stage_problem(kind, seed)
    kw = dict(kw, Q=1e-4 * kw["Q"], R=1e-4 * kw["R"], slack_weight=1e6, horizon=30)
    ours = MPC(model, **kw, solver="rowqp", solver_options={"warm_iterations": 0})
    theirs = MPC(model, **kw, solver="daqp")
    for x in states:
        ours.reset()
        theirs.reset()
        for _ in range(3):
            u, v = ours.control(x, goal), theirs.control(x, goal)
            assert ours.status is theirs.status is Status.SOLVED
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-5)
            x = model.step(x, v)


def equality_problem(seed):
    """(model, MPC keyword arguments, rng) of a random state-bounded MPC with a state held to
    one value (x_min = x_max: equality rows in DAQP's problem) and, by seed, a duplicated
    state, an uncontrollable one, states bounded to +-1e-3 or open on one side, an input
    fixed by its bounds."""
    rng = np.random.default_rng(seed)
    nx, nu = int(rng.choice([2, 3, 4, 6])), int(rng.choice([1, 2, 3]))
    A = np.eye(nx) + 0.15 * rng.standard_normal((nx, nx))
    A *= rng.choice([0.95, 1.05]) / max(1e-9, np.abs(np.linalg.eigvals(A)).max())
    B = 0.3 * rng.standard_normal((nx, nu))
    if nx >= 3 and rng.random() < 0.4:
        A[1], B[1] = A[0], B[0]
    if rng.random() < 0.3:
        B[-1], A[-1, :-1] = 0.0, 0.0
    lo, hi = -np.ones(nx), np.ones(nx)
    for j in range(nx):
        c = rng.random()
        if c < 0.2 or j == 0:
            lo[j] = hi[j] = rng.uniform(-0.5, 0.5)
        elif c < 0.3:
            lo[j] = -np.inf
        elif c < 0.4:
            hi[j] = np.inf
        elif c < 0.5:
            lo[j], hi[j] = -1e-3, 1e-3
    u_min, u_max = -np.ones(nu), np.ones(nu)
    if rng.random() < 0.2:
        u_min[0] = u_max[0] = 0.1
    kw = dict(Q=np.diag(rng.uniform(0.5, 2, nx)) * 10.0 ** rng.choice([-2, 0, 2]),
              R=np.eye(nu) * 10.0 ** rng.choice([-2, 0, 2]), horizon=int(rng.choice([3, 5, 10])),
              u_min=u_min, u_max=u_max, x_min=lo, x_max=hi,
              slack_weight=10.0 ** rng.choice([0, 1.7, 3]))
    return LinearModel(A, B, c=0.01 * rng.standard_normal(nx), dt=0.1), kw, rng


@pytest.mark.parametrize("seed", [5, 6, 8, 22, 27, 32, 42, 50, 55, 198])
def test_beside_equality_rows_daqp_is_handed_no_set(seed):
    """DAQP (0.11) activates equality rows a second time after a handed constraint that
    comes before them: with the interior point's set handed beside them, the later warm
    answers were up to 6e-2 off with status SOLVED (seeds 5-55), or DAQP wrote out of its
    memory and the process aborted (seed 198). Closed loops of five calls, the second at
    the first's state again (where the set is handed): every status and answer DAQP's."""
    model, kw, rng = equality_problem(seed)
    ours, theirs = MPC(model, **kw, solver="rowqp"), MPC(model, **kw, solver="daqp")
    nx = len(kw["x_min"])
    for _ in range(3):
        x = rng.standard_normal(nx) * 10.0 ** rng.uniform(-1, 2.5)
        goal = 0.5 * rng.standard_normal(nx)
        ours.reset()
        theirs.reset()
        for step in range(5):
            v, u = theirs.control(x, goal), ours.control(x, goal)
            assert ours.status is theirs.status
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-6 * max(1.0, np.abs(v).max()))
            if step != 1:
                x = model.step(x, v)


def test_the_polish_refuses_a_hard_row_it_cannot_hold():
    """Every input held at a bound leaves a held hard row no free input: it is dependent,
    judged by its value, and held where it is violated (A x = 2, the row is = 0.5) it must
    not be verified."""
    P, q, A = np.eye(2), np.array([-5.0, -5.0]), np.array([[1.0, 1.0]])
    l = u = np.array([0.5])
    ok, x, _ = polish(P, q, A, l, u, -np.ones(2), np.ones(2), np.array([np.inf]), np.ones(1),
                      np.array([1, 1]), np.array([1]), passes=30)
    assert not ok or abs((A @ x)[0] - 0.5) <= 1e-9


def test_the_polish_tests_a_held_rows_multiplier_against_its_own_weight():
    """A row of weight 1e-3 held at its bound with multiplier 1.5e-3 (the optimum lies
    beyond the bound, at x = 5e-4 / 3) is not verified, beside a row of weight 1e6 too."""
    P, q, A = np.eye(1), np.array([-1.5e-3]), np.array([[1.0], [1.0]])
    l, u = np.array([-5.0, -10.0]), np.array([0.0, 10.0])
    for other in (1.0, 1e6):
        ok, x, _ = polish(P, q, A, l, u, np.array([-100.0]), np.array([100.0]),
                          np.array([1e-3, other]), np.ones(2), np.array([0]), np.array([1, 0]))
        assert not ok or abs(x[0] - 5e-4 / 3) <= 1e-10, (other, x)
    # (the checker: a row open above is never held at its upper bound)
    assert kkt_residual(P, q, A, l, np.array([0.0, np.inf]), np.array([-100.0]),
                        np.array([100.0]), np.array([1e-3, 1.0]), np.ones(2), np.zeros(1)) > 1e-4


def test_the_polish_refuses_a_solve_that_leaves_a_held_row_off_its_bound():
    """Weights of 1e6, rho from 1e-2 to 1e2 and a Hessian of 1e-4: the solve on the
    optimum's own set leaves held rows up to 2e-4 from their bounds; a set is verified only
    where its held rows are at their bounds within the tolerance."""
    rng = np.random.default_rng(1)
    n, m = int(rng.integers(2, 10)), int(rng.integers(1, 14))
    X = rng.standard_normal((n, n))
    P = (X @ X.T / n + 0.1 * np.eye(n)) * 10.0 ** rng.choice([-4, 0, 2])
    q = 10.0 ** rng.choice([-4, 0, 2]) * rng.standard_normal(n)
    A = rng.standard_normal((m, n)) * 10.0 ** rng.choice([-1, 0, 1])
    l, u = -rng.uniform(0.0, 1.0, m), rng.uniform(0.0, 1.0, m)
    eq = rng.random(m) < 0.15
    l[eq] = u[eq]
    lb, ub = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    w = 10.0 ** rng.choice([-3, 0, 2, 6], m).astype(float)
    w[rng.random(m) < 0.3] = np.inf
    if rng.random() < 0.3:
        w[:] = w[0]
    rho = 10.0 ** rng.choice([-2, 0, 2], m).astype(float)
    rows = np.array([-1, 1, -2, 1, 0, 1, -1])
    assert (m, np.unique(w).tolist()) == (7, [1e6])  # (the case of the comment above)
    ok, x, _ = polish(P, q, A, l, u, lb, ub, w, rho, np.zeros(n, dtype=int), rows, passes=1)
    r, held = A @ x, np.abs(rows) == 1
    off = np.where(rows[held] > 0, r[held] - u[held], r[held] - l[held])
    assert not ok or np.abs(off).max() <= 1e-6


def nearly_dependent_qp(seed):
    """(P, q, A, l, u, lb, ub, w, rho, rows, x*) of a QP built around its optimum x*: rows
    held there with multipliers inside (0, w) (q = -P x* - A' lam), the first two nearly
    parallel (by eps, 1e-6 to 1e-2), the others inside their bounds or held; ``rows``: the
    optimum's set."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 40))
    m = int(rng.integers(2, min(n, 12)))
    X = rng.standard_normal((n, n))
    P = (X @ X.T / n + 1e-2 * np.eye(n)) * 10.0 ** rng.choice([-3, -1, 0])
    A = rng.standard_normal((m, n))
    A[1] = A[0] + 10.0 ** rng.uniform(-6, -2) * rng.standard_normal(n)
    xs = rng.uniform(-0.5, 0.5, n) * 10.0 ** rng.choice([0, 1])
    held = rng.random(m) < 0.6
    held[:2] = True
    sign = np.where(rng.random(m) < 0.5, 1, -1)
    r = A @ xs
    w = np.full(m, float(rng.choice([1e3, 1e4, np.inf])))
    lam = np.zeros(m)
    lam[held] = sign[held] * rng.uniform(0.1, 0.9, held.sum()) * (
        w[held] if np.isfinite(w[0]) else 10.0)
    lam[held] *= 10.0 ** rng.choice([-3, -1, 0])
    u = np.where(held & (sign > 0), r, r + rng.uniform(0.1, 1, m))
    l = np.where(held & (sign < 0), r, r - rng.uniform(0.1, 1, m))
    q = -P @ xs - A.T @ lam
    return (P, q, A, l, u, -np.full(n, 100.0), np.full(n, 100.0), w, np.ones(m),
            np.where(held, sign, 0), xs)


@pytest.mark.parametrize("seed", [103, 280])
def test_the_polish_verifies_an_optimum_whose_held_rows_are_off_by_rounding(seed):
    """Held rows nearly parallel (eps about 7e-3), multipliers up to 8.6e3 beside a weight of
    1e4: the solve on the optimum's own set leaves a held row 2e-9 (relative) from its bound,
    rounding, not an inexact solve: verified, within 4e-7 of the optimum."""
    *qp, rows, xs = nearly_dependent_qp(seed)
    ok, x, _ = polish(*qp, np.zeros(len(xs), dtype=int), rows, passes=3)
    assert ok
    np.testing.assert_allclose(x, xs, rtol=0, atol=1e-6 * max(1.0, np.abs(xs).max()))
