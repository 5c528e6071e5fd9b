"""Readers that trust nothing (issue 23, classes 8 and 9): a damaged ``cell.json`` of a sweep
is analysed again from its trial files with a warning, never read into sweep.csv or
effects.csv; ``report`` refuses duplicate trials, a folder of several studies and a damaged
``study.json``, each in one line naming the files."""

import json
import math
import shutil

import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError, ModelFileError
from mpc_koopman.study.analysis import load_trials
from mpc_koopman.study.report import study_scenario
from mpc_koopman.study.sweep import read_cell
from tests.cases import Cases

CASES = Cases("study: sweep cells and report folders")
_report_cases = CASES.fixture()

SWEEP = ["sweep", "--grid", "burst_rate=0,0.1", "--participants", "2", "--trials", "1",
         "--no-progress"]
STUDY = ["study", "--participants", "2", "--trials", "2", "--observed", "2", "--max-training",
         "3", "--general", "1", "--seed", "3", "--no-progress"]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One sweep and one study, flown once; each test works on its own copy."""
    root = tmp_path_factory.mktemp("made")
    mp = pytest.MonkeyPatch()
    mp.setenv("MPC_KOOPMAN_CACHE", str(root / "cache"))
    assert main([*SWEEP, "--out", str(root / "sweep")]) == 0
    assert main([*STUDY, "--out", str(root / "study")]) == 0
    (root / "study" / "report.md").unlink()
    yield root
    mp.undo()


@pytest.fixture
def sweep(made, tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(made / "cache"))
    return shutil.copytree(made / "sweep", tmp_path / "sweep")


@pytest.fixture
def study(made, tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(made / "cache"))
    return shutil.copytree(made / "study", tmp_path / "study")


# --- class 8: a damaged cell.json (its digest kept) ----------------------------------------


def _set(path, change):
    saved = json.loads(path.read_text())
    change(saved)
    path.write_text(json.dumps(saved))


def _entry(field, value):
    def change(saved):
        saved["means"][0][field] = value

    return change


def _top(field, value):
    def change(saved):
        saved[field] = value

    return change


def _drop(field):
    def change(saved):
        del saved["means"][1][field]

    return change


def _repeat(saved):
    saved["means"].append(dict(saved["means"][0]))


DAMAGE = {
    "means is a string": (_top("means", "garbage"), "'means'"),
    "means of wrong dicts": (_top("means", [{"a": 1}, {"b": 2}]), r"means\[0\] lacks"),
    "means of numbers": (_top("means", [1, 2]), r"means\[0\] must be an object"),
    "means is an object": (_top("means", {"P01": 1}), "'means'"),
    "no study digest": (_top("study", 7), "'study'"),
    "success NaN": (_entry("success", math.nan), r"means\[0\]\.success"),
    "success inf": (_entry("success", math.inf), r"means\[0\]\.success"),
    "success 2": (_entry("success", 2.0), r"means\[0\]\.success"),
    "success true": (_entry("success", True), r"means\[0\]\.success"),
    "cost negative": (_entry("cost", -1.0), r"means\[0\]\.cost"),
    "time NaN": (_entry("time_s", math.nan), r"means\[0\]\.time_s"),
    "path -inf": (_entry("path_length", -math.inf), r"means\[0\]\.path_length"),
    "ergodicity a string": (_entry("ergodicity", "0.1"), r"means\[0\]\.ergodicity"),
    "agreement above 1": (_entry("agreement", 1.5), r"means\[0\]\.agreement"),
    "trials 0": (_entry("trials", 0), r"means\[0\]\.trials"),
    "trials a float": (_entry("trials", 1.5), r"means\[0\]\.trials"),
    "trials true": (_entry("trials", True), r"means\[0\]\.trials"),
    "unknown paradigm": (_entry("paradigm", "nosuch"), r"means\[0\]\.paradigm"),
    "participant a number": (_entry("participant", 3), r"means\[0\]\.participant"),
    "a measure missing": (_drop("cost"), r"means\[1\] lacks cost"),
    "trials missing": (_drop("trials"), r"means\[1\] lacks trials"),
    "an entry repeated": (_repeat, "repeats participant"),
}


@pytest.mark.parametrize("name", DAMAGE)
def test_a_damaged_cell_json_is_refused_naming_the_file_and_field(sweep, name):
    change, field = DAMAGE[name]
    path = sweep / "cells" / "001" / "cell.json"
    _set(path, change)
    CASES.refused(lambda: read_cell(path), ModelFileError, f"cell.json: .*{field}")


@pytest.mark.parametrize("text", ["", "{\"study\": \"ab", "[]", "null", "\xff\xfe"])
def test_a_cell_json_that_is_not_an_object_is_refused(sweep, text):
    path = sweep / "cells" / "000" / "cell.json"
    path.write_bytes(text.encode("latin-1"))
    CASES.refused(lambda: read_cell(path), ModelFileError, "cell.json")


def test_a_good_cell_json_is_read_back(sweep):
    kind, saved = CASES.run(lambda: read_cell(sweep / "cells" / "000" / "cell.json"))
    assert kind == "accepted" and saved["means"]


@pytest.mark.parametrize("name", ["means is a string", "means of wrong dicts", "success NaN",
                                  "cost negative", "trials missing"])
def test_a_sweep_analyses_a_damaged_cell_again_with_a_warning(sweep, capsys, name):
    """As a damaged trial file is flown again: the cell's study resumes from its trial files
    (nothing flown), and the tables are those of the undamaged sweep, without a NaN."""
    before = {n: (sweep / n).read_bytes() for n in ("sweep.csv", "effects.csv")}
    trial_files = sorted((sweep / "cells").glob("*/trials/**/*.npz"))
    stamps = [p.stat().st_mtime_ns for p in trial_files]
    _set(sweep / "cells" / "001" / "cell.json", DAMAGE[name][0])
    capsys.readouterr()
    kind, code = CASES.run(lambda: main([*SWEEP, "--out", str(sweep)]))
    assert kind == "accepted" and code == 0
    err = capsys.readouterr().err
    assert "again" in err and "cells/001/cell.json" in err and "Traceback" not in err
    for n, text in before.items():
        assert (sweep / n).read_bytes() == text, n
        assert "nan" not in text.decode().lower()
    assert [p.stat().st_mtime_ns for p in trial_files] == stamps
    read_cell(sweep / "cells" / "001" / "cell.json")  # written whole again


# --- class 9: report's folder -------------------------------------------------------------


def _a_trial(study):
    return sorted((study / "trials").rglob("*.npz"))[0]


def _copy_to_another_name(study):
    first = _a_trial(study)
    return first, shutil.copy(first, first.with_name("copy.npz"))


def _copy_to_a_subfolder(study):
    first = _a_trial(study)
    (first.parent / "old").mkdir()
    return first, shutil.copy(first, first.parent / "old" / first.name)


def _copy_to_another_participant(study):
    first = _a_trial(study)
    other = next(p for p in (study / "trials").iterdir() if p != first.parent)
    return first, shutil.copy(first, other / "moved.npz")


def _copy_beside_trials(study):
    first = _a_trial(study)
    return first, shutil.copy(first, study / "trials" / "stray.npz")


@pytest.mark.parametrize("copy", [_copy_to_another_name, _copy_to_a_subfolder,
                                  _copy_to_another_participant, _copy_beside_trials])
def test_a_duplicate_trial_is_refused_naming_both_files(study, capsys, copy):
    first, second = copy(study)
    CASES.refused(lambda: load_trials(study), ArgumentError, "hold the same trial")
    capsys.readouterr()
    kind, code = CASES.run(lambda: main(["report", str(study)]))
    assert kind == "accepted" and code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(first) in err and str(second.name) in err
    assert not (study / "report.md").exists()


def test_the_study_without_copies_reports(study):
    records, bad = load_trials(study)
    assert bad == [] and len({(r.participant, r.paradigm, r.phase, r.trial)
                              for r in records}) == len(records)
    kind, code = CASES.run(lambda: main(["report", str(study)]))
    assert kind == "accepted" and code == 0


def test_a_sweep_folder_is_refused_cell_by_cell_it_reports(sweep, capsys):
    CASES.refused(lambda: load_trials(sweep), ArgumentError, "sweep.*report each cell")
    capsys.readouterr()
    assert CASES.run(lambda: main(["report", str(sweep)])) == ("accepted", 2)
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "cells/000/study.json" in err and "cells/001/study.json" in err
    assert CASES.run(lambda: main(["report", str(sweep / "cells" / "000")])) == ("accepted", 0)


@pytest.mark.parametrize("where", ["side-by-side", "one-inside-the-other"])
def test_a_folder_of_two_studies_is_refused(study, tmp_path, where):
    if where == "side-by-side":
        parent = tmp_path / "two"
        shutil.move(study, parent / "a")
        shutil.copytree(parent / "a", parent / "b")
    else:  # a study copied inside another
        parent = study
        shutil.copytree(study, tmp_path / "inner")
        shutil.move(tmp_path / "inner", study / "inner")
    CASES.refused(lambda: load_trials(parent), ArgumentError, "2 studies")
    assert CASES.run(lambda: main(["report", str(parent)])) == ("accepted", 2)


STUDY_JSON = {
    "truncated": lambda text: text[: len(text) // 2],
    "empty": lambda text: "",
    "an array": lambda text: "[]",
    "not UTF-8": lambda text: "\udcff",
    "no config": lambda text: json.dumps({"version": 1}),
    "config a string": lambda text: json.dumps({"version": 1, "config": "lunar_lander"}),
    "scenario a number": lambda text: json.dumps({"version": 1, "config": {"scenario": 3}}),
}


@pytest.mark.parametrize("name", STUDY_JSON)
def test_report_refuses_a_damaged_study_json(study, capsys, name):
    path = study / "study.json"
    path.write_bytes(STUDY_JSON[name](path.read_text()).encode("utf-8", "surrogateescape"))
    CASES.refused(lambda: study_scenario(study), ArgumentError, "study.json")
    capsys.readouterr()
    assert CASES.run(lambda: main(["report", str(study)])) == ("accepted", 2)
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and "Traceback" not in err
    assert not (study / "report.md").exists()


def test_a_study_json_that_is_a_folder_is_refused(study):
    (study / "study.json").unlink()
    (study / "study.json").mkdir()
    CASES.refused(lambda: study_scenario(study), ArgumentError, "study.json")
