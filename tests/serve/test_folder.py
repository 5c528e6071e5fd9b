"""`mpc-koopman invite` and the study folder: links with unguessable tokens, only their
digests kept, files with tokens private, a second run adding participants, bad options
refused at entry; the page's input rules are the window program's."""

import csv
import json
import stat

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.serve import OnlineStudy
from mpc_koopman.serve.hub import DEAD_ZONE, RAMP_S, ramp


def rows(folder):
    with open(folder / "invites.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_invite_writes_links_whose_tokens_open_their_own_participant_only(tmp_path):
    folder = tmp_path / "study"
    assert main(["invite", "--study", str(folder), "--count", "3", "--trials", "2",
                 "--base-url", "https://study.example.org/"]) == 0
    got = rows(folder)
    assert [r["participant"] for r in got] == ["P01", "P02", "P03"]
    tokens = [r["link"].removeprefix("https://study.example.org/s/") for r in got]
    assert len(set(tokens)) == 3 and all(len(t) >= 43 for t in tokens)
    assert len({r["completion_code"] for r in got}) == 3
    study = OnlineStudy.open(folder)
    assert [study.participant_of(t) for t in tokens] == ["P01", "P02", "P03"]
    for wrong in ("", tokens[0][:-1], tokens[0] + "x", tokens[0].upper(), "P01", "../P01",
                  "x" * 10_000):
        assert study.participant_of(wrong) is None
    assert not study.is_admin(tokens[0])
    admin = (folder / "admin.txt").read_text().strip()
    assert admin.startswith("https://study.example.org/admin/")
    assert study.is_admin(admin.rsplit("/", 1)[1])
    assert study.config["trials"] == 2 and study.completion_code("P02") == got[1][
        "completion_code"]
    secrets_on_disk = (folder / "online" / "access.json").read_text()
    assert not any(t in secrets_on_disk for t in tokens)  # only digests
    for private in ("invites.csv", "admin.txt", "online/access.json"):
        assert stat.S_IMODE((folder / private).stat().st_mode) == 0o600, private
    assert (folder / "consent.md").read_text().startswith("# Consent")


def test_a_second_invite_adds_participants_under_the_same_settings(tmp_path):
    folder = tmp_path / "study"
    assert main(["invite", "--study", str(folder), "--count", "2"]) == 0
    before = json.loads((folder / "online.json").read_text())
    assert main(["invite", "--study", str(folder), "--count", "2", "--trials", "7"]) == 0
    assert [r["participant"] for r in rows(folder)] == ["P01", "P02", "P03", "P04"]
    assert json.loads((folder / "online.json").read_text()) == before  # settings kept
    assert len({r["link"] for r in rows(folder)}) == 4


@pytest.mark.parametrize("argv, words", [
    (["invite", "--count", "0"], "--count"),
    (["invite", "--count", "2", "--base-url", "ftp://x"], "--base-url"),
    (["invite", "--count", "2", "--base-url", "https://x/?a=1"], "--base-url"),
    (["invite", "--count", "2", "--latency-ms", "0"], "--latency-ms"),
    (["invite", "--count", "2", "--general", "missing.npz"], "--general"),
    (["serve", "--port", "0"], "--port"),
    (["serve", "--pace", "0"], "--pace"),
])
def test_bad_options_are_refused_in_one_line(tmp_path, capsys, argv, words):
    if argv[0] == "invite":
        argv = [argv[0], "--study", str(tmp_path / "s"), *argv[1:]]
    else:
        argv = [argv[0], "--study", str(tmp_path), *argv[1:]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_serve_refuses_a_folder_that_is_not_an_online_study(tmp_path, capsys):
    assert main(["serve", "--study", str(tmp_path)]) == 2
    assert "mpc-koopman invite" in capsys.readouterr().err
    with pytest.raises(ArgumentError, match="not an online study"):
        OnlineStudy.open(tmp_path)


def test_the_page_reads_the_devices_as_the_window_program():
    from mpc_koopman.app import inputs

    assert (RAMP_S, DEAD_ZONE) == (inputs.RAMP_S, inputs.DEAD_ZONE)
    import pygame

    pygame.init()
    pace = 50.0
    keyboard = inputs.Keyboard(inputs.InputConfig(inputs.default_bindings(2)), pace)
    ours = np.zeros(2)
    step = min(1.0, 1.0 / (RAMP_S * pace))
    # held keys frame by frame: up, up + right, right reversed to left, released
    frames = [{"up"}] * 5 + [{"up", "right"}] * 30 + [{"left"}] * 4 + [set()] * 2
    for held in frames:
        keyboard.held = {pygame.key.key_code(k) for k in held}
        keys = np.array([("up" in held) - ("down" in held), ("right" in held) - ("left" in held)])
        np.testing.assert_array_equal(ramp(ours, keys, step), keyboard.update())
