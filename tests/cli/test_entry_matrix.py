"""Every class of bad input of issue 23, on every command it can reach: refused where it
enters, in one line, exit 2, and nothing written under --out (no trial, no study.json, no
folder). Each command builds its one configuration object (StudyConfig, a sweep's SweepSpec
with every cell's StudyConfig, a session's StudyConfig and models) and checks it against the
scenario before its first trial; this matrix keeps each class closed on each command."""

import json

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.models.linear import LinearModel
from tests.cases import Cases

CASES = Cases("CLI: each bad input at entry, on each command")
_report_cases = CASES.fixture()

STUDY = ["--participants", "1", "--trials", "1", "--no-progress"]
COMMANDS = {
    "study": ["study", *STUDY],
    "demo": ["demo", "--no-progress"],
    "sweep": ["sweep", "--grid", "delay=1", *STUDY],
    "play": ["play", "--headless", "--frames", "1"],
    "session": ["session", "--participant", "P01", "--general", "pilot", "--expert", "pilot",
                "--headless", "--frames", "1"],
}
ALL = tuple(COMMANDS)
STUDIES = ("study", "demo", "sweep")


def population_file(folder, name):
    """A population file with one kind of mistake (``name``)."""
    path = folder / f"{name}.toml"
    ends = "[novice]\n{novice}\n[skilled]\n[expert]\n"
    if name == "nested":
        path.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    elif name == "huge":
        path.write_text("# " + "x" * 1_100_000 + "\n" + ends.format(novice=""))
    elif name == "unbounded":
        path.write_text(ends.format(novice="delay_s = 1e9"))
    elif name == "spread":
        path.write_text(ends.format(novice="burst_rate = 1.0") + "[jitter]\nlog_sigma = 0.5\n")
    elif name == "motionless":
        path.write_text(ends.format(novice="gain = 0.01") + "[jitter]\ngain_log_sigma = 0.0\n")
    return path


def cartpole_model(folder):
    """A model of the cart-pole's sizes (nx = 4, nu = 1): the wrong one for the lander."""
    path = folder / "cartpole.npz"
    LinearModel(np.eye(4), np.ones((4, 1)), np.zeros(4), dt=0.02).save(path)
    return path


#: (class, commands, extra arguments; "{tmp}" is the test's folder, "{population:NAME}" a bad
#: population file, "{model}" the cart-pole model).
MATRIX = [
    ("1 nested population", STUDIES, ["--population", "{population:nested}"]),
    ("2 oversized population", STUDIES, ["--population", "{population:huge}"]),
    ("3 trait beyond its bound", STUDIES, ["--population", "{population:unbounded}"]),
    ("3 grid value beyond its bound", ("sweep",), ["--grid", "burst_length=1e308"]),
    ("3 grid delay beyond its bound", ("sweep",), ["--grid", "delay=100000000"]),
    ("4 spread beyond the bounds", STUDIES, ["--population", "{population:spread}"]),
    ("5 state gate without a safe set", ALL, ["--scenario", "cartpole", "--gate",
                                              "safety-filter"]),
    ("5 sampled gate without a safe set", ALL, ["--scenario", "cartpole", "--gate",
                                                "sampled-filter"]),
    ("7 filter horizon beyond its bound", ALL, ["--gate", "safety-filter:horizon=100000"]),
    ("7 sampled holds beyond their bound", ALL, ["--gate", "sampled-filter:n=10000000"]),
    ("11 model of another system", ("session",), ["--general", "{model}"]),
    ("11 model of another system (play)", ("play",), ["--paradigm", "shared", "--model",
                                                      "{model}"]),
    ("degenerate ridge", ("study", "demo", "play"), ["--ridge", "1e300"]),
    ("degenerate stick", ("sweep",), ["--grid", "saturation=1e-320"]),
    ("degenerate dead zone", ("sweep",), ["--grid", "dead_zone=0.999999"]),
    ("pilot who never acts", STUDIES, ["--population", "{population:motionless}"]),
    ("duplicate gate", ("sweep",), ["--gate", "half-plane", "--gate", "HALF-PLANE"]),
    ("unknown gate", ALL, ["--gate", "half-plain"]),
    ("unknown solver", ALL, ["--controller", "mpc", "--solver", "osqpp"]),
]
CASES_ = [(name, command, extra) for name, commands, extra in MATRIX for command in commands]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MPC_KOOPMAN_CACHE", str(tmp_path / "cache"))


def _fill(arg, tmp):
    if arg.startswith("{population:"):
        return str(population_file(tmp, arg.removeprefix("{population:").rstrip("}")))
    if arg == "{model}":
        return str(cartpole_model(tmp))
    return arg


@pytest.mark.parametrize("name, command, extra", CASES_,
                         ids=[f"{c}-{n}" for n, c, _ in CASES_])
def test_refused_at_entry_in_one_line_and_nothing_written(tmp_path, capsys, name, command,
                                                          extra):
    out = tmp_path / "out"
    argv = [*COMMANDS[command], *(_fill(a, tmp_path) for a in extra), "--out", str(out)]
    # the session's own --general comes first; a case's --general replaces it (argparse keeps
    # the last), as a user's would
    kind, code = CASES.run(lambda: main(argv))
    assert (kind, code) == ("accepted", 2), name
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error:" in err and "Traceback" not in err, err
    written = sorted(p.relative_to(out) for p in out.rglob("*")) if out.exists() else []
    assert written == [], f"{name}: wrote {written}"


def test_the_matrix_covers_every_class_of_the_issue():
    """Classes 1-5, 7 and 11 of issue 23 enter through options; 6 (forgetting), 8 (cell.json),
    9 (duplicate trials) and 10 (symlinked folders) through files a command reads or writes
    and have their own suites (test_online_study, test_reader_faults, test_write_inside_out)."""
    classes = {name.split()[0] for name, _, _ in MATRIX}
    assert {"1", "2", "3", "4", "5", "7", "11"} <= classes
    assert json.dumps(COMMANDS)  # (plain data: the ids above are readable)
