"""``mpc-koopman report DIR`` reads the scenario from the study's study.json."""

import json
import shutil

import pytest

from mpc_koopman.cli import load_scenario, main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.study.report import study_scenario

LANDER = load_scenario("lunar_lander")
SMALL = ["--participants", "2", "--trials", "2", "--observed", "2", "--max-training", "3",
         "--general", "1", "--seed", "3", "--no-progress"]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def study_json(folder, config):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.json").write_text(json.dumps({"version": 1, "config": config}))
    return folder


def test_the_study_json_names_the_scenario(tmp_path):
    folder = study_json(tmp_path / "s", {"scenario": "cartpole"})
    assert study_scenario(folder) == "cartpole"
    assert study_scenario(folder, "cartpole") == "cartpole"
    with pytest.raises(ArgumentError, match=r"scenario 'cartpole', but --scenario "
                                             r"'lunar_lander' was given"):
        study_scenario(folder, "lunar_lander")


@pytest.mark.parametrize("text", [None, json.dumps({"config": {}})])
def test_a_folder_without_the_field_takes_the_option_or_the_default(tmp_path, text):
    if text is not None:
        (tmp_path / "study.json").write_text(text)
    assert study_scenario(tmp_path, "cartpole") == "cartpole"
    assert study_scenario(tmp_path) == "lunar_lander"


def test_report_on_a_cartpole_study_needs_no_option(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "--scenario", "cartpole", *SMALL, "--out", str(out)]) == 0
    (out / "report.md").unlink()
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert "Scenario `cartpole`" in (out / "report.md").read_text()
    assert main(["report", str(out), "--scenario", "lunar_lander"]) == 2
    err = capsys.readouterr().err
    assert "'cartpole'" in err and "'lunar_lander'" in err and "Traceback" not in err


@pytest.mark.parametrize("text, words", [
    ('{"version": 1, "conf', "study.json"),  # truncated
    ("[1, 2]", "study.json"),
    (json.dumps({"version": 1}), "without a 'config' object"),
    (json.dumps({"config": {"scenario": 3}}), "config.scenario must be a scenario name"),
    (json.dumps({"config": {}, "population": {"participants": "P01"}}),
     "population.participants must be a list of objects"),
    (json.dumps({"config": {}, "population": {"participants": [{"id": "../x"}]}}),
     "participant id"),
    (json.dumps({"config": {"scenario": "cartpole"}}),
     "scenario 'cartpole', but the task 'lunar_lander' was given; use 'cartpole'$"),
])
def test_the_library_report_refuses_a_damaged_study_json_as_the_command_does(tmp_path, text,
                                                                             words, flown):
    """``study.report(folder, task)`` refuses in one line, before writing anything, what the
    ``report`` command refuses: it no longer warns and reports without the file."""
    from mpc_koopman.study import report

    out = tmp_path / "o"
    shutil.copytree(flown, out)
    (out / "study.json").write_text(text)
    with pytest.raises(ArgumentError, match=words) as caught:
        report(out, LANDER)
    assert "\n" not in str(caught.value)
    assert not any((out / name).exists() for name in ("report.md", "results.json", "trials.csv"))


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """A one-participant study's folder without its report."""
    from mpc_koopman.study import StudyConfig, run

    out = tmp_path_factory.mktemp("flown") / "o"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MPC_KOOPMAN_CACHE", str(out.parent / "cache"))
        run(StudyConfig(participants=1, trials=1, observed=1, general=1, max_training=1),
            LANDER, out, progress=False)
    for name in ("report.md", "results.json", "trials.csv"):
        (out / name).unlink()
    return out
