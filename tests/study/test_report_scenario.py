"""``mpc-koopman report DIR`` reads the scenario from the study's study.json."""

import json

import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.study.report import study_scenario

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
