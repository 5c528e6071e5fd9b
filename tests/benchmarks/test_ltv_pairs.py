"""``benchmarks.ltv.paired_trials``: two studies compared trial by trial (issue 25's lander
comparison of the linear and the relinearised MPC), on small hand-written trials.csv files
whose answer is known."""

import csv
import math

import pytest

from mpc_koopman.benchmarks.ltv import paired_trials
from mpc_koopman.core.errors import ArgumentError

FIELDS = ["participant", "phase", "paradigm", "trial", "seed", "success", "cost"]


def _study(folder, rows):
    folder.mkdir()
    with (folder / "trials.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        for participant, paradigm, trial, success, cost in rows:
            writer.writerow(dict(participant=participant, phase="paradigm", paradigm=paradigm,
                                 trial=trial, seed=100 + trial, success=success, cost=cost))
        writer.writerow(dict(participant="P01", phase="training", paradigm="none", trial=0,
                             seed=1, success=1, cost=1.0))  # (not a paradigm trial: left out)


def test_pairs_tell_more_successes_from_a_higher_cost(tmp_path):
    """b lands two more flights, both costly, and costs the same on the flights both land:
    its mean cost over successes is higher, its cost ratio on the pairs is 1."""
    a = [("P01", "expert", t, int(t < 4), 10.0 + t) for t in range(6)]
    b = [("P01", "expert", t, 1, 10.0 + t if t < 4 else 50.0) for t in range(6)]
    _study(tmp_path / "a", a + [("P02", "expert", 0, 1, 8.0)])  # (P02: unpaired)
    _study(tmp_path / "b", b)
    row = paired_trials(tmp_path / "a", tmp_path / "b")["expert"]
    assert (row["pairs"], row["both"], row["only_a"], row["only_b"]) == (6, 4, 0, 2)
    assert row["success_a"] == pytest.approx(4 / 6) and row["success_b"] == 1.0
    assert row["cost_ratio_median"] == 1.0 and row["cost_ratio_mean"] == 1.0
    assert row["wilcoxon_p"] == 1.0 and row["mcnemar_p"] == pytest.approx(0.5)


def test_a_consistently_costlier_controller_is_significant(tmp_path):
    a = [("P01", "general", t, 1, 10.0) for t in range(12)]
    b = [("P01", "general", t, 1, 10.0 * (1.02 + 0.001 * t)) for t in range(12)]
    _study(tmp_path / "a", a)
    _study(tmp_path / "b", b)
    row = paired_trials(tmp_path / "a", tmp_path / "b")["general"]
    assert row["cost_ratio_median"] == pytest.approx(1.0255) and row["wilcoxon_p"] < 0.001


def test_studies_without_common_trials_are_refused(tmp_path):
    _study(tmp_path / "a", [("P01", "user", 0, 1, 1.0)])
    _study(tmp_path / "b", [("P09", "user", 0, 1, 1.0)])
    with pytest.raises(ArgumentError, match="share no paradigm trial"):
        paired_trials(tmp_path / "a", tmp_path / "b")
    with pytest.raises(ArgumentError, match="no trials.csv"):
        paired_trials(tmp_path / "a", tmp_path / "nowhere")


def test_the_cost_ratio_is_set_beside_the_flights_lengths(tmp_path):
    """b's flights last longer by 1-6 steps in 100 and cost more in proportion."""
    fields = [*FIELDS, "steps"]
    for name, scale in (("a", 0), ("b", 1)):
        (tmp_path / name).mkdir()
        with (tmp_path / name / "trials.csv").open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            for t in range(6):
                steps = 100 + scale * (t + 1)
                writer.writerow(dict(participant="P01", phase="paradigm", paradigm="expert",
                                     trial=t, seed=100 + t, success=1, cost=40.0 * steps,
                                     steps=steps))
    row = paired_trials(tmp_path / "a", tmp_path / "b")["expert"]
    assert row["steps_ratio_mean"] == pytest.approx(1.035)
    assert row["cost_steps_rho"] == pytest.approx(1.0)
    _study(tmp_path / "c", [("P01", "expert", t, 1, 1.0) for t in range(6)])  # (no steps)
    assert math.isnan(paired_trials(tmp_path / "a", tmp_path / "c")["expert"]["cost_steps_rho"])
