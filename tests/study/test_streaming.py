"""A study's trials stream: its rows are made from trial files read one at a time (as the
report's one pass does), and run_study's records are files on disk, so the memory taken is
bounded by a few trials, not by the study's size (issue 28; measured with tracemalloc,
never timed)."""

import tracemalloc

import numpy as np
import pytest

from mpc_koopman.cli import load_scenario
from mpc_koopman.rollout import PARADIGMS, TrialFiles, TrialRecord, trial_path
from mpc_koopman.study import StudyConfig, run_study
from mpc_koopman.study.analysis import heatmaps, sort_rows, trial_rows, write_csv
from mpc_koopman.study.model_quality import HeldOut

STEPS = 2000  # steps per synthetic trial: one record is large beside the rest of a row


def _write_trials(out, task, n, seed=0):
    """``n`` paradigm trials (the paradigms in turn) with random-walk states, on disk."""
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        paradigm = PARADIGMS[i % len(PARADIGMS)]
        X = np.cumsum(0.01 * rng.standard_normal((STEPS + 1, task.nx)), axis=0)
        U = rng.uniform(-1, 1, (STEPS, task.nu))
        rec = TrialRecord(participant=f"P{i // 8:02d}", paradigm=paradigm, phase="paradigm",
                          trial=i % 8 // 4, seed=1000 + i, X=X, U_user=U, U_opt=U, U_applied=U,
                          outcome="success" if i % 3 else "crash", dt=task.dt,
                          extra={"position": i % 4 // 1})
        paths.append(rec.save(trial_path(out, rec.participant, "paradigm", paradigm,
                                         rec.trial)))
    return paths


def _peak(f):
    """Peak bytes traced while ``f()`` runs, beyond what was held before."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        result = f()
        return tracemalloc.get_traced_memory()[1] - base, result
    finally:
        tracemalloc.stop()


@pytest.fixture(scope="module")
def task():
    return load_scenario("lunar_lander")


@pytest.fixture(scope="module")
def folder(tmp_path_factory, task):
    out = tmp_path_factory.mktemp("stream")
    return out, _write_trials(out, task, 48)


def test_trial_rows_read_one_trial_at_a_time(folder, task):
    out, paths = folder
    one = TrialRecord.load(paths[0])
    record_bytes = sum(getattr(one, k).nbytes for k in ("X", "U_user", "U_opt", "U_applied"))
    streamed, rows = _peak(lambda: trial_rows(TrialFiles(paths), task))
    held, rows_held = _peak(lambda: trial_rows([TrialRecord.load(p) for p in paths], task))
    assert rows == rows_held  # the same rows, the same order
    assert held > 0.5 * len(paths) * record_bytes  # (the measure sees records held)
    assert streamed < 6 * record_bytes, (streamed, record_bytes)


def test_run_study_records_are_files(tmp_path, task):
    """run_study returns its trials as files (read when iterated), in the order flown, and
    they are the trials it wrote."""
    cfg = StudyConfig(participants=2, trials=1, observed=1, max_training=3, general=1)
    ran = run_study(cfg, task, tmp_path, progress=False)
    records = ran["records"]
    assert isinstance(records, TrialFiles)
    on_disk = sorted((tmp_path / "trials").rglob("*.npz"))
    assert sorted(records.paths) == on_disk
    first = records[0]
    assert isinstance(first, TrialRecord) and first.phase == "training"
    assert [r.seed for r in records] == [TrialRecord.load(p).seed for p in records.paths]
    # the rows and heat maps measured where the trials flew: the report's, from the files
    assert len(ran["rows"]) == len(records)
    write_csv(sort_rows(ran["rows"], ran["population"]), tmp_path / "flown.csv")
    write_csv(trial_rows(records, task, ran["population"]), tmp_path / "read.csv")
    assert (tmp_path / "flown.csv").read_bytes() == (tmp_path / "read.csv").read_bytes()
    maps, _ = heatmaps(records, task)
    assert set(maps) == set(ran["heatmaps"])
    for key, value in maps.items():
        np.testing.assert_allclose(ran["heatmaps"][key], value, rtol=1e-12, atol=0)


def test_held_out_keeps_the_smallest_seeds_in_order(folder, task):
    _, paths = folder
    records = [TrialRecord.load(p) for p in paths]
    users = [r for r in records if r.paradigm == "user"]
    held = HeldOut(5)
    for rec in reversed(records):
        held.offer(rec)
    kept = held.records()
    assert sorted(r.seed for r in kept) == sorted(r.seed for r in users)[:5]
    assert [r.seed for r in kept] == sorted((r.seed for r in kept), reverse=True)  # as offered
