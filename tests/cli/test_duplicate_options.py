"""A value given twice on the command line is refused in one line, before any work (issue 23):
grid values equal as numbers (``0`` and ``-0.0``, ``1`` and ``01``), a gate twice (gate names
are read case-insensitively, so ``half-plane`` and ``HALF-PLANE`` are one gate), a controller
or population twice, a horizon or a back end twice in ``solvers compare``."""

import time

import pytest

from mpc_koopman.cli import main

SWEEP = ["sweep", "--no-progress"]
GRID = ["--grid", "burst_rate=0,0.1"]


@pytest.mark.parametrize(
    "argv, words",
    [
        ([*SWEEP, "--grid", "burst_rate=0,-0.0"], "--grid: burst_rate: '0' and '-0.0'"),
        ([*SWEEP, "--grid", "burst_rate=0.1,0.10,0.2"], "'0.1' and '0.10'"),
        ([*SWEEP, "--grid", "delay=1,01"], "delay: '1' and '01'"),
        ([*SWEEP, "--grid", "observed=2,3,2"], "observed: '2' and '2'"),
        ([*SWEEP, *GRID, "--gate", "half-plane", "--gate", "half-plane"],
         "--gate: 'half-plane' and 'half-plane'"),
        ([*SWEEP, *GRID, "--gate", "half-plane", "--gate", "HALF-PLANE"],
         "--gate: 'half-plane' and 'HALF-PLANE'"),
        ([*SWEEP, *GRID, "--gate", "half-plane", "--gate", " Half-Plane:"], "--gate:"),
        ([*SWEEP, *GRID, "--gate", "sampled-filter", "--gate", "sampled-filter:n=10000"],
         "--gate: 'sampled-filter' and 'sampled-filter:n=10000'"),  # (10000: the default)
        ([*SWEEP, *GRID, "--controller", "lqr", "--controller", "lqr"],
         "--controller: 'lqr' and 'lqr'"),
        ([*SWEEP, *GRID, "--population", "calibrated", "--population", "calibrated"],
         "--population: 'calibrated' and 'calibrated'"),
        (["solvers", "compare", "--horizons", "10,10"], "horizons: '10' and '10'"),
        (["solvers", "compare", "--horizons", "10,30,010"], "horizons: '10' and '010'"),
        (["solvers", "compare", "--solvers", "daqp,daqp"], "--solvers: 'daqp' and 'daqp'"),
        (["solvers", "compare", "--solvers", "osqp,daqp,osqp"], "'osqp' and 'osqp'"),
    ],
)
def test_a_value_given_twice_is_refused_in_one_line_before_any_work(argv, words, tmp_path,
                                                                    capsys):
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main([*argv, "--out", str(out)]) == 2
    assert time.perf_counter() - t0 < 10  # (a refusal takes milliseconds; work takes more)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "same value" in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "argv",
    [
        [*SWEEP, "--grid", "burst_rate=0,0.1", "--grid", "delay=1,2"],
        [*SWEEP, *GRID, "--gate", "half-plane", "--gate", "user-only"],
        ["solvers", "compare", "--horizons", "10,30", "--solvers", "daqp,osqp"],
    ],
)
def test_distinct_values_pass_the_check(argv, monkeypatch, tmp_path):
    # the check passes: the command gets as far as its work, stubbed here
    import mpc_koopman.study.sweep as study_sweep

    class Reached(Exception):
        pass

    def reached(*args, **kwargs):
        raise Reached

    monkeypatch.setattr(study_sweep, "run_sweep", reached)
    monkeypatch.setattr("mpc_koopman.cli.load_scenario", reached)
    with pytest.raises(Reached):
        main([*argv, "--out", str(tmp_path / "out"), "--debug"])
