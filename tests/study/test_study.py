import csv
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import solvers
from mpc_koopman.core.errors import ModelFileError
from mpc_koopman.study import (
    StudyConfig,
    TrialRecord,
    latin_square,
    paradigm_order,
    report,
    run,
    trial_path,
    trial_seed,
)
from mpc_koopman.study.analysis import _groups, analyse, load_trials
from scenarios.lunar_lander import make_task

SMALL = dict(participants=2, trials=2, observed=2, general=1, max_training=3)
# the same study through the command line (seed 3, as the small_study fixture)
CLI_SMALL = [
    sys.executable,
    "-m",
    "mpc_koopman.cli",
    "study",
    "--participants",
    "2",
    "--trials",
    "2",
    "--observed",
    "2",
    "--max-training",
    "3",
    "--general",
    "1",
    "--seed",
    "3",
    "--no-progress",
]


@pytest.fixture(scope="module")
def task():
    return make_task()


@pytest.fixture(scope="module")
def small_study(task, tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    results = run(StudyConfig(seed=3, **SMALL), task, out, progress=False)
    return out, results


@pytest.mark.parametrize("n", [2, 4, 6])
def test_latin_square_is_balanced(n):
    L = latin_square(n)
    for line in list(L) + list(L.T):
        assert sorted(line) == list(range(n))
    pairs = [(r[i], r[i + 1]) for r in L for i in range(n - 1)]
    assert sorted(pairs) == sorted(itertools.permutations(range(n), 2))  # each pair once


def test_paradigm_orders_cycle_and_counterbalance():
    orders = [paradigm_order(i) for i in range(8)]
    assert orders[:4] == orders[4:]
    for pos in range(4):
        assert sorted(o[pos] for o in orders[:4]) == ["expert", "general", "individual", "user"]
    with pytest.raises(ValueError, match="even n"):
        latin_square(3)


def test_trial_seeds_are_stable_and_distinct():
    a = trial_seed(1, "P01", "paradigm", "user", 0)
    assert a == trial_seed(1, "P01", "paradigm", "user", 0)
    others = {
        trial_seed(1, "P01", "paradigm", "user", 1),
        trial_seed(1, "P02", "paradigm", "user", 0),
        trial_seed(2, "P01", "paradigm", "user", 0),
        trial_seed(1, "P01", "paradigm", "expert", 0),
    }
    assert a not in others and len(others) == 4


def test_record_round_trip_and_damage(tmp_path):
    rng = np.random.default_rng(0)
    rec = TrialRecord(
        "P01",
        "user",
        "paradigm",
        3,
        42,
        rng.standard_normal((6, 6)),
        rng.standard_normal((5, 2)),
        np.full((5, 2), np.nan),
        rng.standard_normal((5, 2)),
        "crash",
        0.02,
        {"position": 1},
    )
    path = rec.save(trial_path(tmp_path, "P01", "paradigm", "user", 3))
    assert path.name == "paradigm-user-003.npz"
    back = TrialRecord.load(path)
    np.testing.assert_array_equal(back.X, rec.X)
    assert (back.outcome, back.steps, back.extra, back.success) == (
        "crash",
        5,
        {"position": 1},
        False,
    )
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ModelFileError, match="not a readable trial file"):
        TrialRecord.load(path)
    # metadata without a participant: named, and listed as unreadable by the analysis
    rec.save(path)
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    meta = json.loads(str(arrays["meta"]))
    del meta["participant"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    with pytest.raises(ModelFileError, match=r"metadata lacks \['participant'\]"):
        TrialRecord.load(path)
    records, bad = load_trials(tmp_path)
    assert records == [] and "lacks ['participant']" in bad[0]
    arrays["U_opt"] = np.zeros((5, 3))
    arrays["meta"] = np.array(json.dumps(rec.meta()))
    np.savez(path, **arrays)
    with pytest.raises(ModelFileError, match="array shapes disagree"):
        TrialRecord.load(path)


def test_study_writes_the_report_set(small_study):
    out, results = small_study
    for name in [
        "trials.csv",
        "results.json",
        "report.md",
        "study.json",
        "measures.png",
        "agreement.png",
        "ergodicity.png",
        "heatmaps.png",
    ]:
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader(open(out / "trials.csv")))
    phases = {r["phase"] for r in rows}
    assert phases >= {"training", "observation", "paradigm"}
    paradigm_rows = [r for r in rows if r["phase"] == "paradigm"]
    assert len(paradigm_rows) == 2 * 4 * 2
    assert len(list((out / "trials").rglob("*.npz"))) == len(rows)
    assert {f["measure"] for f in results["findings"]} == {
        "success",
        "time_s",
        "path_length",
        "cost",
        "agreement",
        "ergodicity",
    }
    for m in ("P01", "P02", "general", "expert"):
        assert (out / "models" / f"{m}.npz").exists()
    # user trials carry no u*, shared ones do
    for r in paradigm_rows:
        assert (r["agreement"] == "nan") == (r["paradigm"] == "user")


