"""Replay recorded inputs through pygame's event queue, and record them.

A script is a JSON object with two lists of events::

    {"events":    [{"frame": 120, "type": "quit"}],
     "per_trial": [{"frame": 0, "type": "keydown", "key": "up"},
                   {"frame": 25, "type": "keyup", "key": "up"},
                   {"frame": 30, "type": "joyaxis", "axis": 0, "value": 0.8}]}

``events`` are posted at the program's frame ``frame`` (counted from its start); ``per_trial``
events again in every trial, at the trial's frame ``frame`` (a scripted participant, whose
trials then do not depend on where a resumed session started). Types: ``keydown``/``keyup``
(``key``: a pygame key name), ``joyaxis`` (``axis``, an integer >= 0; ``value``, a number in
[-1, 1]; optional ``instance_id``, an integer >= 0, default 0), ``quit``; ``frame`` is an
integer >= 0. No other fields. The events are real pygame events posted to the queue before
the frame reads it, so the program handles them exactly as a person's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pygame

from mpc_koopman.app._files import Fields, read_document
from mpc_koopman.core.io import write_text_atomic

__all__ = ["Script", "Recorder"]

_TYPES = ("keydown", "keyup", "joyaxis", "quit")
#: The required and the optional fields of each event type.
_FIELDS = {
    "keydown": (("frame", "type", "key"), ()),
    "keyup": (("frame", "type", "key"), ()),
    "joyaxis": (("frame", "type", "axis", "value"), ("instance_id",)),
    "quit": (("frame", "type"), ()),
}


def _event(fields, entry, where):
    """The pygame event of a script entry, every field checked (see the module docstring)."""
    kind = fields.table(entry, where, None, ("type",), kind="event")["type"]
    if not isinstance(kind, str) or kind not in _TYPES:
        fields.fail(f"{where}.type", f"must be one of {', '.join(_TYPES)}, got {fields.show(kind)}")
    required, optional = _FIELDS[kind]
    fields.table(entry, where, required + optional, required, kind=f"{kind} event")
    fields.integer(entry["frame"], f"{where}.frame")
    if kind == "quit":
        return pygame.event.Event(pygame.QUIT)
    if kind == "joyaxis":
        instance = fields.integer(entry.get("instance_id", 0), f"{where}.instance_id")
        return pygame.event.Event(
            pygame.JOYAXISMOTION,
            instance_id=instance,
            joy=instance,
            axis=fields.integer(entry["axis"], f"{where}.axis"),
            value=fields.real(entry["value"], f"{where}.value", -1.0, 1.0),
        )
    key = pygame.key.key_code(fields.key_name(entry["key"], f"{where}.key"))
    etype = pygame.KEYDOWN if kind == "keydown" else pygame.KEYUP
    return pygame.event.Event(etype, key=key, mod=0, scancode=0, unicode="")


class Script:
    """Posts a script's events frame by frame.

    Parameters
    ----------
    data : dict
        ``{"events": [...], "per_trial": [...]}`` as in the module docstring.
    source : str
        Where ``data`` came from (the file's path), the start of every error message.

    Raises
    ------
    ArgumentError
        ``data`` is not such an object: an unknown key, ``events`` or ``per_trial`` not a
        list, an event of an unknown type, with an unknown or missing field, a ``frame``,
        ``axis`` or ``instance_id`` that is not an integer >= 0, a ``value`` that is not a
        number in [-1, 1], a ``key`` that is not a pygame key name. The message names the
        field (``per_trial[3].value``).
    """

    def __init__(self, data: Any, source: str | Path = "input script") -> None:
        fields = Fields(source)
        fields.table(data, "the top level", ("events", "per_trial"), kind="input script")
        self.events = self._index(fields, data.get("events", []), "events")
        self.per_trial = self._index(fields, data.get("per_trial", []), "per_trial")

    @staticmethod
    def _index(fields, entries, where):
        by_frame = {}
        for i, entry in enumerate(fields.array(entries, where)):
            event = _event(fields, entry, f"{where}[{i}]")
            by_frame.setdefault(entry["frame"], []).append(event)
        return by_frame

    @classmethod
    def load(cls, path: str | Path) -> Script:
        """Read a JSON input script.

        Raises
        ------
        ArgumentError
            ``"<path>: ..."``: the file cannot be read, is not UTF-8 JSON, or its content is
            not a script (see :class:`Script`).
        """
        return cls(read_document(path, "input script"), source=path)

    def post(self, frame: int | None = None, trial_frame: int | None = None) -> None:
        """Post the events due at program frame ``frame`` and trial frame ``trial_frame``
        (None: none of that kind)."""
        due = list(self.events.get(frame, ())) if frame is not None else []
        if trial_frame is not None:
            due += self.per_trial.get(trial_frame, ())
        for ev in due:
            pygame.event.post(ev)


class Recorder:
    """Collects the input events of a run as a script's ``events`` list (``--record-script``).

    A stick reading that is not finite is recorded as the 0 the program read for it.
    """

    def __init__(self) -> None:
        self.entries: list[dict[str, Any]] = []

    def add(self, frame: int, event: pygame.event.Event) -> None:
        if event.type in (pygame.KEYDOWN, pygame.KEYUP):
            kind = "keydown" if event.type == pygame.KEYDOWN else "keyup"
            self.entries.append({"frame": frame, "type": kind, "key": pygame.key.name(event.key)})
        elif event.type == pygame.JOYAXISMOTION:
            value = float(event.value)
            self.entries.append(
                {
                    "frame": frame,
                    "type": "joyaxis",
                    "axis": event.axis,
                    "value": round(value, 4) if math.isfinite(value) else 0.0,
                    "instance_id": event.instance_id,
                }
            )

    def save(self, path: str | Path) -> None:
        write_text_atomic(path, json.dumps({"events": self.entries}, indent=0, allow_nan=False))
