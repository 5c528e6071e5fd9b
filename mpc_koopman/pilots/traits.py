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
    check_scalar(delay_s, "delay_s", low=0.0)
    check_scalar(dt, "dt", low=0.0, low_inclusive=False)
    check_scalar(speed, "speed", low=0.0, low_inclusive=False)
    return int(round(delay_s * speed / dt))


@dataclass(frozen=True)
class Traits:
    """A participant's traits; the defaults are the ideal pilot (the base policy itself).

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
        Scale on the base policy's input, > 0.
    dead_zone : float
        Stick dead zone (input units), in [0, 1).
    saturation : float
        Largest |u_i| the participant produces (input units), > 0.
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
        check_scalar(self.delay, "delay", low=0, integer=True)
        check_scalar(self.noise, "noise", low=0.0)
        check_scalar(self.sticky, "sticky", low=0.0, high=1.0)
        check_scalar(self.burst_rate, "burst_rate", low=0.0, high=1.0)
        check_scalar(self.burst_length, "burst_length", low=1.0)
        check_scalar(self.gain, "gain", low=0.0, low_inclusive=False)
        check_scalar(self.dead_zone, "dead_zone", low=0.0)
        if self.dead_zone >= 1.0:
            raise ArgumentError(f"`dead_zone == {self.dead_zone}`, must be < 1")
        check_scalar(self.saturation, "saturation", low=0.0, low_inclusive=False)
        check_scalar(self.learning_trials, "learning_trials", low=0.0, low_inclusive=False)
        check_scalar(self.plateau, "plateau", low=0.0, high=1.0)
        check_scalar(self.corrupt, "corrupt", low=0.0, high=1.0)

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
