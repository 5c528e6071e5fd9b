"""Every command that takes --scenario (and ``report``) on ``gym:Pendulum-v1``, end to end
and small: the demonstrations are a Minari dataset written by
examples/any_system/make_demos.py, the pilot is cloned from them (--demos), the model is
fitted from them (fit --demos)."""

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.study import TrialRecord

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ["--scenario", "gym:Pendulum-v1"]
SMALL = ["--participants", "2", "--trials", "1", "--observed", "1", "--general", "1",
         "--no-progress"]


def _example():
    spec = importlib.util.spec_from_file_location(
        "make_demos", ROOT / "examples" / "any_system" / "make_demos.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """The docs' script's pendulum dataset, 6 episodes, and the model fitted on it."""
    root = tmp_path_factory.mktemp("demos")
    folder = _example().record(root, "pendulum", episodes=6, seed=1000)
    model = root / "model.npz"
    assert main(["fit", *SCENARIO, "--demos", str(folder), "--out", str(model)]) == 0
    return folder, model


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def test_scenarios_lists_the_ways_to_name_a_system(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "lunar_lander" in out and "gym:ID" in out and "gym:Pendulum-v1" in out


def test_fit(demos, capsys):
    from mpc_koopman import LinearModel

    model = LinearModel.load(demos[1])
    assert model.A.shape == (3, 3) and model.B.shape == (3, 1) and model.dt == 0.05


def test_study_needs_a_pilot(tmp_path, capsys):
    assert main(["study", *SCENARIO, *SMALL, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no heuristic pilot" in err and "--demos" in err
    assert not (tmp_path / "s").exists()


def test_a_pilot_family_with_its_own_demonstrations_needs_no_heuristic(demos):
    """The task's missing pilot is refused by the configuration's check (the heuristic
    family's), so a family that brings its own data (cloned:demos=PATH) is let through."""
    from mpc_koopman.cli import load_scenario
    from mpc_koopman.core.errors import ArgumentError
    from mpc_koopman.study import StudyConfig

    task = load_scenario("gym:Pendulum-v1")
    with pytest.raises(ArgumentError, match="no heuristic pilot"):
        StudyConfig(scenario="gym:Pendulum-v1").check_task(task)
    with pytest.raises(ArgumentError, match="no heuristic pilot"):  # (it clones the heuristic)
        StudyConfig(scenario="gym:Pendulum-v1", pilot="cloned").check_task(task)
    StudyConfig(scenario="gym:Pendulum-v1", pilot=f"cloned:demos={demos[0]}").check_task(task)


def test_study(demos, tmp_path):
    out = tmp_path / "study"
    assert main(["study", *SCENARIO, "--demos", str(demos[0]), *SMALL, "--max-training", "2",
                 "--out", str(out)]) == 0
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["paradigm"] for r in rows if r["phase"] == "paradigm"} == {
        "user", "individual", "general", "expert"}
    rec = TrialRecord.load(next((out / "trials").rglob("paradigm-expert-*.npz")))
    assert rec.X.shape[1] == 3 and np.isfinite(rec.U_opt).all() and rec.dt == 0.05
    assert json.loads((out / "study.json").read_text())["config"]["scenario"] == "gym:Pendulum-v1"
    (out / "report.md").unlink()
    assert main(["report", str(out), "--demos", str(demos[0])]) == 0  # the scenario of study.json
    assert (out / "report.md").is_file()


def test_the_study_records_its_demonstrations_and_a_resume_on_others_is_refused(
        demos, tmp_path, capsys):
    """study.json names the demonstrations (an absolute path, entering the digest by content),
    so report finds them without --demos and a resume on other ones is refused before any
    trial is flown, not mixed in silently."""
    import shutil

    from mpc_koopman.core.io import content_digest
    from mpc_koopman.study import StudyConfig

    out = tmp_path / "study"
    argv = ["study", *SCENARIO, *SMALL, "--max-training", "2", "--participants", "1",
            "--out", str(out)]
    assert main([*argv, "--demos", str(demos[0])]) == 0
    config = json.loads((out / "study.json").read_text())["config"]
    assert config["demos"] == str(demos[0].resolve()) and config["task_file"] == ""
    (out / "report.md").unlink()
    assert main(["report", str(out)]) == 0 and (out / "report.md").is_file()
    other = tmp_path / "other"
    shutil.copytree(demos[0], other)
    capsys.readouterr()
    trials = sorted((out / "trials").rglob("*.npz"))
    assert main([*argv, "--demos", str(other)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "other options (demos:" in err
    assert sorted((out / "trials").rglob("*.npz")) == trials
    # the same folder edited in place is another study's by its digest (its trials re-flown)
    before = StudyConfig(scenario="gym:Pendulum-v1", demos=str(other)).digest()
    with open(next(p for p in sorted(other.rglob("*")) if p.is_file()), "ab") as fh:
        fh.write(b"\0")
    assert StudyConfig(scenario="gym:Pendulum-v1", demos=str(other)).digest() != before
    assert content_digest(other) != content_digest(demos[0])


def test_sweep(demos, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", *SCENARIO, "--demos", str(demos[0]), "--grid", "noise=0.2",
                 "--participants", "2", "--trials", "1", "--no-progress",
                 "--out", str(out)]) == 0
    assert (out / "sweep.csv").is_file() and (out / "sweep.md").is_file()


def test_play(demos, tmp_path):
    out = tmp_path / "play"
    assert main(["play", *SCENARIO, "--model", str(demos[1]), "--headless", "--frames", "5",
                 "--out", str(out)]) == 0
    (trial,) = (out / "trials").rglob("*.npz")
    assert TrialRecord.load(trial).X.shape[1] == 3


def test_session(demos, tmp_path):
    out = tmp_path / "session"
    code = main(["session", *SCENARIO, "--participant", "P01", "--general", str(demos[1]),
                 "--expert", str(demos[1]), "--headless", "--frames", "5", "--out", str(out)])
    assert code in (0, 3)  # (3: stopped by --frames; completed trials stay)
    assert (out / "logs" / "P01.log").is_file()


def test_solvers_compare(demos, tmp_path):
    assert main(["solvers", "compare", *SCENARIO, "--demos", str(demos[0]), "--quick",
                 "--solvers", "daqp", "--horizons", "10", "--steps", "5",
                 "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "solvers.json").read_text())["rows"]
    ours = [r for r in rows if r["problem"].startswith("gym:Pendulum-v1")]
    assert len(ours) == 2 and all(r["failures"] == 0 for r in ours)


def test_bench_sim(tmp_path):
    assert main(["bench", "sim", *SCENARIO, "--quick", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "bench-sim.json").read_text())
    assert all(result[k] > 0 for k in ("ours", "gymnasium", "ratio"))


@pytest.mark.parametrize("name, expected", [
    ("no such", "unknown scenario 'no such'"),
    ("gym:Nope-v9", "unknown Gymnasium environment 'Nope-v9'"),
    ("gym:CartPole-v1", "CartPole-v1: the toolkit has no task for it"),
    ("tests.nowhere:factory", "cannot import 'tests.nowhere'"),
])
def test_bad_scenario_names(name, expected, tmp_path, capsys):
    assert main(["fit", "--scenario", name, "--demos", str(tmp_path), "--out",
                 str(tmp_path / "m.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err


@pytest.mark.parametrize("target", ["models", "mpc", "edmd", "filter", "swingup"])
def test_bench_targets_without_a_scenario_refuse_one(target, capsys):
    """The benchmarks on their own problems refuse --scenario rather than ignore it."""
    assert main(["bench", target, *SCENARIO, "--quick"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"bench {target} runs on its own problems" in err, err
