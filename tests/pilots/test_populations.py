"""Pilot populations as data: the package's files, a user's file, bad files, and the two
literature corruptions (laggy, noisy) as the squad flies them."""

import shutil

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.pilots import (
    JITTER,
    RANGE_KEYS,
    Pilot,
    Traits,
    make_population,
    population_names,
    population_spec,
)
from mpc_koopman.pilots.spec import FOLDER
from mpc_koopman.study import StudyConfig

#: Per family population, the traits that carry its deficit (every other is a practised
#: human's: no remnant, lag, bursts or corruption, full gain and stick range).
FAMILIES = {
    "delay": {"delay"},
    "remnant": {"noise"},
    "lag": {"sticky"},
    "bursts": {"burst_rate", "burst_length"},
    "low-gain": {"gain"},
    "laggy": {"sticky"},
    "noisy": {"corrupt"},
    "practised": set(),
}
IDEAL = Traits()


def test_the_package_holds_the_calibrated_population_and_every_family():
    assert set(population_names()) == {"calibrated", *FAMILIES}


@pytest.mark.parametrize("name", population_names())
def test_every_package_population_draws_a_valid_study(name):
    spec = population_spec(name)
    assert spec.name == name and spec.description
    assert set(spec.novice) == set(spec.skilled) == set(spec.expert) == set(RANGE_KEYS)
    assert set(spec.jitter) == set(JITTER)
    pop = make_population(3, n=6, n_general=2, population=name)
    assert pop.name == name and len(pop.individuals) == 6 and pop.expert.id == "E1"
    again = make_population(3, n=6, n_general=2, population=name)
    assert [p.traits for p in pop] == [p.traits for p in again]


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_a_family_population_isolates_its_deficit(name):
    carried = FAMILIES[name]
    people = make_population(0, n=16, population=name).individuals
    for trait in ("noise", "sticky", "burst_rate", "corrupt"):
        values = {getattr(p.traits, trait) for p in people}
        if trait in carried:
            assert min(values) > 0.0, trait
        else:
            assert values == {getattr(IDEAL, trait)}, trait
    for trait, ideal in (("gain", 1.0), ("saturation", 1.0)):
        values = {getattr(p.traits, trait) for p in people}
        assert (min(values) < ideal) if trait in carried else values == {ideal}, trait
    delays = [p.traits.delay for p in people]
    assert (max(delays) >= 6) if "delay" in carried else max(delays) <= 3


def test_the_literature_corruptions_are_exact_for_everyone():
    laggy = make_population(0, population="laggy").individuals
    noisy = make_population(0, population="noisy").individuals
    assert {p.traits.sticky for p in laggy} == {0.8}
    assert {p.traits.corrupt for p in noisy} == {0.15}
    assert {p.traits.at_trial(20).corrupt for p in noisy} == {0.15}  # no learning


def test_calibrated_is_the_default_and_draws_what_it_always_drew():
    """The default population is the calibrated file; the golden study (tests/study/test_golden.py)
    holds its trials to the bit; here its untrained novices keep the documented ranges."""
    default, named = make_population(0), make_population(0, population="calibrated")
    assert [p.traits for p in default] == [p.traits for p in named]
    spec = population_spec("calibrated")
    assert spec.novice["burst_rate"] == 0.07 and spec.skilled["gain"] == 1.0
    assert all(p.traits.corrupt == 0.0 for p in default)


def test_a_users_file_works_as_the_package_population(tmp_path):
    mine = tmp_path / "mine.toml"
    shutil.copy(FOLDER / "delay.toml", mine)
    by_path, by_name = make_population(1, population=mine), make_population(1, population="delay")
    assert [p.traits for p in by_path] == [p.traits for p in by_name]
    assert population_spec(str(mine)).digest() == population_spec("delay").digest()


