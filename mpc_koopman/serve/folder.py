"""The online study's folder: its settings, its invitations and who may open what.

``mpc-koopman invite`` makes (or extends) the folder; ``mpc-koopman serve`` reads it::

    DIR/online.json          the settings (version 1): the StudyConfig, the session's
                             options, the General/Expert models, the latency threshold
    DIR/consent.md           the consent text shown first (edit it before inviting anyone)
    DIR/instructions.md      the instructions shown after consent
    DIR/invites.csv          participant, link, completion_code: one row per invitation
    DIR/admin.txt            the admin view's link (mode 0600)
    DIR/online/access.json   sha256 of each participant's token and of the admin token
    DIR/online/consent/ID.json, DIR/online/aborted/ID/..., DIR/online/live/ID.lock
    DIR/trials/ID/..., DIR/models/ID.npz, DIR/logs/ID.log   as ``mpc-koopman session``

Tokens come from :mod:`secrets` (32 bytes, URL-safe) and only their digests are kept on the
server side: :meth:`OnlineStudy.participant_of` compares a digest in constant time and
answers None for anything else, so a wrong token learns nothing. A participant ID is only
ever one the folder itself assigned (``P01``, ``P02``, ...), never a client's string, so no
client input reaches a file path.
"""

from __future__ import annotations

import csv
import hashlib
import hmac
import io
import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import inside, read_json_object, write_text_atomic
from mpc_koopman.core.validation import check_scalar

__all__ = [
    "OnlineStudy",
    "SessionOptions",
    "SETTINGS_VERSION",
    "DEFAULT_CONSENT",
    "DEFAULT_INSTRUCTIONS",
    "token_digest",
]

SETTINGS_VERSION = 1
#: Bytes of randomness in an invitation or admin token.
TOKEN_BYTES = 32
#: The most participants one folder invites (P0001 ... P9999 keep the Latin-square rows).
MAX_PARTICIPANTS = 9999

DEFAULT_CONSENT = """\
# Consent

You are invited to take part in a study of shared control: you fly a simulated lunar lander
with the arrow keys or a gamepad, sometimes with an assistant that may change your inputs.
The session takes about 30 to 60 minutes. We record your inputs and the lander's path, with
the ID of your invitation and no other personal data. You may stop at any time; what you
flew so far is kept unless you ask us to delete it.

By pressing "I agree" you consent to take part.
"""

DEFAULT_INSTRUCTIONS = """\
# Instructions

Fly the lander into the green circle above the pad and hold it there.

- Up arrow (or W): main engine.  Left/Right arrows (or A/D): side engines.
- Gamepad: right stick up for the main engine, left stick sideways for the side engines.
- Between trials a screen says what comes next; press Space (or the button) to go on.

If the connection drops, reload the page: you continue where you stopped.
"""


def token_digest(token: str) -> str:
    """The hex sha256 of ``token``: what the folder keeps instead of the token."""
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


@dataclass(frozen=True)
class SessionOptions:
    """The options of every participant's :class:`~mpc_koopman.session.StudySession`.

    Attributes
    ----------
    training_minutes : float
        Flying time that ends training, > 0.
    max_steps : int or None
        Longest trial, steps (None: the scenario's).
    result_frames : int
        Frames a trial's result stays up unless the participant continues, >= 0.
    latency_ms : float
        Trials whose 95th percentile of input age (ms) passes this are flagged in the
        report (> 0).
    """

    training_minutes: float = 15.0
    max_steps: int | None = None
    result_frames: int = 75
    latency_ms: float = 150.0

    def __post_init__(self) -> None:
        check_scalar(self.training_minutes, "training_minutes", low=0.0, low_inclusive=False)
        if self.max_steps is not None:
            check_scalar(self.max_steps, "max_steps", low=1, integer=True)
        check_scalar(self.result_frames, "result_frames", low=0, integer=True)
        check_scalar(self.latency_ms, "latency_ms", low=0.0, low_inclusive=False)


