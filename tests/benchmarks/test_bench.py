"""``mpc-koopman bench TARGET --quick``: each benchmark runs and writes its JSON of ratios
against a baseline from the same run. (The figures are read by people; the tests check
their structure and that they are finite, positive numbers, never how fast anything is.)"""

import json
import math

import pytest

from mpc_koopman.cli import main


def _positive(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


@pytest.mark.parametrize(
    "target, check",
    [
        ("sim", lambda r: _positive(r["ours"]) and _positive(r["box2d"]) and _positive(r["ratio"])),
        (
            "mpc",
            lambda r: (
                _positive(r["ratio_vs_qpsolvers"])
                and _positive(r["speedup_vs_dpp"])
                and _positive(r["floor_ratio"])
                and all(map(_positive, r["per_solver_us"].values()))
                and 0 <= r["bounded"]["active_states"] <= r["bounded"]["states"]
                and {(row["solver"], row["form"]) for row in r["bounded"]["rows"]}
                >= {("daqp", "condensed"), ("daqp", "sparse")}
                and all(_positive(row["warm_median_us"]) and _positive(row["cold_p95_us"])
                        for row in r["bounded"]["rows"])
                and sum(row["auto"] for row in r["bounded"]["rows"])
                == len({row["solver"] for row in r["bounded"]["rows"]})
                and all(_positive(r["study_states"][name]["median_ratio"])
                        and _positive(r["study_states"][name]["p99_ratio"])
                        for name in ("daqp", "boxqp"))
                and 0 <= r["study_states"]["active_share"] <= 1
            ),
        ),
        (
            "study",
            lambda r: (
                set(r["cost_in_raw_steps"]) == {"raw", "user", "lqr", "mpc"}
                and r["cost_in_raw_steps"]["raw"] == 1.0
                and all(map(_positive, r["cost_in_raw_steps"].values()))
                and all(map(_positive, r["cost_in_raw_steps_median"].values()))
                and r["study_4x3_lqr"]["steps"] > 0
                and _positive(r["study_4x3_mpc"]["cost_in_raw_steps"])
            ),
        ),
        (
            "edmd",
            lambda r: (
                [row["basis"] for row in r["rows"]] == ["linear", "poly:degree=3"]
                and all(
                    _positive(row["time_ratio"]) and _positive(row["memory_ratio"])
                    for row in r["rows"]
                )
            ),
        ),
    ],
    ids=["sim", "mpc", "study", "edmd"],
)
def test_quick_benchmark_writes_its_ratios(target, check, tmp_path):
    assert main(["bench", target, "--quick", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / f"bench-{target}.json").read_text())
    assert check(result), result


def test_quick_state_bounds_benchmark_says_where_its_warm_tail_comes_from(tmp_path):
    """``bench mpc --state-bounds``: per back end the warm and cold figures along the
    trials, and the warm tail split into each trial's second call and the rest."""
    assert main(["bench", "mpc", "--state-bounds", "--quick", "--out", str(tmp_path)]) == 0
    along = json.loads((tmp_path / "bench-mpc.json").read_text())["along"]
    assert 0 < along["active_share"] <= 1 and along["states"] > 0
    for name in ("daqp", "rowqp"):
        row = along[name]
        assert all(_positive(row[key]) for key in (
            "warm_median_us", "warm_p99_us", "cold_median_us", "second_median_us",
            "second_max_us", "warm_p99_later_us")), row
        assert row["second_median_us"] <= row["second_max_us"]
        assert row["warm_median_us"] <= row["warm_p99_us"]
        assert row["tail_iterations"] >= 1  # (the slowest calls are solves, not shortcuts)
        assert row["max_du"] < 1e-6
