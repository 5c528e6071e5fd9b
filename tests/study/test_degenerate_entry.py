"""Degenerate values are refused where they enter, not after flying (issue 23, minor items):
a pilot that never acts (a stick whose reach is subnormal, a dead zone wider than its fullest
deflection: its data hold no input and its model cannot be controlled) and a ridge so large
that the least squares overflow. The values at the bounds themselves fly."""

import numpy as np
import pytest

from mpc_koopman.cli import load_scenario, main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.models.edmd import EDMD, MAX_RIDGE
from mpc_koopman.models.lifted import fit_lifted
from mpc_koopman.pilots import Traits, population_spec
from mpc_koopman.pilots.traits import TRAIT_BOUNDS
from mpc_koopman.study import StudyConfig, run
from tests.cases import Cases

CASES = Cases("study: degenerate values at entry")
_report_cases = CASES.fixture()

#: A population without remnant or corruption: nothing but the stick moves its pilots.
QUIET = """\
name = "quiet"
dead_zone = 0.05
[novice]
gain = {novice_gain}
[skilled]
gain = 1.0
[expert]
gain = 1.0
[jitter]
gain_log_sigma = 0.0
"""


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def quiet(tmp_path, novice_gain=1.0):
    path = tmp_path / "quiet.toml"
    path.write_text(QUIET.format(novice_gain=novice_gain))
    return str(path)


@pytest.mark.parametrize("traits, match", [
    ({"saturation": 1e-320}, "saturation == 1e-320"),
    ({"saturation": 0.0}, "saturation == 0"),
    ({"gain": 1e-320}, "gain == 1e-320"),
    ({"dead_zone": 0.999999}, "dead_zone == 0.999999"),
    ({"dead_zone": 1.0}, "dead_zone == 1"),
    ({"gain": 0.01, "dead_zone": 0.05}, "gain 0.01 <= dead_zone 0.05.*never acts"),
    ({"gain": 0.5, "dead_zone": 0.5}, "gain 0.5 <= dead_zone 0.5"),
])
def test_a_pilot_that_cannot_act_is_refused(traits, match):
    CASES.refused(lambda: Traits(**traits), ArgumentError, match)


@pytest.mark.parametrize("traits", [
    {"gain": 0.01, "dead_zone": 0.05, "noise": 0.1},  # its remnant moves it
    {"gain": 0.01, "dead_zone": 0.05, "corrupt": 0.1},
    {"saturation": TRAIT_BOUNDS["saturation"][0], "gain": TRAIT_BOUNDS["gain"][0]},
    {"dead_zone": TRAIT_BOUNDS["dead_zone"][1]},
])
def test_a_pilot_that_can_act_is_accepted(traits):
    kind, _ = CASES.run(lambda: Traits(**traits))
    assert kind == "accepted"


def test_a_population_that_can_draw_a_pilot_who_never_acts_is_refused_naming_the_file(tmp_path):
    path = quiet(tmp_path, novice_gain=0.04)
    CASES.refused(lambda: population_spec(path), ArgumentError,
                  r"quiet\.toml: \[novice\]: gain 0.04 <= dead_zone 0.05: .* never acts")


@pytest.mark.parametrize("traits, match", [
    ({"gain": 0.01}, "quiet.toml: with gain=0.01, a person can be drawn with gain 0.01 <= "
                     "dead_zone 0.05: .* never acts"),
    ({"gain": 0.05}, "with gain=0.05, a person can be drawn with gain 0.05 <= dead_zone 0.05"),
    ({"dead_zone": 0.999}, "dead_zone == 0.999"),
    ({"dead_zone": 0.99}, None),  # the pilots' full gain (1) still leaves the zone
    ({"gain": 0.06}, None),
])
def test_fixed_traits_are_checked_against_the_population(tmp_path, traits, match):
    """A sweep's grid point that leaves the population's least able pilot unable to act:
    refused when the cell's options are made, before sweep.json or any cell."""
    population = quiet(tmp_path)
    if match is None:
        kind, _ = CASES.run(lambda: StudyConfig(population=population, traits=traits))
        assert kind == "accepted"
        return
    CASES.refused(lambda: StudyConfig(population=population, traits=traits), ArgumentError,
                  match)
    if "gain" in traits:  # the calibrated population's remnant moves even such a pilot
        kind, _ = CASES.run(lambda: StudyConfig(traits=traits))
        assert kind == "accepted"


EPISODES = [(np.linspace(0.0, 1.0, 12).reshape(6, 2), np.ones((5, 1)))]


@pytest.mark.parametrize("make", [
    lambda ridge: EDMD(ridge=ridge),
    lambda ridge: StudyConfig(ridge=ridge),
    lambda ridge: fit_lifted(EPISODES, "linear", ridge=ridge),
])
@pytest.mark.parametrize("ridge", [1e300, MAX_RIDGE * 10, float("inf")])
def test_a_ridge_beyond_its_bound_is_refused(make, ridge):
    CASES.refused(lambda: make(ridge), ArgumentError, "ridge")


@pytest.mark.parametrize("argv", [
    ["study", "--ridge", "1e300"],
    ["fit", "--ridge", "1e13", "x.npz"],
    ["sweep", "--grid", "saturation=1e-320"],
    ["sweep", "--grid", "dead_zone=0.999999"],
    ["sweep", "--grid", "gain=0,1"],
    ["sweep", "--grid", "noise=0.1,1e308"],
])
def test_the_cli_refuses_in_one_line_and_writes_nothing(tmp_path, capsys, argv):
    out = tmp_path / "o"
    kind, code = CASES.run(lambda: main([*argv, "--out", str(out)]))
    assert (kind, code) == ("accepted", 2)
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error:" in err, err
    assert not out.exists()


def test_the_values_at_the_bounds_fly(tmp_path):
    """The largest ridge and the smallest stick reach the bounds allow give a study, not an
    error after flying (the reason the bounds are where they are)."""
    config = StudyConfig(participants=1, trials=1, observed=1, general=1, max_training=1,
                         ridge=MAX_RIDGE, traits={"saturation": TRAIT_BOUNDS["saturation"][0]})
    results = run(config, load_scenario(config.scenario), tmp_path / "o", progress=False)
    assert results["n_paradigm_trials"] == 4  # one per paradigm, every model controllable
