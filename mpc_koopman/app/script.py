"""Replay recorded inputs through pygame's event queue, and record them.

A script is a JSON object with two lists of events::

    {"events":    [{"frame": 120, "type": "quit"}],
     "per_trial": [{"frame": 0, "type": "keydown", "key": "up"},
                   {"frame": 25, "type": "keyup", "key": "up"},
                   {"frame": 30, "type": "joyaxis", "axis": 0, "value": 0.8}]}

``events`` are posted at the program's frame ``frame`` (counted from its start); ``per_trial``
events again in every trial, at the trial's frame ``frame`` (a scripted participant, whose
trials then do not depend on where a resumed session started). Types: ``keydown``/``keyup``
(``key``: a pygame key name), ``joyaxis`` (``axis``, ``value``, optional ``instance_id``,
default 0), ``quit``. The events are real pygame events posted to the queue before the frame
reads it, so the program handles them exactly as a person's.
"""

import json
from pathlib import Path

import pygame

from ..errors import ArgumentError
from ..io import write_text_atomic

__all__ = ["Script", "Recorder"]

_TYPES = ("keydown", "keyup", "joyaxis", "quit")


def _check(entry, where):
    if not isinstance(entry, dict) or entry.get("type") not in _TYPES:
        raise ArgumentError(f"{where}: each event needs a 'type' in {_TYPES}, got {entry!r}")
    if not isinstance(entry.get("frame"), int) or entry["frame"] < 0:
        raise ArgumentError(f"{where}: event {entry!r} needs an integer 'frame' >= 0")
    if entry["type"] in ("keydown", "keyup"):
        pygame.key.key_code(entry.get("key", ""))  # ValueError on an unknown name
    if entry["type"] == "joyaxis" and not {"axis", "value"} <= set(entry):
        raise ArgumentError(f"{where}: joyaxis event {entry!r} needs 'axis' and 'value'")
    return entry


def _event(entry):
    kind = entry["type"]
    if kind == "quit":
        return pygame.event.Event(pygame.QUIT)
    if kind == "joyaxis":
        return pygame.event.Event(
            pygame.JOYAXISMOTION,
            instance_id=entry.get("instance_id", 0),
            joy=entry.get("instance_id", 0),
            axis=int(entry["axis"]),
            value=float(entry["value"]),
        )
    key = pygame.key.key_code(entry["key"])
    etype = pygame.KEYDOWN if kind == "keydown" else pygame.KEYUP
    return pygame.event.Event(etype, key=key, mod=0, scancode=0, unicode="")


class Script:
    """Posts a script's events frame by frame.

    Parameters
    ----------
    data : dict
        ``{"events": [...], "per_trial": [...]}`` as in the module docstring.
    """

    def __init__(self, data):
        if not isinstance(data, dict) or not set(data) <= {"events", "per_trial"}:
            raise ArgumentError("an input script is an object with 'events' and/or 'per_trial'")
        self.events = self._index(data.get("events", []), "events")
        self.per_trial = self._index(data.get("per_trial", []), "per_trial")

    @staticmethod
    def _index(entries, where):
        by_frame = {}
        for e in entries:
            by_frame.setdefault(_check(e, where)["frame"], []).append(_event(e))
        return by_frame

    @classmethod
    def load(cls, path):
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ArgumentError(f"{path}: not a JSON input script ({exc})") from exc
        return cls(data)

    def post(self, frame=None, trial_frame=None):
        """Post the events due at program frame ``frame`` and trial frame ``trial_frame``
        (None: none of that kind)."""
        due = list(self.events.get(frame, ())) if frame is not None else []
        if trial_frame is not None:
            due += self.per_trial.get(trial_frame, ())
        for ev in due:
            pygame.event.post(ev)


class Recorder:
    """Collects the input events of a run as a script's ``events`` list (``--record-script``)."""

    def __init__(self):
        self.entries = []

    def add(self, frame, event):
        if event.type in (pygame.KEYDOWN, pygame.KEYUP):
            kind = "keydown" if event.type == pygame.KEYDOWN else "keyup"
            self.entries.append({"frame": frame, "type": kind, "key": pygame.key.name(event.key)})
        elif event.type == pygame.JOYAXISMOTION:
            self.entries.append(
                {
                    "frame": frame,
                    "type": "joyaxis",
                    "axis": event.axis,
                    "value": round(float(event.value), 4),
                    "instance_id": event.instance_id,
                }
            )

    def save(self, path):
        write_text_atomic(path, json.dumps({"events": self.entries}, indent=0))
