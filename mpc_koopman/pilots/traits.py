"""The traits of a synthetic participant, and the pacing their delays assume."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Self

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar

PAPER_DT = 0.02  # seconds of simulated time per environment step
PAPER_SPEED = 0.2  # simulated seconds per wall-clock second (0.02 s steps at 10 Hz)

#: The largest reaction delay in wall-clock seconds (a population file's ``delay_s``): far
#: beyond any person's, and what keeps the pilot's history of seen states small.
MAX_DELAY_S = 10.0

#: Each trait's bounds ``(low, high)``, inclusive; ``low`` is exclusive for the traits of
#: :data:`POSITIVE`. The upper bounds are far beyond any person's and bound the work a trait
#: causes: ``delay`` (steps) sizes the history of seen states, ``burst_length`` (steps) the
#: geometric draw; the scales are input units. The bounds on the stick's reach (``gain`` and
#: ``saturation`` at least a thousandth of its travel, ``dead_zone`` at most 99 % of it) keep
#: out the pilot that never moves an actuator: its data hold no input, and no model learnt from
#: them can be controlled (the study would stop only after flying).
TRAIT_BOUNDS: dict[str, tuple[float, float]] = {
    "delay": (0, 1000),
    "noise": (0.0, 100.0),
    "sticky": (0.0, 1.0),
    "burst_rate": (0.0, 1.0),
    "burst_length": (1.0, 1e4),
    "gain": (1e-3, 100.0),
    "dead_zone": (0.0, 0.99),
    "saturation": (1e-3, 100.0),
    "learning_trials": (0.0, 1e6),
    "plateau": (0.0, 1.0),
    "corrupt": (0.0, 1.0),
}

#: The traits that must be > their lower bound (not only >=).
POSITIVE = ("learning_trials",)


def check_trait(name: str, value: object, where: str = "") -> None:
    """Refuse a value of trait ``name`` outside :data:`TRAIT_BOUNDS` (an ArgumentError naming
    ``where`` + ``name`` and the limit)."""
    low, high = TRAIT_BOUNDS[name]
    label = f"{where}{name}"
    check_scalar(value, label, low=low, high=high, low_inclusive=name not in POSITIVE,
                 integer=name == "delay")


def check_reach(gain: float, dead_zone: float, randomness: float = 0.0, where: str = "") -> None:
    """Refuse a pilot that never acts: one whose fullest deflection (``gain`` times the input
    box's edge, 1) stays inside its stick's ``dead_zone``, with no noise or corruption
    (``randomness`` > 0) to move it out. Its data hold no input, and no model learnt from
    them can be controlled."""
    if gain <= dead_zone and randomness == 0.0:
        raise ArgumentError(
            f"{where}gain {gain:g} <= dead_zone {dead_zone:g}: the pilot's fullest deflection "
            "never leaves its stick's dead zone, so it never acts (and no model can be "
            "learnt from its data)")


def delay_steps(delay_s: float, dt: float = PAPER_DT, speed: float = PAPER_SPEED) -> int:
    """Steps of a human delay of ``delay_s`` wall-clock seconds at the given pacing.

    Parameters
    ----------
    delay_s : float
        Reaction delay (seconds of wall-clock time).
    dt : float
        Simulated seconds per step.
    speed : float
        Simulated seconds per wall-clock second (1 = real time).

    Returns
    -------
    int
        ``round(delay_s * speed / dt)``.
    """
    check_scalar(delay_s, "delay_s", low=0.0, high=MAX_DELAY_S)
    check_scalar(dt, "dt", low=0.0, low_inclusive=False)
    check_scalar(speed, "speed", low=0.0, low_inclusive=False)
    return int(round(delay_s * speed / dt))


@dataclass(frozen=True)
class Traits:
    """A participant's traits; the defaults are the ideal pilot (the base policy itself).

    Every trait also has an upper bound (:data:`TRAIT_BOUNDS`), checked on construction.

    Attributes
    ----------
    delay : int
        Reaction delay (steps), >= 0.
    noise : float
        Remnant: standard deviation of the noise added to each input (input units), >= 0.
    sticky : float
        Probability per step of repeating the last output, in [0, 1].
    burst_rate : float
        Probability per step of starting a wrong-direction burst, in [0, 1].
    burst_length : float
        Mean burst length (steps), >= 1.
    gain : float
        Scale on the base policy's input, >= 1e-3.
    dead_zone : float
        Stick dead zone (input units), in [0, 0.99].
    saturation : float
        Largest |u_i| the participant produces (input units), >= 1e-3.
    learning_trials : float
        Time constant of the skill curve (trials), > 0.
    plateau : float
        Fraction of the initial deficit left after long practice, in [0, 1].
    corrupt : float
        Probability per step and input of replacing the input by a uniform random one in
        [-saturation, saturation] (the literature's "noisy" pilot), in [0, 1].
    """

    delay: int = 0
    noise: float = 0.0
    sticky: float = 0.0
    burst_rate: float = 0.0
    burst_length: float = 1.0
    gain: float = 1.0
    dead_zone: float = 0.0
    saturation: float = 1.0
    learning_trials: float = 1.0
    plateau: float = 1.0
    corrupt: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            check_trait(f.name, getattr(self, f.name))
        check_reach(self.gain, self.dead_zone, self.noise + self.corrupt)

    def residual(self, trial_index: int) -> float:
        """r(n): the fraction of the initial deficit left before trial ``trial_index``."""
        check_scalar(trial_index, "trial_index", low=0, integer=True)
        return self.plateau + (1.0 - self.plateau) * math.exp(-trial_index / self.learning_trials)

    def at_trial(self, trial_index: int) -> Traits:
        """The effective traits before trial ``trial_index`` (0-based) of practice.

        Returns
        -------
        Traits
            Noise, sticky, burst rate, corruption and gain error scaled by :meth:`residual`;
            the learning parameters are kept, so ``t.at_trial(n)`` describes the same person.
        """
        r = self.residual(trial_index)
        return Traits(
            delay=self.delay,
            noise=self.noise * r,
            sticky=self.sticky * r,
            burst_rate=self.burst_rate * r,
            burst_length=self.burst_length,
            gain=1.0 + (self.gain - 1.0) * r,
            dead_zone=self.dead_zone,
            saturation=self.saturation,
            learning_trials=self.learning_trials,
            plateau=self.plateau,
            corrupt=self.corrupt * r,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the traits."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ArgumentError(f"unknown trait(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**d)