def test_paradigm_blocks_follow_the_latin_square(small_study):
    out, _ = small_study
    rows = [r for r in csv.DictReader(open(out / "trials.csv")) if r["phase"] == "paradigm"]
    for i, pid in enumerate(["P01", "P02"]):
        seen = [r["paradigm"] for r in rows if r["participant"] == pid and r["trial"] == "0"]
        assert seen == paradigm_order(i)


def test_report_reproduces_trials_csv(small_study, task):
    from mpc_koopman.study import report

    out, _ = small_study
    before = (out / "trials.csv").read_text()
    report(out, task)
    assert (out / "trials.csv").read_text() == before


def test_same_seed_same_csv_any_workers(task, tmp_path):
    cfg = StudyConfig(seed=5, **SMALL)
    run(cfg, task, tmp_path / "a", progress=False)
    with ProcessPoolExecutor(2) as pool:
        run(cfg, task, tmp_path / "b", executor=pool, progress=False)
    assert (tmp_path / "a" / "trials.csv").read_text() == (
        tmp_path / "b" / "trials.csv"
    ).read_text()
    run(StudyConfig(seed=6, **SMALL), task, tmp_path / "c", progress=False)
    assert (tmp_path / "a" / "trials.csv").read_text() != (
        tmp_path / "c" / "trials.csv"
    ).read_text()


