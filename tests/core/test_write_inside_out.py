"""Every folder the toolkit writes into resolves inside --out: a subfolder that is a symlink
to a folder elsewhere (``trials``, a participant's folder, ``models``, a sweep's
``cells/NNN``, a session's folders) is refused with a one-line ArgumentError naming the path,
before anything is flown or written through it (issue 23, class 10)."""

import os

import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import inside
from mpc_koopman.rollout import trial_path
from mpc_koopman.session import PlaySession, StudySession
from mpc_koopman.session.models import pilot_model
from mpc_koopman.study import StudyConfig, run
from scenarios.lunar_lander import make_task
from tests.cases import Cases

TASK = make_task()
CASES = Cases("core: writes inside --out")
_report_cases = CASES.fixture()
SMALL = ["--participants", "1", "--trials", "1", "--observed", "1", "--no-progress"]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def link(tmp_path, *parts):
    """``tmp_path/o/<parts>`` a symlink to ``tmp_path/elsewhere`` (empty); returns both."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(exist_ok=True)
    path = tmp_path.joinpath("o", *parts)
    path.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(elsewhere, path, target_is_directory=True)
    return path, elsewhere


def exit_code(argv):
    kind, code = CASES.run(lambda: main(argv))
    assert kind == "accepted"
    return code


def test_inside_keeps_paths_below_the_root_and_refuses_the_others(tmp_path):
    root = tmp_path / "o"
    kind, path = CASES.run(lambda: inside(root, "trials", "P01", "a.npz"))
    assert kind == "accepted" and path == root / "trials" / "P01" / "a.npz"
    real_root = tmp_path / "real"
    real_root.mkdir()
    os.symlink(real_root, tmp_path / "alias")  # --out itself may be a symlink
    assert CASES.run(lambda: inside(tmp_path / "alias", "models"))[0] == "accepted"
    CASES.refused(lambda: inside(root, "..", "x"), ArgumentError, "outside the output folder")
    loop = root / "loop"
    root.mkdir(exist_ok=True)
    os.symlink(loop, loop)
    CASES.refused(lambda: inside(root, "loop", "x"), ArgumentError, "loop")
    bad, _ = link(tmp_path, "trials")
    CASES.refused(lambda: trial_path(tmp_path / "o", "P01", "training", "none", 0),
                  ArgumentError, f"{bad}/P01/training-none-000.npz resolves to")


@pytest.mark.parametrize("parts", [("trials",), ("trials", "P01"), ("models",)])
def test_a_study_refuses_a_symlinked_folder_before_flying(tmp_path, capsys, parts):
    bad, elsewhere = link(tmp_path, *parts)
    assert exit_code(["study", *SMALL, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "outside the output folder" in err
    assert len(err.strip().splitlines()) == 1
    assert list(elsewhere.iterdir()) == []
    assert not list((tmp_path / "o").rglob("*.npz"))
    config = StudyConfig(participants=1, trials=1, observed=1)
    CASES.refused(lambda: run(config, TASK, tmp_path / "o", progress=False), ArgumentError,
                  "outside the output folder")
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize("parts", [("cells", "003"), ("cells",)])
def test_a_sweep_refuses_a_symlinked_cell_folder_before_its_first_cell(tmp_path, capsys,
                                                                      parts):
    bad, elsewhere = link(tmp_path, *parts)
    argv = ["sweep", "--grid", "burst_rate=0,0.1", "--gate", "half-plane", "--gate", "replace",
            "--participants", "1", "--trials", "1", "--no-progress", "--out",
            str(tmp_path / "o")]
    assert exit_code(argv) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "outside the output folder" in err
    assert list(elsewhere.iterdir()) == []
    assert not list((tmp_path / "o").rglob("*.npz"))  # cells 000-002 not flown either


@pytest.mark.parametrize("parts", [("trials", "P01"), ("trials",), ("models",)])
def test_a_session_refuses_a_symlinked_folder_before_any_trial(tmp_path, parts):
    bad, elsewhere = link(tmp_path, *parts)
    model = pilot_model(TASK, n_episodes=2)
    CASES.refused(lambda: StudySession(TASK, StudyConfig(), "P01", tmp_path / "o",
                                       {"general": model, "expert": model}),
                  ArgumentError, "outside the output folder")
    assert list(elsewhere.iterdir()) == []


def test_the_session_program_refuses_a_symlinked_logs_folder(tmp_path, capsys):
    bad, elsewhere = link(tmp_path, "logs")
    argv = ["session", "--participant", "P01", "--out", str(tmp_path / "o"), "--general",
            "pilot", "--expert", "pilot", "--headless", "--frames", "5"]
    assert exit_code(argv) == 2
    assert f"{bad}/P01.log resolves to" in capsys.readouterr().err
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize("parts", [("trials", "play"), ("trials",)])
def test_play_refuses_a_symlinked_folder_before_flying(tmp_path, parts):
    bad, elsewhere = link(tmp_path, *parts)
    CASES.refused(lambda: PlaySession(TASK, StudyConfig(), tmp_path / "o", paradigm="user"),
                  ArgumentError, "outside the output folder")
    assert list(elsewhere.iterdir()) == []


REPORT_FILES = ["report.md", "results.json", "trials.csv", "measures.png", "heatmaps.png"]


def test_the_report_replaces_a_symlinked_output_file_and_never_writes_through_it(tmp_path,
                                                                                  capsys):
    """``report`` (and a study's own report) writes each table, text and figure atomically:
    an output that is a symlink to a file elsewhere is replaced by the new file, and the
    file elsewhere is left as it was."""
    out = tmp_path / "o"
    assert exit_code(["study", *SMALL, "--general", "1", "--max-training", "1",
                      "--out", str(out)]) == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for name in REPORT_FILES:
        (elsewhere / name).write_text("theirs")
        (out / name).unlink()
        os.symlink(elsewhere / name, out / name)
    assert exit_code(["report", str(out)]) == 0
    for name in REPORT_FILES:
        assert (elsewhere / name).read_text() == "theirs", name
        assert not (out / name).is_symlink() and (out / name).stat().st_size > 0, name
