"""The pilot family as a sweep axis and a study option: cells per family, the comparison
across families (holds, flips in sign or significance), the reports naming the family, and a
sweep over families resumed after a kill giving the same bytes as one never interrupted."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.study import StudyConfig
from mpc_koopman.study.sweep import SweepSpec, cell_config, cells
from mpc_koopman.study.sweep_report import across_families, verdict

SMALL = ["--participants", "2", "--trials", "1", "--no-progress"]
PILOTS = ["--pilot", "heuristic", "--pilot", "crossover:episodes=3"]


def _spec(pilots=(), **base):
    return SweepSpec({"burst_rate": [0.0, 0.05]}, ("half-plane",), ("lqr",), 1,
                     StudyConfig(**base), pilots=tuple(pilots))


def test_the_pilot_axis_is_the_outermost_loop_of_the_cells():
    todo = cells(_spec(("heuristic", "cloned")))
    assert [c["pilot"] for c in todo] == ["heuristic", "heuristic", "cloned", "cloned"]
    assert [cell_config(_spec(("heuristic", "cloned")), c).pilot for c in todo] == \
        ["heuristic", "heuristic", "cloned", "cloned"]
    # without an axis: the cells, their order and sweep.json as before families
    plain = _spec()
    assert [c["point"] for c in cells(plain)] == [c["point"] for c in todo[:2]]
    assert "pilots" not in plain.to_dict() and plain.families == ("",)


def test_the_same_family_twice_is_refused():
    with pytest.raises(ArgumentError, match="pilots"):
        _spec(("crossover", "crossover:wc=2.0"))  # the default wc spelt out: the same family


def _row(pilot, effect, low, high, point=0.0):
    return {"pilot": pilot, "burst_rate": point, "gate": "half-plane", "controller": "lqr",
            "paradigm": "shared", "measure": "success", "effect": effect, "ci_low": low,
            "ci_high": high, "participants": 8}


def test_each_conclusion_holds_or_flips_across_families():
    spec = _spec(("heuristic", "crossover"))
    rows = [_row("heuristic", 0.2, 0.1, 0.3, 0.0), _row("crossover", 0.3, 0.05, 0.5, 0.0),
            _row("heuristic", 0.1, -0.1, 0.3, 0.05), _row("crossover", 0.4, 0.2, 0.6, 0.05)]
    found = {f["point"]["burst_rate"]: f for f in across_families(spec, rows, "lqr")}
    assert found[0.0]["holds"] and found[0.0]["flip"] == ""
    assert not found[0.05]["holds"] and found[0.05]["flip"] == "significance"
    rows[3] = _row("crossover", -0.4, -0.6, -0.2, 0.05)
    rows[2] = _row("heuristic", 0.2, 0.1, 0.3, 0.05)
    found = {f["point"]["burst_rate"]: f for f in across_families(spec, rows, "lqr")}
    assert found[0.05]["flip"] == "sign"
    assert [verdict(r) for r in rows] == ["+", "+", "+", "-"]


def test_the_study_flies_and_reports_its_family(tmp_path, capsys):
    out = tmp_path / "study"
    argv = ["study", "--pilot", "cloned:episodes=3", "--general", "1", *SMALL,
            "--out", str(out)]
    assert main(argv) == 0
    config = json.loads((out / "study.json").read_text())["config"]
    assert config["pilot"] == "cloned:episodes=3"
    assert "base pilot `cloned:" in (out / "report.md").read_text()
    assert main(["study", "--pilot", "wizard", "--out", str(tmp_path / "x")]) == 2
    assert "unknown pilot family" in capsys.readouterr().err


SWEEP = ["sweep", "--grid", "burst_rate=0.05", *PILOTS, *SMALL]


def test_a_sweep_over_families_resumes_after_a_kill_to_the_same_bytes(tmp_path):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main([*SWEEP, "--out", str(whole)]) == 0
    md = (whole / "sweep.md").read_text()
    assert "Does the answer survive a change of pilot?" in md
    assert "| gate | burst_rate | `heuristic` | `crossover:" in md
    assert (whole / "sweep.csv").read_text().startswith("cell,pilot,burst_rate,gate,")
    assert "## Model similarity per pilot family" in md and "Closest to the paper's" in md
    # the same sweep in a process killed once the second cell (the second family's) has
    # trial files on disk, but no cell.json
    argv = [*SWEEP, "--out", str(killed)]
    code = f"import sys; from mpc_koopman.cli import main; sys.exit(main({argv!r}))"
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
    try:
        deadline = time.monotonic() + 120
        cell = killed / "cells" / "001"
        while not any(cell.glob("trials/**/*.npz")) and time.monotonic() < deadline:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (cell / "cell.json").exists() and (killed / "cells" / "000" / "cell.json").exists()
    assert main([*SWEEP, "--out", str(killed)]) == 0
    for name in ("sweep.csv", "effects.csv", "sweep.md", "sweep.json"):
        assert (killed / name).read_bytes() == (whole / name).read_bytes(), name
