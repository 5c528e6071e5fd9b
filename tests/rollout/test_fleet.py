"""The study's lockstep flying (mpc_koopman.rollout): a trial flies the same alone as in
company, whatever its controller; programs, files and waiting controllers."""

import json

import numpy as np
import pytest

from mpc_koopman import LQRController, gating
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.pilots import make_population
from mpc_koopman.rollout import Fleet, Flight, TrialRecord, fly
from mpc_koopman.rollout import fleet as fleet_module
from mpc_koopman.rollout.demonstrations import pilot_model
from mpc_koopman.shared.controller import SharedController
from mpc_koopman.study import StudyConfig
from mpc_koopman.study.trial import shared_control
from scenarios.lunar_lander import LunarLanderVector
from scenarios.lunar_lander.task import make_task
from tests.study import test_golden as golden

TASK = make_task()
PEOPLE = make_population(2, n=6).individuals
KEYS = ("X", "U_user", "U_opt", "U_applied")


@pytest.fixture(scope="module")
def model():
    return pilot_model(TASK)


def run(flights, capacity=1024):
    """Fly ``flights`` together; their arrays in order."""

    def program():
        return (yield flights)

    return Fleet(TASK.pilot, TASK.make_env, 1000, capacity=capacity).run([program()])[0]


def flights(shared=None, n=6):
    return [Flight(PEOPLE[i].traits.at_trial(4), seed=50 + i, shared=shared) for i in range(n)]


def assert_same(a, b):
    assert a["outcome"] == b["outcome"]
    for key in KEYS:
        np.testing.assert_array_equal(a[key], b[key])


class Stepped:
    """A controller without an affine law nor copies (``spawn``): the fleet steps its trials
    one after another, each through SharedController.step."""

    def __init__(self, controller):
        self.inner, self.u_min, self.u_max = controller, controller.u_min, controller.u_max

    def control(self, x, x_ref):
        return self.inner.control(x, x_ref)


class OwnLQR(LQRController):
    """A user's subclass of the LQR: it keeps the stacked law."""


class CountingHalfPlane(gating.Gate):
    """A user's gate that defines only its rule (the paper's) and records the rows it gets."""

    name = "counting"
    rows = []

    def rule(self, u_user, u_opt, agree):
        self.rows.append(len(u_user))
        return np.where(agree, u_user, 0.0)


def make_shared(controller, model):
    if controller == "user":
        return None
    name = "mpc" if controller == "mpc" else "lqr"
    shared, _ = shared_control(model, TASK, StudyConfig(controller=name, solver="daqp"))
    lqr = shared.controller
    if controller == "lqr-stepped":
        return SharedController(Stepped(lqr), shared.gate, shared.x_ref)
    if controller == "lqr-subclass":
        own = OwnLQR(lqr.model, lqr.Q, lqr.R, lqr.u_min, lqr.u_max)
        return SharedController(own, shared.gate, shared.x_ref)
    if controller == "lqr-own-gate":
        return SharedController(lqr, CountingHalfPlane(), shared.x_ref)
    return shared


CONTROLLERS = ["user", "lqr", "mpc", "lqr-stepped", "lqr-subclass", "lqr-own-gate"]


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_trial_flies_the_same_alone_and_in_company(controller, model):
    together = run(flights(make_shared(controller, model)))
    alone = [run([f]) for f in flights(make_shared(controller, model))]  # a fresh controller
    for a, (b,) in zip(together, alone):
        assert_same(a, b)
    if controller == "user":
        assert np.isnan(together[0]["U_opt"]).all()
    else:
        assert np.isfinite(together[0]["U_opt"]).all()


@pytest.mark.parametrize("controller", ["lqr-stepped", "lqr-subclass", "lqr-own-gate"])
def test_every_way_of_flying_the_lqr_gives_the_stacked_laws_trials(controller, model):
    """Stepped one at a time, a subclass, a user's gate with the paper's rule: the same
    trials, to the bit, as the study's stacked laws and built-in gate."""
    CountingHalfPlane.rows.clear()
    stacked = run(flights(make_shared("lqr", model)))
    for a, b in zip(run(flights(make_shared(controller, model))), stacked):
        assert_same(a, b)
    if controller == "lqr-own-gate":  # the batch path: one arbitration for all six trials
        assert max(CountingHalfPlane.rows) == 6


def test_fly_is_a_fleet_of_one(model):
    shared, _ = shared_control(model, TASK, StudyConfig())
    pilot = PEOPLE[1].pilot(TASK.pilot)
    arrays = fly(TASK.make_env(), pilot, shared, seed=51, practice=4, max_steps=1000)
    assert_same(arrays, run(flights(shared, 2))[1])


def test_capacity_does_not_change_a_trial(model):
    shared, _ = shared_control(model, TASK, StudyConfig())
    for a, b in zip(run(flights(shared), capacity=2), run(flights(shared))):
        assert_same(a, b)


def test_programs_wait_for_their_results_and_go_on(tmp_path):
    """A program that needs each outcome before going on (training), beside one that yields a
    batch; results arrive in order, and flights with a file write it and load it again."""
    seen = []

    def sequential():
        for k in range(3):
            (rec,) = yield [flights()[k]]
            seen.append(("seq", k, rec["outcome"]))
        return "done"

    def batch():
        fl = flights()[3:]
        for k, f in enumerate(fl):
            f.path = tmp_path / f"t{k}.npz"
            f.meta = dict(
                participant="P01", paradigm="user", phase="paradigm", trial=k, dt=TASK.dt, extra={}
            )
        recs = yield fl
        return [r.outcome for r in recs]

    fleet = Fleet(TASK.pilot, TASK.make_env, 1000)
    done, outcomes = fleet.run([sequential(), batch()])
    assert done == "done" and [s[1] for s in seen] == [0, 1, 2] and len(outcomes) == 3
    saved = sorted(tmp_path.glob("*.npz"))
    assert len(saved) == 3 and TrialRecord.load(saved[0]).seed == 53
    # a second run loads them (nothing flies) and a damaged file is flown again
    saved[1].write_bytes(b"not a trial")
    again = Fleet(TASK.pilot, TASK.make_env, 1000).run([batch()])
    assert again == [outcomes]
    TrialRecord.load(saved[1])  # whole again


