"""Faults of population files and trait values (issue 23, classes 1-4), each refused where it
enters, before any work, in one line naming the file (or the option) and the key:

1. a population file nested too deeply (the one TOML reader, :func:`core.io.read_document`);
2. a huge population file (the size cap), and a file parsed once however often it is named;
3. a trait value beyond its upper bound (:data:`pilots.traits.TRAIT_BOUNDS`);
4. a population whose per-person spread (its support) leaves a trait's bounds.

Every case is counted (:mod:`tests.cases`); the table closes the run.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from mpc_koopman.app import _files
from mpc_koopman.cli import main
from mpc_koopman.core import io
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.pilots import Traits, fix_traits, make_population, population_names
from mpc_koopman.pilots import spec as spec_module
from mpc_koopman.pilots.spec import MAX_FILE_BYTES, population_spec, trait_support
from mpc_koopman.pilots.traits import MAX_DELAY_S, TRAIT_BOUNDS, delay_steps
from tests.cases import Cases

CASES = Cases("pilots: population files and traits")
run_case, _refused = CASES.run, CASES.refused
_report_cases = CASES.fixture()

EMPTY = "[novice]\n[skilled]\n[expert]\n"
NESTED = 5000


def _file(tmp_path: Path, text: str, name: str = "pop.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _refused_naming(call, *words: str) -> str:
    """Assert ``call`` is refused (counted) in one line holding every one of ``words``."""
    kind, exc = run_case(call)
    assert kind == "refused", exc
    message = str(exc)
    assert all(w in message for w in words), (message, words)
    return message


# -- 1. nested too deeply --------------------------------------------------------------------
@pytest.mark.parametrize("text", [
    "x = " + "[" * NESTED + "]" * NESTED + "\n",
    "[jitter]\nx = " + "{a = " * NESTED + "1" + "}" * NESTED + "\n",
    "[novice]\nnoise = " + "[" * NESTED + "1" + "]" * NESTED + "\n[skilled]\n[expert]\n",
], ids=["arrays", "inline tables", "arrays under [novice]"])
def test_a_deeply_nested_population_file_is_one_line_naming_it(tmp_path, text):
    path = _file(tmp_path, text)
    _refused_naming(lambda: population_spec(path), str(path), "nested too deeply")


def test_the_input_config_and_the_population_file_share_one_reader(tmp_path):
    # the variant: another kind of file (an input config), through the same reader
    assert _files.read_document is io.read_document
    path = _file(tmp_path, "x = " + "[" * NESTED + "]" * NESTED + "\n", "inputs.toml")
    _refused_naming(lambda: _files.read_document(path, "input config", toml=True),
                    str(path), "nested too deeply")
    json_path = _file(tmp_path, "[" * 100_000 + "]" * 100_000, "script.json")
    _refused_naming(lambda: _files.read_document(json_path, "input script"),
                    str(json_path), "nested too deeply")


# -- 2. size, and one parse ------------------------------------------------------------------
@pytest.mark.parametrize("make", [
    lambda: EMPTY + "# pad\n" * (MAX_FILE_BYTES // 6 + 1),
    lambda: EMPTY + "[jitter]\n" + "".join(f"k{i} = 1\n" for i in range(200_000)),
    lambda: "x" * (50 * 2**20),
], ids=["comments", "many keys", "50 MB"])
def test_a_population_file_over_the_cap_is_refused_quickly(tmp_path, make):
    path = _file(tmp_path, make())
    t0 = time.perf_counter()
    _refused_naming(lambda: population_spec(path), str(path), f"larger than {MAX_FILE_BYTES}")
    assert time.perf_counter() - t0 < 2.0


def test_a_population_file_is_parsed_once_while_it_is_unchanged(tmp_path, monkeypatch):
    path = _file(tmp_path, (spec_module.FOLDER / "delay.toml").read_text())
    reads: list[Path] = []
    real = spec_module.read_document

    def counting(*args, **kwargs):
        reads.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(spec_module, "read_document", counting)
    first = population_spec(path)
    for _ in range(3):  # the option check, the study's check, its digest ...
        assert population_spec(str(path)).digest() == first.digest()
    for seed in range(2):  # ... and every sweep cell
        make_population(seed, population=path)
    assert len(reads) == 1
    # the variant: a changed file is read again, and its new content is what counts
    path.write_text(path.read_text().replace("[novice]", "[novice]\nnoise = 0.123", 1))
    assert population_spec(path).novice["noise"] == 0.123
    assert len(reads) == 2


# -- 3. every trait has an upper bound -------------------------------------------------------
def _beyond(name: str) -> float | int:
    high = TRAIT_BOUNDS[name][1]
    return int(high) + 1 if name == "delay" else high * 10


@pytest.mark.parametrize("name", sorted(TRAIT_BOUNDS))
def test_every_trait_beyond_its_upper_bound_is_refused_naming_it(name):
    limit = f"must be <= {TRAIT_BOUNDS[name][1]}"
    _refused_naming(lambda: Traits(**{name: _beyond(name)}), f"`{name} ==", limit)
    # the variant: a sweep's grid point (fix_traits)
    _refused_naming(lambda: fix_traits(Traits(), {name: _beyond(name)}), f"`{name} ==", limit)


@pytest.mark.parametrize("axis, words", [
    ("burst_length=1e308", "burst_length"),
    ("delay=100000000", "delay"),
    ("noise=1,1e300", "noise"),
    ("gain=1e200", "gain"),
    ("learning_trials=1e300", "learning_trials"),
])
def test_a_sweep_grid_beyond_a_bound_is_refused_before_work(tmp_path, monkeypatch, capsys,
                                                           axis, words):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))

    def sweep() -> int:
        code = main(["sweep", "--grid", axis, "--out", str(tmp_path / "out")])
        lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        if code == 2 and len(lines) == 1:
            raise ArgumentError(lines[0])
        return code

    _refused_naming(sweep, words, "must be <=")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.npz"))


@pytest.mark.parametrize("text, words", [
    ("[novice]\ndelay_s = 1e9\n[skilled]\n[expert]\n", "[novice] delay_s"),
    ("[novice]\n[skilled]\n[expert]\ndelay_s = 1e9\n", "[expert] delay_s"),
    ("[novice]\n[skilled]\ndelay_s = 11\n[expert]\n", "[skilled] delay_s"),
    ("[novice]\n[skilled]\n[expert]\nburst_length = 1e308\n", "burst_length"),
    ("[novice]\nnoise = 1e300\n[skilled]\n[expert]\n", "noise"),
    ("[novice]\n[skilled]\n[expert]\ngain = 1e5\n", "gain"),
], ids=["novice delay", "expert delay", "skilled delay", "expert burst", "noise", "gain"])
def test_a_population_trait_beyond_its_bound_is_refused_naming_file_and_key(tmp_path, text,
                                                                           words):
    path = _file(tmp_path, text)
    _refused_naming(lambda: population_spec(path), str(path), words, "must be <=")


def test_delay_steps_is_bounded():
    _refused_naming(lambda: delay_steps(1e9), "delay_s", f"{MAX_DELAY_S}")


# -- 4. the whole distribution drawn per person ----------------------------------------------
SUPPORT = [
    ("[novice]\nburst_rate = 1.0\n[skilled]\n[expert]\n", "burst_rate", "log_sigma"),
    ("[novice]\nsticky = 0.5\n[skilled]\n[expert]\n[jitter]\nsticky_max = 5\n",
     "sticky", "sticky_max"),
    (EMPTY + "[jitter]\ndelay_range_s = [-5, -1]\n", "delay_s", "delay_range_s"),
    (EMPTY + "[jitter]\nsaturation_range = [-2, -1]\n", "saturation", "saturation_range"),
    (EMPTY + "[jitter]\nplateau_range = [-1, 5]\n", "plateau", "plateau_range"),
    ("[novice]\nnoise = 0.3\n[skilled]\n[expert]\n[jitter]\nlog_sigma = 1e300\n",
     "[jitter] log_sigma", "<= 2"),
    # variants: the skilled end, other keys, other jitter keys
    ("[novice]\n[skilled]\nburst_rate = 0.9\n[expert]\n", "burst_rate", "[skilled]"),
    ("[novice]\ncorrupt = 0.5\nsticky = 0.9\n[skilled]\n[expert]\n[jitter]\nsticky_max = 1.5\n",
     "sticky", "sticky_max"),
    (EMPTY + "[jitter]\ngain_log_sigma = 50\n", "[jitter] gain_log_sigma", "<= 2"),
    ("[novice]\ngain = 60\n[skilled]\n[expert]\n", "gain", "gain_log_sigma"),
    ("[novice]\nburst_length = 5000\n[skilled]\n[expert]\n", "burst_length", "log_sigma"),
    ("[novice]\nlearning_trials = 5e5\n[skilled]\n[expert]\n", "learning_trials", "log_sigma"),
    (EMPTY + "[jitter]\ndelay_range_s = [0, 50]\ndelay_sd_s = 20\n", "delay_s", "delay_sd_s"),
    (EMPTY + "[jitter]\nsaturation_range = [0, 1]\nsaturation_sd = 1\n",
     "saturation", "saturation_sd"),
]


@pytest.mark.parametrize("text, trait, key", SUPPORT, ids=[f"{t}-{k}" for _, t, k in SUPPORT])
def test_a_population_whose_spread_leaves_a_bound_is_refused_at_entry(tmp_path, text, trait,
                                                                      key):
    path = _file(tmp_path, text)
    _refused_naming(lambda: population_spec(path), str(path), trait, key)


def test_the_population_option_refuses_the_spread_naming_the_file(tmp_path):
    # the variant: the --population option itself (argparse's type), before any command runs
    path = _file(tmp_path, SUPPORT[0][0], "novice-bursts.toml")
    from mpc_koopman.cli import options

    def option() -> str:
        try:
            return options.population(str(path))
        except Exception as exc:  # argparse's ArgumentTypeError: the line argparse prints
            raise ArgumentError(str(exc)) from None

    _refused_naming(option, str(path), "burst_rate")


@pytest.mark.parametrize("name", population_names())
def test_every_drawn_trait_lies_in_the_checked_support(name):
    support = trait_support(population_spec(name))
    for seed in range(3):
        for person in make_population(seed, population=name).individuals:
            for trait, (low, high, _) in support.items():
                if trait == "delay_s":
                    continue
                value = getattr(person.traits, trait)
                assert low <= value <= high, (name, seed, person.id, trait, value, low, high)
