"""The input-box MPC's answers on every state of the golden study's shared-control trials
(issue 28): the condensed form on DAQP (the shortcut where the unconstrained plan is
feasible, the back end warm-started from its last active set elsewhere), called along each
trial as a study calls it, equals the cvxpy reference (the cvxpy form on Clarabel at 1e-10)
within the reference's own accuracy, and its plan's cost is never above the reference's:
active bound or not, and both kinds of state are among them."""

import json
from pathlib import Path

import numpy as np
import pytest

from mpc_koopman.cli import load_scenario
from mpc_koopman.control.mpc import MPC
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.study import StudyConfig, run_study

DATA = Path(__file__).resolve().parents[1] / "data"
#: |u - u_ref| allowed: DAQP's answer is exact to rounding; Clarabel's, at 1e-10, is off by a
#: few 1e-5 on this QP's worst states (its cost then above DAQP's: the test below).
TOL = 1e-4
#: How far the plan's cost may be above the reference's, relative to max(1, |cost|).
COST_TOL = 1e-10


@pytest.fixture(scope="module")
def golden(tmp_path_factory):
    """The golden study flown again (tests/data/golden_study.json): its paradigm trials'
    states and its General model."""
    spec = json.loads((DATA / "golden_study.json").read_text())
    out = tmp_path_factory.mktemp("golden")
    ran = run_study(StudyConfig(**spec["config"]), load_scenario(spec["scenario"]), out,
                    progress=False)
    trials = [r.X[:-1] for r in ran["records"] if r.phase == "paradigm" and r.paradigm != "user"]
    return trials, LinearModel.load(ran["models"]["general"])


def test_input_box_mpc_equals_the_cvxpy_reference_on_every_golden_state(golden):
    trials, model = golden
    task = load_scenario("lunar_lander")
    goal = np.asarray(task.x_goal, dtype=float)
    fast = MPC(model, task.Q, task.R, 30, task.u_min, task.u_max, solver="daqp")
    ref = MPC(model, task.Q, task.R, 30, task.u_min, task.u_max, solver="cvxpy-clarabel",
              form="cvxpy", solver_options={"tol": 1e-10})
    form = fast.formulation
    errors, solved, excess = [], [], []
    for X in trials:
        fast.reset()
        for x in X:  # along the trial: the warm starts a study has
            u = fast.control(x, goal)
            assert fast.status is not None and fast.status.ok
            solved.append(fast.iterations > 0)  # the back end called: a bound active
            errors.append(np.abs(u - ref.control(x, goal)).max())
            q = form.F @ (x - goal) + form.gd  # the condensed cost of both plans
            costs = [0.5 * v @ form.Hc @ v + q @ v
                     for v in ((m.u_plan - form.u_ss).ravel() for m in (fast, ref))]
            excess.append((costs[0] - costs[1]) / max(1.0, abs(costs[1])))
    errors, solved = np.array(errors), np.array(solved)
    assert solved.any() and (~solved).any(), "both kinds of state must be among them"
    assert errors.max() <= TOL, (errors.max(), int(errors.argmax()))
    assert max(excess) <= COST_TOL, max(excess)
