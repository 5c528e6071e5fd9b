"""A resume takes from disk only the files of its own trials, and workers die with their
parent."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.rollout import is_trial_of
from mpc_koopman.study import StudyConfig, TrialRecord, run
from mpc_koopman.study.runner import load_or_fly
from scenarios.lunar_lander import make_task

SMALL = dict(participants=1, trials=1, observed=2, general=1, max_training=2)
TASK = make_task()


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """Two small studies, seeds 1 and 2."""
    root = tmp_path_factory.mktemp("studies")
    for seed in (1, 2):
        run(StudyConfig(seed=seed, **SMALL), TASK, root / f"s{seed}", progress=False)
    return root


def copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_a_folder_of_trials_without_study_json_is_refused(studies, tmp_path):
    out = copy(studies / "s1", tmp_path / "s")
    (out / "study.json").unlink()
    with pytest.raises(ArgumentError, match="no study.json"):
        run(StudyConfig(seed=2, **SMALL), TASK, out, progress=False)
    args = ["study", "--seed", "2", "--participants", "1", "--trials", "1", "--observed", "2"]
    args += ["--general", "1", "--max-training", "2", "--no-progress", "--out", str(out)]
    assert main(args) == 2


def test_a_foreign_trial_is_flown_again_and_said(studies, tmp_path):
    out = copy(studies / "s1", tmp_path / "s")
    rel = sorted(p.relative_to(studies / "s2") for p in (studies / "s2").rglob("*.npz"))
    target = next(r for r in rel if r.name.startswith("paradigm-user"))
    shutil.copy(studies / "s2" / target, out / target)  # seed 2's trial in seed 1's folder
    assert TrialRecord.load(out / target).seed != TrialRecord.load(studies / "s1" / target).seed
    with pytest.warns(UserWarning, match="another trial"):
        run(StudyConfig(seed=1, **SMALL), TASK, out, progress=False)
    assert (out / "trials.csv").read_text() == (studies / "s1" / "trials.csv").read_text()
    assert TrialRecord.load(out / target).seed == TrialRecord.load(studies / "s1" / target).seed


def test_a_trial_of_other_options_is_flown_again(studies, tmp_path):
    """Same seed and path, but the options digest in the file differs."""
    out = copy(studies / "s1", tmp_path / "s")
    path = next((out / "trials").rglob("paradigm-individual-*.npz"))
    rec = TrialRecord.load(path)
    rec.extra["study"] = "0" * 16
    rec.save(path)
    with pytest.warns(UserWarning, match="other options"):
        run(StudyConfig(seed=1, **SMALL), TASK, out, progress=False)
    assert TrialRecord.load(path).extra["study"] == StudyConfig(seed=1, **SMALL).digest()
    assert (out / "trials.csv").read_text() == (studies / "s1" / "trials.csv").read_text()


def test_a_complete_resume_flies_nothing_and_warns_nothing(studies, tmp_path):
    out = copy(studies / "s1", tmp_path / "s")
    before = {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*.npz")}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run(StudyConfig(seed=1, **SMALL), TASK, out, progress=False)
    assert {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*.npz")} == before


def test_the_default_pilot_resumes_as_the_heuristic_by_name_and_another_family_is_refused(
        studies, tmp_path):
    """``--pilot heuristic`` is the default family, so it resumes a study flown without
    ``--pilot`` (the digest already says they are one study); another family is refused."""
    out = copy(studies / "s1", tmp_path / "s")
    before = {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*.npz")}
    run(StudyConfig(seed=1, pilot="heuristic", **SMALL), TASK, out, progress=False)
    assert {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*.npz")} == before
    with pytest.raises(ArgumentError, match="other options \\(pilot: 'heuristic' -> 'cloned'\\)"):
        run(StudyConfig(seed=1, pilot="cloned", **SMALL), TASK, out, progress=False)


@pytest.mark.parametrize(
    "content",
    [b"", b"{", b"[1, 2]", b'"text"', b'{"version": 2}', b'{"config": 3}', b"\xff\xfe\x00"],
    ids=["empty", "truncated", "list", "string", "no-config", "config-int", "binary"],
)
def test_a_damaged_study_json_is_refused_by_name(studies, tmp_path, content):
    out = copy(studies / "s1", tmp_path / "s")
    (out / "study.json").write_bytes(content)
    with pytest.raises(ArgumentError, match="study.json"):
        run(StudyConfig(seed=1, **SMALL), TASK, out, progress=False)


def test_a_session_never_overwrites_another_trial(studies, tmp_path):
    """The participant program's resume: a readable file of another trial is refused."""
    path = next((studies / "s1" / "trials").rglob("paradigm-user-*.npz"))
    rec = TrialRecord.load(path)
    meta = {k: getattr(rec, k) for k in ("participant", "paradigm", "phase", "trial", "dt")}
    meta["extra"] = rec.extra
    assert is_trial_of(rec, rec.seed, meta)
    assert load_or_fly(path, None, rec.seed, meta).seed == rec.seed  # found, not flown
    assert not is_trial_of(rec, rec.seed + 1, meta)
    assert not is_trial_of(rec, rec.seed, dict(meta, trial=rec.trial + 1))
    with pytest.raises(ArgumentError, match="another trial"):
        load_or_fly(path, None, rec.seed + 1, meta)
    damaged = tmp_path / "d.npz"
    damaged.write_bytes(path.read_bytes()[:100])
    with pytest.warns(UserWarning, match="again"):
        got = load_or_fly(damaged, lambda: rec, rec.seed, meta)
    assert got is rec and TrialRecord.load(damaged).seed == rec.seed


def test_trial_files_carry_the_options_digest(studies):
    want = StudyConfig(seed=1, **SMALL).digest()
    for path in (studies / "s1" / "trials").rglob("*.npz"):
        assert TrialRecord.load(path).extra["study"] == want
    assert StudyConfig(seed=2, **SMALL).digest() != want
    assert json.loads((studies / "s1" / "study.json").read_text())["config"]["seed"] == 1


# -- worker processes ---------------------------------------------------------------------

POOL = textwrap.dedent(
    """
    import os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from mpc_koopman.study.workers import die_with_parent

    pool = ProcessPoolExecutor(2, initializer=die_with_parent, initargs=(os.getpid(),))
    pids = set()
    while len(pids) < 2:  # until both workers have run a job
        pids |= {f.result() for f in [pool.submit(os.getpid) for _ in range(8)]}
    print(" ".join(map(str, sorted(pids))), flush=True)
    time.sleep(600)
    """
)


def alive(pid):
    """Whether ``pid`` runs (a zombie, dead but not reaped, counts as dead)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            state = next(line for line in fh if line.startswith("State:"))
    except (FileNotFoundError, ProcessLookupError):
        return False
    return "Z" not in state.split()[1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_exit_when_their_parent_is_killed(sig):
    proc = subprocess.Popen([sys.executable, "-c", POOL], stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in proc.stdout.readline().split()]
    try:
        assert len(pids) == 2 and all(alive(p) for p in pids)
        proc.send_signal(sig)
        proc.wait(10)
        deadline = time.monotonic() + 10
        while any(alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(alive(p) for p in pids), "workers outlived their parent"
    finally:
        for p in [proc.pid, *pids]:
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
