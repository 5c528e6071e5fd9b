"""The user's input from the keyboard and from joysticks or gamepads, read from pygame events.

Both devices are driven by events only (``KEYDOWN``/``KEYUP``, ``JOYAXISMOTION``,
``JOYDEVICEADDED``/``JOYDEVICEREMOVED``), never by polling, so inputs replayed through the event
queue (:mod:`mpc_koopman.app.script`) act exactly as a person's.

Bindings
--------
One binding per input dimension of the task, in order. The default for a two-input task is
the paper's gamepad mapping: the right stick's vertical axis (the dominant hand) drives input
0 (the lander's main engine, pushed up = positive), the left stick's horizontal axis input 1
(the side engines, right = positive); on the keyboard Up/W and Down/S drive input 0, Right/D
and Left/A input 1. A JSON or TOML file remaps them::

    {"dead_zone": 0.05, "ramp_s": 0.4,
     "inputs": [{"axis": 4, "invert": true,
                 "keys_pos": ["up", "w"], "keys_neg": ["down", "s"]},
                {"axis": 0, "invert": false,
                 "keys_pos": ["right", "d"], "keys_neg": ["left", "a"]}]}

Axis numbers are pygame's (SDL's) for the device; ``python -m pygame.examples.joystick`` shows
them as the sticks move. Every field is optional but ``inputs``: ``dead_zone`` a number in
[0, 1), ``ramp_s`` one in [0, 10] s; per binding ``axis`` an integer >= 0 (absent: no stick),
``invert`` true or false, ``keys_pos``/``keys_neg`` lists of pygame key names.

A stick reading that is not finite (a faulty driver) is read as 0 until the axis reports a
number again, and :attr:`UserInput.nonfinite` says so for the frame, so a trial goes on and
the loop can flag it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pygame

from mpc_koopman.app._files import Fields, read_document
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import StrPath
from mpc_koopman.core.validation import check_scalar

__all__ = ["Binding", "InputConfig", "Keyboard", "Joysticks", "UserInput", "default_bindings"]

#: Stick dead zone of a typical gamepad driver (method.md).
DEAD_ZONE = 0.05
#: Seconds a held key takes to ramp its input from 0 to full.
RAMP_S = 0.4
#: The longest ramp a config may ask for, s (half a trial of the paper's task).
RAMP_MAX_S = 10.0
_CONFIG_FIELDS = ("dead_zone", "ramp_s", "inputs")
_BINDING_FIELDS = ("axis", "invert", "keys_pos", "keys_neg")


@dataclass
class Binding:
    """How one input dimension is read.

    Attributes
    ----------
    axis : int or None
        Joystick axis (pygame numbering); None: no stick.
    invert : bool
        Negate the axis (SDL reports a stick pushed up as -1).
    keys_pos, keys_neg : list of str
        pygame key names (``pygame.key.name``) that drive the input towards +1 / -1.
    """

    axis: int | None = None
    invert: bool = False
    keys_pos: list[str] = field(default_factory=list)
    keys_neg: list[str] = field(default_factory=list)


def default_bindings(nu: int) -> list[Binding]:
    """The paper's mapping for a two-input task; for other ``nu`` only the keyboard pairs."""
    pairs = [
        (["up", "w"], ["down", "s"]),
        (["right", "d"], ["left", "a"]),
        (["i"], ["k"]),
        (["l"], ["j"]),
    ]
    if nu > len(pairs):
        raise ArgumentError(f"no default bindings for {nu} inputs; give an input config file")
    axes = [(4, True), (0, False)] if nu == 2 else [(None, False)] * nu
    return [
        Binding(axis=a, invert=inv, keys_pos=list(p), keys_neg=list(n))
        for (a, inv), (p, n) in zip(axes, pairs[:nu])
    ]


