"""Names that become paths cannot leave ``--out``: participant IDs, phases, paradigms.

Each CLI case runs in a fresh working folder with ``--out`` inside it; afterwards the whole
folder is walked, and nothing may exist outside ``--out`` but the model cache the test points
``MPC_KOOPMAN_CACHE`` at.
"""

import json
from pathlib import Path

import pytest

from mpc_koopman.app.session import participant_row
from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_name
from mpc_koopman.study import trial_path

UNSAFE = [
    "../evil",
    "../../evil",
    "..",
    ".",
    "/tmp/evil",
    "a/b",
    "a\\b",
    "",
    " P01",
    "P01\n",
    ".hidden",
    "P" * 65,
    "P01\x00",
    "C:evil",
]


def tree(root, *skip):
    """Every path under ``root`` (relative), leaving out the folders ``skip`` and their
    contents."""
    found = set()
    for p in root.rglob("*"):
        rel = p.relative_to(root)
        if not any(rel.parts[: len(s.parts)] == s.parts for s in skip):
            found.add(rel)
    return found


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A working folder (the current directory) with a cache beside the output folder."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))
    return tmp_path


@pytest.mark.parametrize("name", UNSAFE)
def test_unsafe_names_are_refused(name):
    with pytest.raises(ArgumentError, match="not a safe name|must be a string"):
        check_name(name, "participant")
    with pytest.raises(ArgumentError):
        trial_path("out", name, "paradigm", "user", 0)


@pytest.mark.parametrize("name", ["P01", "play", "p-3_b", "7", "A" * 64])
def test_safe_names_pass(name, tmp_path):
    assert check_name(name, "participant") == name
    path = trial_path(tmp_path, name, "observation", "none", 2)
    assert path.parent.parent == tmp_path / "trials"


@pytest.mark.parametrize(
    "phase, paradigm, trial",
    [("../x", "user", 0), ("paradigm", "../x", 0), ("paradigm", "user", -1), ("x", "user", 0)],
)
def test_trial_path_refuses_other_fields(phase, paradigm, trial):
    with pytest.raises(ArgumentError):
        trial_path("out", "P01", phase, paradigm, trial)


def test_session_refuses_an_unsafe_id():
    with pytest.raises(ArgumentError, match="not a safe name"):
        participant_row("../../P03")


@pytest.mark.parametrize("name", ["../../evil", "../evil", "/tmp/evil", "a/b", ".."])
def test_play_writes_nothing_outside_out(work, name, capsys):
    out = work / "cwd" / "out"
    argv = ["play", "--participant", name, "--out", str(out), "--headless", "--frames", "5"]
    assert main(argv) == 2
    assert "not a safe name" in capsys.readouterr().err
    assert tree(work) == {Path("cwd")}


@pytest.mark.parametrize("name", ["../../P03", "../P03", "/tmp/P03"])
def test_session_writes_nothing_outside_out(work, name, capsys):
    out = work / "cwd" / "out"
    argv = ["session", "--participant", name, "--out", str(out), "--general", "pilot"]
    argv += ["--expert", "pilot", "--headless"]
    assert main(argv) == 2
    assert "not a safe name" in capsys.readouterr().err
    assert tree(work) == {Path("cwd")}


def test_a_play_run_writes_only_under_out(work, capsys):
    """A real headless run: its trial, its log, and nothing else outside the cache."""
    script = work / "script.json"
    script.write_text(json.dumps({"per_trial": [{"frame": 0, "type": "keydown", "key": "up"}]}))
    before = tree(work)
    out = work / "cwd" / "out"
    argv = ["play", "--participant", "P09", "--out", str(out), "--headless", "--frames", "30"]
    assert main([*argv, "--input-script", str(script)]) == 0
    assert tree(work, Path("cwd/out"), Path("cache")) == before
    written = tree(out)
    assert Path("trials/P09") in written and Path("logs/play.log") in written
    assert all(p.parts[0] in ("trials", "logs") for p in written)