def test_a_program_that_yields_nothing_new_goes_on_at_once():
    def program():
        first = yield []
        return first

    assert Fleet(TASK.pilot, TASK.make_env, 1000).run([program()]) == [[]]


def test_the_fleets_step_bound_ends_trials_as_timeouts():
    def program():
        return (yield flights(n=3))

    results = Fleet(TASK.pilot, TASK.make_env, max_steps=20).run([program()])[0]
    assert [len(r["U_applied"]) for r in results] == [20, 20, 20]
    assert {r["outcome"] for r in results} == {"timeout"} and len(results[0]["X"]) == 21


def test_a_flight_with_a_path_needs_its_meta(tmp_path):
    with pytest.raises(ArgumentError, match="meta"):
        Flight(PEOPLE[0].traits, seed=1, path=tmp_path / "t.npz")
    meta = dict(participant="P01", paradigm="user", phase="paradigm", trial=0, dt=0.02, extra={})
    assert Flight(PEOPLE[0].traits, seed=1, path=str(tmp_path / "t.npz"), meta=meta).load() is None


@pytest.mark.parametrize("seed", [364, 393])
def test_a_reused_environment_flies_the_crash_step_as_a_fresh_one(seed):
    """Trials that end in ground contact, flown after others in one environment: their last
    state once differed from a fresh environment's (the collision indexes, updated in place,
    kept an order of contact pairs that depended on the episodes flown before)."""
    people = make_population(0).individuals
    used = TASK.make_env()
    for s in range(300, seed + 1):
        pilot = people[s % 16].pilot(TASK.pilot)
        again = fly(used, pilot, None, seed=s, practice=s % 30, max_steps=1000)
    fresh = fly(TASK.make_env(), pilot, None, seed=seed, practice=seed % 30, max_steps=1000)
    assert fresh["outcome"] == "crash"
    assert_same(again, fresh)


@pytest.fixture
def any_size(monkeypatch):
    """A vector environment however few trials wait (VECTOR_MIN = 1)."""
    monkeypatch.setattr(fleet_module, "VECTOR_MIN", 1)


@pytest.mark.parametrize("controller", ["user", "lqr", "mpc"])
def test_a_vector_environment_flies_the_trials_of_environments_of_their_own(
        controller, model, any_size):
    """``make_vector``: every slot in a sub-lander of one LunarLanderVector, all stepped in
    one call; with fewer slots than trials, so that slots are reused and packed (trials of
    different lengths land in turn): the same trials, to the bit, as an environment each."""

    def fleet_run(make_vector, envs=None):
        def program():
            return (yield flights(make_shared(controller, model), n=6))

        fleet = Fleet(TASK.pilot, TASK.make_env, 1000, capacity=4, envs=envs,
                      make_vector=make_vector)
        return fleet, fleet.run([program()])[0]

    _, each = fleet_run(None)
    fleet, together = fleet_run(TASK.make_vector_env)
    (vector,) = fleet.envs
    assert isinstance(vector, LunarLanderVector) and vector.num_envs == 4
    assert len({len(r["U_applied"]) for r in each}) > 1  # the slots landed at other steps
    for a, b in zip(each, together):
        assert_same(a, b)
    again, reused = fleet_run(TASK.make_vector_env, envs=fleet.envs)  # lent: used again
    assert again.envs == [vector]
    for a, b in zip(each, reused):
        assert_same(a, b)


def test_the_fleets_step_bound_ends_trials_in_a_vector_too(any_size):
    def program():
        return (yield flights(n=3))

    fleet = Fleet(TASK.pilot, TASK.make_env, max_steps=20, capacity=2,
                  make_vector=TASK.make_vector_env)
    results = fleet.run([program()])[0]
    assert [len(r["U_applied"]) for r in results] == [20, 20, 20]
    assert {r["outcome"] for r in results} == {"timeout"}


def test_few_trials_fly_in_environments_of_their_own():
    """Fewer than VECTOR_MIN trials at the start of a run: no vector is made (its fixed
    cost per step would exceed what it saves)."""

    def program():
        return (yield flights(n=2))

    fleet = Fleet(TASK.pilot, TASK.make_env, 1000, make_vector=TASK.make_vector_env)
    fleet.run([program()])
    assert len(fleet.envs) == 2 and not any(isinstance(e, LunarLanderVector) for e in fleet.envs)


def test_the_golden_study_flies_the_same_in_a_vector(tmp_path, any_size):
    """The golden study (tests/study/test_golden.py), every stage flown in LunarLanderVectors (it is
    smaller than VECTOR_MIN): the same trials.csv as the file, cell for cell."""
    spec = json.loads((golden.DATA / "golden_study.json").read_text())
    made = []
    real = LunarLanderVector.__init__

    def counting(self, *args, **kwargs):
        made.append(self)
        real(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(LunarLanderVector, "__init__", counting)
        got = golden._cells(golden.MAKER.study_csv(tmp_path, spec))
    assert made, "no vector environment flew the study"
    want = golden._cells((golden.DATA / "golden_study_trials.csv").read_bytes())
    assert len(got) == len(want)
    for g_row, w_row in zip(got, want):
        assert len(g_row) == len(w_row)
        assert all(g == w or golden._close(g, w) for g, w in zip(g_row, w_row)), (g_row, w_row)