@dataclass
class InputConfig:
    """Bindings, stick dead zone and key ramp.

    Attributes
    ----------
    bindings : list of Binding
        One per input dimension.
    dead_zone : float
        Stick deflections below this magnitude read as 0; the rest is rescaled to [0, 1].
    ramp_s : float
        Seconds a held key takes to reach full input (0: at once).
    """

    bindings: list[Binding]
    dead_zone: float = DEAD_ZONE
    ramp_s: float = RAMP_S

    @classmethod
    def load(cls, path: StrPath | None, nu: int,
             defaults: Sequence[Mapping[str, Any]] | None = None) -> InputConfig:
        """Read a ``.json`` or ``.toml`` config (see the module docstring) for ``nu`` inputs;
        ``path`` None gives the defaults.

        Parameters
        ----------
        path : path or None
        nu : int
        defaults : list of dict, optional
            The bindings without a file: one dict of :class:`Binding`'s fields per input (a
            scenario declares them in its ``Task.extra["bindings"]``, e.g. the cart-pole's
            Left/Right keys); None: :func:`default_bindings`.

        Raises
        ------
        ArgumentError
            ``nu`` not an integer >= 1, or ``defaults`` not ``nu`` bindings; or
            ``"<path>: ..."``, naming the field: the file cannot be read, is not UTF-8
            JSON/TOML, is not an object of the fields above, lists another number of
            bindings than ``nu``, or holds a value of the wrong kind or outside its range.
        """
        check_scalar(nu, "nu", low=1, integer=True)
        if path is None and defaults is not None:
            if len(defaults) != nu:
                raise ArgumentError(f"defaults must list {nu} bindings, got {len(defaults)}")
            return cls([Binding(**b) for b in defaults])
        if path is None:
            return cls(default_bindings(nu))
        path = Path(path)
        data = read_document(path, "input config", toml=path.suffix.lower() == ".toml")
        f = Fields(path)
        f.table(data, "the top level", _CONFIG_FIELDS, ("inputs",), kind="input config")
        entries = f.array(data["inputs"], "inputs")
        if len(entries) != nu:
            f.fail("inputs", f"must list {nu} bindings, got {len(entries)}")
        bindings = []
        for i, entry in enumerate(entries):
            where = f"inputs[{i}]"
            f.table(entry, where, _BINDING_FIELDS, kind="binding")
            axis = entry.get("axis")
            keys = {
                side: [
                    f.key_name(name, f"{where}.{side}[{j}]")
                    for j, name in enumerate(f.array(entry.get(side, []), f"{where}.{side}"))
                ]
                for side in ("keys_pos", "keys_neg")
            }
            bindings.append(
                Binding(
                    axis=None if axis is None else f.integer(axis, f"{where}.axis"),
                    invert=f.boolean(entry.get("invert", False), f"{where}.invert"),
                    **keys,
                )
            )
        dead_zone = f.real(data.get("dead_zone", DEAD_ZONE), "dead_zone", 0.0, 1.0, high_open=True)
        ramp = f.real(data.get("ramp_s", RAMP_S), "ramp_s", 0.0, RAMP_MAX_S)
        return cls(bindings, dead_zone, ramp)


class Keyboard:
    """Held keys ramp their input towards +-1; releasing them drops it to 0 at once.

    Parameters
    ----------
    config : InputConfig
    pace : float
        Frames per second: the ramp climbs ``1 / (ramp_s * pace)`` per frame.
    """

    def __init__(self, config: InputConfig, pace: float) -> None:
        nu = len(config.bindings)
        self._pos = [{pygame.key.key_code(k) for k in b.keys_pos} for b in config.bindings]
        self._neg = [{pygame.key.key_code(k) for k in b.keys_neg} for b in config.bindings]
        self.step = 1.0 if config.ramp_s == 0 else min(1.0, 1.0 / (config.ramp_s * pace))
        self.held: set[int] = set()  # pygame key codes
        self.value = np.zeros(nu)

    def handle(self, event: pygame.event.Event) -> None:
        if event.type == pygame.KEYDOWN:
            self.held.add(event.key)
        elif event.type == pygame.KEYUP:
            self.held.discard(event.key)

    def update(self) -> np.ndarray:
        """Advance the ramps by one frame; returns the keyboard's input (nu,)."""
        for i, (pos, neg) in enumerate(zip(self._pos, self._neg)):
            want = float(bool(self.held & pos)) - float(bool(self.held & neg))
            if want == 0.0:
                self.value[i] = 0.0
            elif np.sign(self.value[i]) != want:  # pressed, or reversed: start the ramp again
                self.value[i] = want * self.step
            else:
                self.value[i] = want * min(1.0, abs(self.value[i]) + self.step)
        return self.value

    def reset(self) -> None:
        """Forget held keys and ramps (a new trial: keys must be pressed anew)."""
        self.held.clear()
        self.value[:] = 0.0


