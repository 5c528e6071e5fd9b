"""Options the scenario cannot serve are refused by StudyConfig.check_task before any trial
is flown, in a study, in every cell of a sweep and in a session: a gate that needs the
states (a safety filter) on a scenario without a safe set (issue 23, class 5)."""

import dataclasses

import numpy as np
import pytest

from mpc_koopman.cli import load_scenario, main
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.session import PlaySession, StudySession
from mpc_koopman.session.models import pilot_model
from mpc_koopman.study import StudyConfig, run
from mpc_koopman.study.sweep import SweepSpec, run_sweep
from tests.cases import Cases

CASES = Cases("study: options against the scenario")
_report_cases = CASES.fixture()
CARTPOLE = load_scenario("cartpole")
LANDER = load_scenario("lunar_lander")
SMALL = ["--participants", "1", "--trials", "1", "--no-progress"]
STATE_GATES = ["safety-filter", "sampled-filter"]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def written(folder):
    return sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


def exit_code(argv):
    kind, code = CASES.run(lambda: main(argv))
    assert kind == "accepted"
    return code


@pytest.mark.parametrize("gate", STATE_GATES)
def test_check_task_refuses_a_state_gate_without_a_safe_set(gate):
    config = StudyConfig(scenario="cartpole", gate=gate)
    CASES.refused(lambda: config.check_task(CARTPOLE), ArgumentError,
                  f"the {gate} gate needs the scenario's safe set.*'cartpole' defines none")
    kind, _ = CASES.run(lambda: StudyConfig(gate=gate).check_task(LANDER))
    assert kind == "accepted"  # the lander has one


def test_check_task_refuses_a_safe_set_of_another_state_size():
    task = dataclasses.replace(LANDER, safe_set=(np.ones((1, 3)), np.ones(1)))
    CASES.refused(lambda: StudyConfig(gate="safety-filter").check_task(task), DimensionError,
                  "safe_set H")


@pytest.mark.parametrize("gate", STATE_GATES)
def test_study_refuses_before_any_trial(tmp_path, capsys, gate):
    out = tmp_path / "o"
    assert exit_code(["study", "--scenario", "cartpole", "--gate", gate, *SMALL,
                      "--out", str(out)]) == 2
    assert "needs the scenario's safe set" in capsys.readouterr().err
    assert written(out / "trials") == []
    config = StudyConfig(participants=1, trials=1, scenario="cartpole", gate=gate)
    CASES.refused(lambda: run(config, CARTPOLE, tmp_path / "lib", progress=False),
                  ArgumentError, "safe set")
    assert written(tmp_path / "lib") == []


@pytest.mark.parametrize("gates", [["safety-filter"], ["half-plane", "sampled-filter"]])
def test_sweep_refuses_before_its_first_cell(tmp_path, capsys, gates):
    out = tmp_path / "s"
    argv = ["sweep", "--scenario", "cartpole", "--grid", "burst_rate=0,0.1", *SMALL,
            "--out", str(out)]
    for g in gates:
        argv += ["--gate", g]
    assert exit_code(argv) == 2
    assert "needs the scenario's safe set" in capsys.readouterr().err
    assert written(out) == []  # not even sweep.json, nor the cells of half-plane
    base = StudyConfig(participants=1, trials=1, scenario="cartpole")
    spec = SweepSpec({"burst_rate": [0.0, 0.1]}, tuple(gates), ("lqr",), 1, base)
    CASES.refused(lambda: run_sweep(spec, CARTPOLE, tmp_path / "lib", progress=False),
                  ArgumentError, "safe set")
    assert written(tmp_path / "lib") == []


@pytest.mark.parametrize("gate", STATE_GATES)
def test_session_refuses_before_any_trial(tmp_path, gate):
    model = pilot_model(CARTPOLE, n_episodes=2)
    config = StudyConfig(scenario="cartpole", gate=gate)
    CASES.refused(lambda: StudySession(CARTPOLE, config, "P01", tmp_path / "o",
                                       {"general": model, "expert": model}),
                  ArgumentError, "safe set")
    assert written(tmp_path / "o") == []


@pytest.mark.parametrize("gate", STATE_GATES)
def test_play_refuses_before_any_model_is_learnt(tmp_path, gate):
    config = StudyConfig(scenario="cartpole", gate=gate)
    CASES.refused(lambda: PlaySession(CARTPOLE, config, tmp_path / "o"), ArgumentError,
                  "safe set")
    assert written(tmp_path) == []  # no cached pilot model either