@dataclass
class OnlineStudy:
    """An online study's folder (see the module docstring).

    Attributes
    ----------
    root : Path
    config : dict
        The StudyConfig's fields (:meth:`StudyConfig.to_dict`).
    session : SessionOptions
    models : dict
        ``"general"`` and ``"expert"``: ``"pilot"`` or a model file inside the folder
        (relative to it).
    base_url : str
        What the invitation links start with (``https://study.example.org``).
    """

    root: Path
    config: dict[str, Any]
    session: SessionOptions
    models: dict[str, str]
    base_url: str
    _access: dict[str, Any] = field(default_factory=dict, repr=False)

    # -- making and reading ----------------------------------------------------------------
    @classmethod
    def create(cls, root: Path, config: dict[str, Any], session: SessionOptions,
               models: dict[str, str], base_url: str) -> OnlineStudy:
        """Write a new folder's settings, texts and access file (none may exist yet).

        Raises
        ------
        ArgumentError
            The folder holds an online study already with other settings.
        """
        root = Path(root)
        study = cls(root, dict(config), session, dict(models), base_url.rstrip("/"))
        path = root / "online.json"
        if path.exists():
            old = cls.open(root)
            if old.settings() != study.settings():
                raise ArgumentError(f"{path}: the folder holds an online study with other "
                                    "settings; invite into it with the same options, or "
                                    "choose another --study folder")
            return old
        root.mkdir(parents=True, exist_ok=True)
        for name, text in (("consent.md", DEFAULT_CONSENT),
                           ("instructions.md", DEFAULT_INSTRUCTIONS)):
            if not (root / name).exists():
                write_text_atomic(inside(root, name), text)
        admin = secrets.token_urlsafe(TOKEN_BYTES)
        study._access = {"admin": token_digest(admin), "participants": {}}
        study._write_access()
        _write_private(inside(root, "admin.txt"), f"{study.base_url}/admin/{admin}\n")
        write_text_atomic(path, json.dumps(study.settings(), indent=1))
        return study

    @classmethod
    def open(cls, root: Path) -> OnlineStudy:
        """Read a folder ``mpc-koopman invite`` made.

        Raises
        ------
        ArgumentError
            No ``online.json`` (not an online study: run ``mpc-koopman invite`` first), or
            a settings or access file that is not as written.
        ModelFileError
            A damaged JSON file.
        """
        root = Path(root)
        path = root / "online.json"
        if not path.is_file():
            raise ArgumentError(f"{root} is not an online study (no online.json): make one "
                                "with `mpc-koopman invite --study DIR --count N`")
        data = read_json_object(path, "online study settings")
        if data.get("version") != SETTINGS_VERSION:
            raise ArgumentError(f"{path}: version must be {SETTINGS_VERSION}, got "
                                f"{data.get('version')!r}")
        try:
            study = cls(root, dict(data["config"]), SessionOptions(**data["session"]),
                        dict(data["models"]), str(data["base_url"]))
        except (KeyError, TypeError) as exc:
            raise ArgumentError(f"{path}: not the settings `mpc-koopman invite` writes "
                                f"({exc})") from None
        access = read_json_object(inside(root, "online", "access.json"), "access file")
        if not isinstance(access.get("participants"), dict) or not isinstance(
                access.get("admin"), str):
            raise ArgumentError(f"{root / 'online' / 'access.json'}: not an access file")
        study._access = access
        return study

    def settings(self) -> dict[str, Any]:
        """What ``online.json`` holds."""
        return {
            "version": SETTINGS_VERSION,
            "config": self.config,
            "session": {k: getattr(self.session, k) for k in (
                "training_minutes", "max_steps", "result_frames", "latency_ms")},
            "models": self.models,
            "base_url": self.base_url,
        }

    def _write_access(self) -> None:
        _write_private(inside(self.root, "online", "access.json"),
                       json.dumps(self._access, indent=1))

    # -- invitations -----------------------------------------------------------------------
    @property
    def participants(self) -> list[str]:
        """The participant IDs invited so far, in order."""
        return list(self._access["participants"])

    def invite(self, count: int) -> list[dict[str, str]]:
        """Invite ``count`` more participants: new IDs after the last, a token and a
        completion code each; ``invites.csv`` is rewritten with the new rows appended.

        Returns
        -------
        list of dict
            The new rows: ``participant``, ``link``, ``completion_code``.

        Raises
        ------
        ArgumentError
            ``count`` not an integer >= 1, or more than :data:`MAX_PARTICIPANTS` in all.
        """
        check_scalar(count, "count", low=1, integer=True)
        known = self._access["participants"]
        if len(known) + count > MAX_PARTICIPANTS:
            raise ArgumentError(f"--count {count}: a folder invites at most "
                                f"{MAX_PARTICIPANTS} participants ({len(known)} so far)")
        width = max(2, len(str(len(known) + count)))
        rows = []
        for n in range(len(known) + 1, len(known) + count + 1):
            pid = f"P{n:0{width}d}"  # (its number is its Latin-square row plus one)
            token = secrets.token_urlsafe(TOKEN_BYTES)
            code = secrets.token_hex(5).upper()
            known[pid] = {"token": token_digest(token), "code": code}
            rows.append({"participant": pid, "link": f"{self.base_url}/s/{token}",
                         "completion_code": code})
        self._write_access()
        path = inside(self.root, "invites.csv")
        old = path.read_text(encoding="utf-8") if path.exists() else ""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, ["participant", "link", "completion_code"])
        if not old:
            writer.writeheader()
        writer.writerows(rows)
        _write_private(path, old + buf.getvalue())
        return rows

    # -- access ----------------------------------------------------------------------------
    def participant_of(self, token: str) -> str | None:
        """The participant whose invitation ``token`` is, or None (any other string)."""
        if not isinstance(token, str) or len(token) > 200:
            return None
        digest = token_digest(token)
        found = None
        for pid, entry in self._access["participants"].items():
            if hmac.compare_digest(entry["token"], digest):
                found = pid
        return found

    def is_admin(self, token: str) -> bool:
        """Whether ``token`` is the admin token."""
        if not isinstance(token, str) or len(token) > 200:
            return False
        return hmac.compare_digest(self._access["admin"], token_digest(token))

    def completion_code(self, participant: str) -> str:
        """The code the participant gets at the end (``invites.csv``'s third column)."""
        return str(self._access["participants"][participant]["code"])

    # -- texts and records -----------------------------------------------------------------
    def text(self, name: str) -> str:
        """``consent`` or ``instructions``: the folder's text (the default if removed)."""
        defaults = {"consent": DEFAULT_CONSENT, "instructions": DEFAULT_INSTRUCTIONS}
        path = self.root / f"{name}.md"
        return path.read_text(encoding="utf-8") if path.is_file() else defaults[name]

    def consented(self, participant: str) -> bool:
        """Whether the participant has agreed to the consent text already."""
        return inside(self.root, "online", "consent", f"{participant}.json").exists()

    def record_consent(self, participant: str, when: str) -> None:
        """Keep the participant's agreement (``when``: an ISO time) with the text's digest."""
        text = self.text("consent")
        write_text_atomic(
            inside(self.root, "online", "consent", f"{participant}.json"),
            json.dumps({"participant": participant, "agreed": when,
                        "text_sha256": token_digest(text)}),
        )


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` atomically to ``path``, readable by the owner only (it holds tokens)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.part")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)