BAD_FILES = [
    ("not toml [", "not a valid population file (TOML"),
    ('name = "x"\n[skilled]\n[expert]\n', "[novice] must be a table"),
    ("[novice]\nfoo = 1\n[skilled]\n[expert]\n", "unknown [novice] trait(s) ['foo']"),
    ("colour = 1\n[novice]\n[skilled]\n[expert]\n", "unknown top-level key(s) ['colour']"),
    ("[novice]\ngain = -1\n[skilled]\n[expert]\n", "gain"),
    ('[novice]\ngain = "big"\n[skilled]\n[expert]\n', "[novice] gain"),
    ("[novice]\nsticky = 2\n[skilled]\n[expert]\n", "sticky"),
    ("[novice]\ndelay_s = -0.1\n[skilled]\n[expert]\n", "delay_s"),
    ("[novice]\n[skilled]\n[expert]\n[jitter]\ndelay_range_s = [1, 0]\n", "low <= high"),
    ("[novice]\n[skilled]\n[expert]\n[jitter]\nspread = 1\n", "unknown [jitter] key(s)"),
    ("[novice]\n[skilled]\n[expert]\n[jitter]\nlog_sigma = -1\n", "log_sigma"),
    ("name = 3\n[novice]\n[skilled]\n[expert]\n", "name must be a string"),
    ("dead_zone = 1.5\n[novice]\n[skilled]\n[expert]\n", "dead_zone"),
]


@pytest.mark.parametrize("text, words", BAD_FILES, ids=[w for _, w in BAD_FILES])
def test_a_bad_population_file_is_refused_naming_the_file_and_the_key(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ArgumentError) as info:
        population_spec(path)
    assert str(info.value).startswith(str(path)) and words in str(info.value)


@pytest.mark.parametrize("population", ["nosuch", 3, None])
def test_an_unknown_population_is_refused(population):
    with pytest.raises(ArgumentError, match="population"):
        make_population(0, population=population)


def _policy(x):
    return np.array([-x[0], 0.5 * x[1]])


def _fly(traits, T=4000, seed=0):
    X = np.random.default_rng(seed).uniform(-0.9, 0.9, size=(T, 2))
    pilot = Pilot(_policy, traits)
    pilot.start_trial(np.random.default_rng(seed), 0)
    return X, np.array([pilot.act(x) for x in X])


def test_the_noisy_pilot_replaces_each_input_with_its_probability():
    X, U = _fly(Traits(corrupt=0.15, saturation=0.8))
    want = np.clip(np.array([_policy(x) for x in X]), -0.8, 0.8)
    corrupted = U != want
    assert corrupted.mean() == pytest.approx(0.15, abs=0.015)
    assert corrupted[:, 0].mean() == pytest.approx(corrupted[:, 1].mean(), abs=0.025)
    values = U[corrupted]
    assert np.abs(values).max() <= 0.8 and np.abs(values).mean() == pytest.approx(0.4, abs=0.03)


def test_the_laggy_pilot_repeats_its_last_input_with_its_probability():
    _, U = _fly(Traits(sticky=0.8))
    repeated = (U[1:] == U[:-1]).all(axis=1)
    assert repeated.mean() == pytest.approx(0.8, abs=0.02)


def test_corruption_is_drawn_after_the_rest_of_a_chunk():
    """Within a chunk of draws (256 steps), corruption's come after the others', so the rest
    of the pilot's randomness is as without it: outside the corrupted entries, the inputs are
    equal (a pilot without corruption draws nothing more: the calibrated population's trials
    are unchanged, tests/study/test_golden.py)."""
    traits = Traits(noise=0.2, burst_rate=0.05, burst_length=5.0, sticky=0.0)
    _, plain = _fly(traits, T=256)
    _, noisy = _fly(Traits(**{**traits.to_dict(), "corrupt": 0.1}), T=256)
    same = plain == noisy
    assert same.mean() == pytest.approx(0.9, abs=0.04)


def test_the_study_digest_covers_the_population_by_content(tmp_path):
    mine = tmp_path / "mine.toml"
    shutil.copy(FOLDER / "lag.toml", mine)
    calibrated, lag = StudyConfig(), StudyConfig(population="lag")
    assert len({calibrated.digest(), lag.digest()}) == 2
    assert StudyConfig(population=str(mine)).digest() == lag.digest()
    mine.write_text(mine.read_text().replace("sticky = 0.9", "sticky = 0.85"))
    assert StudyConfig(population=str(mine)).digest() != lag.digest()
    with pytest.raises(ArgumentError, match="population"):
        StudyConfig(population="nosuch")