class Joysticks:
    """Joysticks and gamepads, hot-plugged; the input is the sum over the devices.

    Axis positions are kept per device ``instance_id`` from ``JOYAXISMOTION`` events, so an
    event posted without a device (a replayed script, a test) counts like a real one. A
    reading that is not finite is kept as 0 and remembered in :attr:`nonfinite_axes` until
    the axis reports a finite value (or its device is unplugged).
    """

    def __init__(self, config: InputConfig) -> None:
        self.config = config
        self.devices: dict[int, pygame.joystick.JoystickType] = {}  # by instance_id
        self.axes: dict[int, dict[int, float]] = {}  # instance_id -> {axis: value}
        # (instance_id, axis) whose last reading was not finite
        self.nonfinite_axes: set[tuple[int, int]] = set()
        self._bound = {b.axis for b in config.bindings if b.axis is not None}

    def handle(self, event: pygame.event.Event) -> None:
        if event.type == pygame.JOYDEVICEADDED:
            js = pygame.joystick.Joystick(event.device_index)
            self.devices[js.get_instance_id()] = js
        elif event.type == pygame.JOYDEVICEREMOVED:
            self.devices.pop(event.instance_id, None)
            self.axes.pop(event.instance_id, None)  # an unplugged stick gives no input
            self.nonfinite_axes = {k for k in self.nonfinite_axes if k[0] != event.instance_id}
        elif event.type == pygame.JOYAXISMOTION:
            value = float(event.value)
            if math.isfinite(value):
                self.nonfinite_axes.discard((event.instance_id, event.axis))
            else:
                self.nonfinite_axes.add((event.instance_id, event.axis))
                value = 0.0
            self.axes.setdefault(event.instance_id, {})[event.axis] = value

    @property
    def nonfinite(self) -> bool:
        """Whether an axis bound to an input holds a non-finite reading (read as 0)."""
        return any(axis in self._bound for _, axis in self.nonfinite_axes)

    def value(self) -> np.ndarray:
        """The sticks' input (nu,), dead zone applied, each entry in [-1, 1]."""
        dz = self.config.dead_zone
        out = np.zeros(len(self.config.bindings))
        for axes in self.axes.values():
            for i, b in enumerate(self.config.bindings):
                v = axes.get(b.axis, 0.0) if b.axis is not None else 0.0
                v = -v if b.invert else v
                if abs(v) <= dz:
                    continue
                out[i] += np.sign(v) * (abs(v) - dz) / (1.0 - dz)
        return np.clip(out, -1.0, 1.0)

    def names(self) -> list[str]:
        return [js.get_name() for js in self.devices.values()]


class UserInput:
    """Keyboard plus joysticks: the user's input of one frame.

    Parameters
    ----------
    config : InputConfig
    pace : float
        Frames per second (the keyboard ramp).
    """

    def __init__(self, config: InputConfig, pace: float) -> None:
        self.keyboard = Keyboard(config, pace)
        self.joysticks = Joysticks(config)

    def handle(self, event: pygame.event.Event) -> None:
        """Take one pygame event."""
        self.keyboard.handle(event)
        self.joysticks.handle(event)

    def read(self) -> np.ndarray:
        """The user's input (nu,) in [-1, 1] for this frame (advances the key ramps); always
        finite (see :attr:`nonfinite`)."""
        return np.clip(self.keyboard.update() + self.joysticks.value(), -1.0, 1.0)

    @property
    def nonfinite(self) -> bool:
        """Whether this frame's input holds a stick reading that was not finite, read as 0."""
        return self.joysticks.nonfinite

    def reset(self) -> None:
        self.keyboard.reset()