def test_dask_local_cluster_gives_the_same_csv(task, tmp_path, small_study):
    """Through the library (Client.get_executor()) and through ``study --scheduler``."""
    distributed = pytest.importorskip("dask.distributed")
    want = (small_study[0] / "trials.csv").read_text()
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            run(
                StudyConfig(seed=3, **SMALL),
                task,
                tmp_path / "d",
                executor=client.get_executor(),
                progress=False,
            )
        subprocess.run(
            CLI_SMALL + ["--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "cli")],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    assert (tmp_path / "d" / "trials.csv").read_text() == want
    assert (tmp_path / "cli" / "trials.csv").read_text() == want


def test_killed_study_resumes_to_the_same_csv(tmp_path, small_study):
    args = CLI_SMALL + ["--out", str(tmp_path / "k")]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while len(list((tmp_path / "k").rglob("*.npz"))) < 6 and proc.poll() is None:
        assert time.monotonic() < deadline, "study wrote no trials"
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    files = list((tmp_path / "k" / "trials").rglob("*.npz"))
    for f in files:  # a kill mid-write leaves at most a hidden .part file, never a partial trial
        TrialRecord.load(f)
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, env=dict(os.environ))
    assert len(files) < len(list((tmp_path / "k" / "trials").rglob("*.npz")))
    assert not list((tmp_path / "k").rglob("*.part"))  # the rerun swept the leftovers
    assert (tmp_path / "k" / "trials.csv").read_text() == (
        small_study[0] / "trials.csv"
    ).read_text()


def test_units_of_analysis():
    rows = []
    for p, para, succ, t in [
        ("A", "user", 1, 2.0),
        ("A", "user", 0, 9.0),
        ("A", "expert", 1, 1.0),
        ("B", "user", 1, 4.0),
        ("B", "expert", 0, 7.0),
    ]:
        rows.append(
            {
                "phase": "paradigm",
                "participant": p,
                "paradigm": para,
                "success": succ,
                "outcome": "success" if succ else "crash",
                "time_s": t,
                "path_length": t,
                "cost": t,
                "agreement": 0.5,
                "ergodicity": t,
            }
        )
    g = _groups(rows, "time_s")
    assert g["user"] == [2.0, 4.0]  # means over successful trials per participant
    assert g["expert"][0] == 1.0 and np.isnan(g["expert"][1])  # B never succeeded: NaN
    assert _groups(rows, "success")["user"] == [0.5, 1.0]
    assert _groups(rows, "ergodicity")["user"] == [2.0, 9.0, 4.0]  # per trial
    assert set(_groups(rows, "agreement")) == {"individual", "general", "expert"}


def test_findings_are_judged_from_the_numbers():
    rng = np.random.default_rng(0)
    rows = []
    for p in (f"P{i}" for i in range(12)):
        for para, mu in [("user", 10.0), ("individual", 5.0), ("general", 5.1), ("expert", 4.9)]:
            for _ in range(3):
                v = mu + rng.normal(0, 0.5)
                rows.append(
                    {
                        "phase": "paradigm",
                        "participant": p,
                        "paradigm": para,
                        "outcome": "success",
                        "success": 1,
                        "time_s": v,
                        "path_length": v,
                        "cost": v,
                        "agreement": 0.7 + rng.normal(0, 0.01),
                        "ergodicity": v,
                    }
                )
    found = {f["measure"]: f["reproduced"] for f in analyse(rows)["findings"]}
    assert found["time_s"] and found["path_length"] and found["cost"] and found["ergodicity"]
    assert found["agreement"]
    assert not found["success"]  # every trial succeeded: no upward trend to see


def test_config_checks():
    with pytest.raises(ValueError, match="controller must be 'lqr' or 'mpc'"):
        StudyConfig(controller="pid")
    with pytest.raises(ValueError, match="`trials == 0`, must be >= 1"):
        StudyConfig(trials=0)
    with pytest.raises(KeyError, match="unknown gate 'halfplane'"):
        StudyConfig(gate="halfplane")
    with pytest.raises(solvers.SolverNotFound, match="'nosuch' is not available"):
        StudyConfig(controller="mpc", solver="nosuch")
    with pytest.raises(TypeError, match="config must be a StudyConfig"):
        run({"trials": 1}, None, "x")


def test_resume_refuses_other_options(small_study, task):
    out, _ = small_study
    with pytest.raises(ValueError, match=r"holds a study with other options \(gate: 'half-plane'"):
        run(StudyConfig(seed=3, gate="autonomy", **SMALL), task, out, progress=False)


def test_resume_refuses_a_study_of_another_version(small_study, task, tmp_path):
    """A folder flown by an earlier version (no "version" in study.json: version 1, whose
    lander carried a crash's contact correction into the next episode) is not resumed."""
    out, _ = small_study
    old = tmp_path / "old"
    old.mkdir()
    described = json.loads((out / "study.json").read_text())
    del described["version"]
    (old / "study.json").write_text(json.dumps(described))
    with pytest.raises(ValueError, match=r"study version 1, this one flies version 2"):
        run(StudyConfig(seed=3, **SMALL), task, old, progress=False)


def test_demo_command_writes_the_report_set(tmp_path, capsys):
    from mpc_koopman.cli import main

    out = tmp_path / "demo"
    assert (
        main(
            [
                "demo",
                "--participants",
                "1",
                "--trials",
                "1",
                "--observed",
                "2",
                "--max-training",
                "1",
                "--general",
                "1",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "report:" in printed and "success" in printed
    for name in ("trials.csv", "results.json", "report.md", "measures.png", "heatmaps.png"):
        assert (out / name).exists(), name
    assert main(["demo", "--help"]) == 0
    assert "16 participants" in capsys.readouterr().out


def test_results_carry_power_model_quality_and_why_a_finding_failed(small_study):
    out, results = small_study
    saved = json.loads((out / "results.json").read_text())
    for m, s in saved["power"].items():
        assert set(s) == {"cohens_f", "power", "n_per_group_80", "pairs"}, m
        for pair in s["pairs"].values():
            assert pair["verdict"] in ("present", "absent", "underpowered", "-")
    for f in saved["findings"]:
        if not f["reproduced"] and "not testable" not in f["detail"]:
            assert "power" in f["detail"] or " - user " in f["detail"], f
    quality = saved["model_quality"]
    assert {"P01", "P02", "general", "expert"} <= set(quality)
    for q in quality.values():
        assert 0.0 <= q["autonomous_success"] <= 1.0
        assert q["prediction_error"] is None or q["prediction_error"] > 0.0
    text = (out / "report.md").read_text()
    assert "## Effect sizes and power" in text and "## Model quality" in text
    assert "## Within-subject analysis" not in text


def test_the_within_subject_analysis_is_an_option_of_the_report(small_study, task):
    out, _ = small_study
    results = report(out, task, within=True)
    assert set(results["within_subject"]) == {"anova_rm", "mixed_success"}
    assert "## Within-subject analysis" in (out / "report.md").read_text()
    report(out, task)  # leave the fixture's folder as the other tests expect it
