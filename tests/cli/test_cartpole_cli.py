"""The toolkit's commands on the cart-pole, end to end: ``study``, ``solvers compare``,
``bench sim`` and ``bench study``, and ``play`` with its keys and stick, with
``--scenario cartpole`` (balance and move) and ``cartpole_swingup``."""

import csv
import json

import numpy as np
import pytest

from mpc_koopman.app.inputs import InputConfig
from mpc_koopman.cli import build_parser, main, scenario_names
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.study import TrialRecord
from scenarios.cartpole import make_task

SCENARIOS = ["cartpole", "cartpole_swingup"]
SMALL = ["--participants", "2", "--trials", "2", "--observed", "2", "--max-training", "3",
         "--general", "1", "--seed", "3", "--no-progress"]
STEP = 1.0 / (0.4 * 50)  # key ramp per frame: full input in 0.4 s at 50 frames/s


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def test_the_scenarios_are_choices():
    assert {"cartpole", "cartpole_swingup", "lunar_lander"} <= set(scenario_names())
    args = build_parser().parse_args(["study", "--scenario", "cartpole_swingup", "--out", "x"])
    assert args.scenario == "cartpole_swingup"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_study(scenario, tmp_path):
    out = tmp_path / "study"
    assert main(["study", "--scenario", scenario, *SMALL, "--out", str(out)]) == 0
    for name in ("trials.csv", "results.json", "report.md", "study.json"):
        assert (out / name).is_file(), name
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    paradigms = {r["paradigm"] for r in rows if r["phase"] == "paradigm"}
    assert paradigms == {"user", "individual", "general", "expert"}
    rec = TrialRecord.load(next((out / "trials").rglob("paradigm-expert-*.npz")))
    assert rec.X.shape[1] == 4 and rec.U_applied.shape[1] == 1
    assert np.isfinite(rec.U_opt).all() and rec.outcome in (
        "success", "crash", "out_of_bounds", "timeout")
    assert json.loads((out / "study.json").read_text())["config"]["scenario"] == scenario


def test_solvers_compare(tmp_path):
    args = ["solvers", "compare", "--scenario", "cartpole", "--quick", "--solvers", "daqp,osqp",
            "--horizons", "10", "--steps", "20", "--out", str(tmp_path)]
    assert main(args) == 0
    rows = json.loads((tmp_path / "solvers.json").read_text())["rows"]
    ours = [r for r in rows if r["problem"] in ("cartpole", "cartpole-bounds")]
    assert len(ours) == 4 and all(r["failures"] == 0 and r["max_du"] < 1e-3 for r in ours)
    assert "| cartpole-bounds | 10 | daqp |" in (tmp_path / "solvers.md").read_text()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_bench_sim(scenario, tmp_path):
    assert main(["bench", "sim", "--scenario", scenario, "--quick", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "bench-sim.json").read_text())
    assert all(result[k] > 0 for k in ("ours", "gymnasium", "ratio"))


@pytest.mark.slow
def test_bench_study(tmp_path):
    assert main(["bench", "study", "--scenario", "cartpole", "--quick", "--out",
                 str(tmp_path)]) == 0
    result = json.loads((tmp_path / "bench-study.json").read_text())
    assert result["cost_in_raw_steps"]["raw"] == 1.0 and result["study_4x3_lqr"]["steps"] > 0


def test_the_task_declares_its_keys_and_stick():
    config = InputConfig.load(None, 1, make_task().extra["bindings"])
    (binding,) = config.bindings
    assert binding.axis == 0 and not binding.invert
    assert binding.keys_pos == ["right", "d"] and binding.keys_neg == ["left", "a"]
    with pytest.raises(ArgumentError, match="defaults must list 1 bindings, got 2"):
        InputConfig.load(None, 1, make_task().extra["bindings"] * 2)


def play(tmp_path, script, *args):
    path = tmp_path / "script.json"
    path.write_text(json.dumps(script))
    out = tmp_path / "out"
    assert main(["play", "--scenario", "cartpole", "--headless", "--out", str(out),
                 "--input-script", str(path), *args]) == 0
    return [TrialRecord.load(p) for p in sorted((out / "trials").rglob("*.npz"))]


def key(frame, kind, name):
    return {"frame": frame, "type": kind, "key": name}


def test_play_right_and_left_push_the_cart(tmp_path):
    script = {"per_trial": [key(0, "keydown", "right"), key(10, "keyup", "right"),
                            key(12, "keydown", "a"), key(15, "keyup", "a")]}
    (rec,) = play(tmp_path, script, "--paradigm", "user", "--frames", "20")
    u = rec.U_user[:, 0]
    np.testing.assert_allclose(u[:10], STEP * np.arange(1, 11))
    np.testing.assert_allclose(u[12:15], -STEP * np.arange(1, 4))
    assert np.all(u[10:12] == 0.0) and np.all(u[15:] == 0.0)
    assert rec.X[10, 1] > 0                                   # Right pushed it toward +x
    np.testing.assert_array_equal(rec.U_applied, rec.U_user)


def test_play_the_stick_under_shared_control(tmp_path):
    script = {"per_trial": [{"frame": 0, "type": "joyaxis", "axis": 0, "value": 0.6}]}
    (rec,) = play(tmp_path, script, "--paradigm", "shared", "--frames", "30")
    np.testing.assert_allclose(rec.U_user[:, 0], (0.6 - 0.05) / 0.95)  # dead zone 0.05
    assert np.isfinite(rec.U_opt).all() and rec.paradigm == "expert"
