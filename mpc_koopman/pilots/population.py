"""A study population: individuals stratified by skill, novices and an expert."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.pilots.spec import JITTER_Z, PopulationSpec, population_spec
from mpc_koopman.pilots.squad import Pilot, Policy
from mpc_koopman.pilots.traits import PAPER_DT, PAPER_SPEED, Traits, delay_steps

GROUPS = ("individual", "general", "expert")


@dataclass
class Participant:
    """One member of a population.

    Attributes
    ----------
    id : str
        ``"P01"``..., ``"G1"``..., ``"E1"``.
    group : str
        ``"individual"`` (a study participant), ``"general"`` (a novice whose data train the
        General model) or ``"expert"``.
    skill : float
        The latent skill in [0, 1] the traits were drawn from (0 novice, 1 expert).
    traits : Traits
    """

    id: str
    group: str
    skill: float
    traits: Traits

    def __post_init__(self) -> None:
        if self.group not in GROUPS:
            raise ArgumentError(f"group must be one of {GROUPS}, got {self.group!r}")

    def pilot(self, policy: Policy) -> Pilot:
        """A :class:`Pilot` with this participant's traits flying ``policy``."""
        return Pilot(policy, self.traits, self.id)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "id": self.id,
            "group": self.group,
            "skill": float(self.skill),
            "traits": self.traits.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["id"]), str(d["group"]), float(d["skill"]), Traits.from_dict(d["traits"]))


@dataclass
class Population:
    """The participants of a study.

    Attributes
    ----------
    participants : list of Participant
        Individuals first, then the general novices, then the expert(s).
    seed : int or None
        Seed it was drawn from.
    pacing : dict
        ``{"dt": ..., "speed": ...}`` the delays assume (see :func:`delay_steps`).
    name : str
        The population it was drawn from (``"calibrated"``...).
    """

    participants: list[Participant]
    seed: int | None = None
    pacing: dict[str, float] = field(default_factory=lambda: {"dt": PAPER_DT, "speed": PAPER_SPEED})
    name: str = "calibrated"

    def __post_init__(self) -> None:
        ids = [p.id for p in self.participants]
        if len(set(ids)) != len(ids):
            raise ArgumentError(f"participant ids must be unique, got {ids}")

    def __len__(self) -> int:
        return len(self.participants)

    def __iter__(self) -> Iterator[Participant]:
        return iter(self.participants)

    def __getitem__(self, pid: str) -> Participant:
        for p in self.participants:
            if p.id == pid:
                return p
        raise KeyError(f"no participant {pid!r}; ids: {self.ids}")

    @property
    def ids(self) -> list[str]:
        """All participant ids, in order."""
        return [p.id for p in self.participants]

    def group(self, name: str) -> list[Participant]:
        """The participants of one group (``"individual"``, ``"general"``, ``"expert"``)."""
        if name not in GROUPS:
            raise ArgumentError(f"group must be one of {GROUPS}, got {name!r}")
        return [p for p in self.participants if p.group == name]

    @property
    def individuals(self) -> list[Participant]:
        """The study's participants (group ``"individual"``)."""
        return self.group("individual")

    @property
    def general(self) -> list[Participant]:
        """The novices whose data train the General model."""
        return self.group("general")

    @property
    def expert(self) -> Participant:
        """The (first) expert."""
        return self.group("expert")[0]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "name": self.name,
            "seed": self.seed,
            "pacing": dict(self.pacing),
            "participants": [p.to_dict() for p in self.participants],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """Inverse of :meth:`to_dict`."""
        return cls(
            [Participant.from_dict(p) for p in d["participants"]],
            d.get("seed"),
            dict(d.get("pacing", {"dt": PAPER_DT, "speed": PAPER_SPEED})),
            str(d.get("name", "calibrated")),
        )


DEAD_ZONE = 0.05  # the calibrated population's stick dead zone (a gamepad driver's typical)


def _normal(rng: np.random.Generator, sd: float, size: int | None = None) -> Any:
    """Normal draws of mean 0 and standard deviation ``sd``, truncated at
    :data:`~mpc_koopman.pilots.spec.JITTER_Z` standard deviations (the support the spec's
    check assumes); a float, or an array (size,)."""
    bound = JITTER_Z * sd
    return np.clip(rng.normal(0.0, sd, size=size), -bound, bound)


def _draw_traits(
    skill: float, rng: np.random.Generator, dt: float, speed: float, spec: PopulationSpec
) -> Traits:
    """Traits of a person of the given skill: the spec's line from novice to skilled, each
    trait jittered as its ``[jitter]`` says."""
    lerp = {k: spec.novice[k] + (spec.skilled[k] - spec.novice[k]) * skill for k in spec.novice}
    jitter = spec.jitter
    jit = np.exp(_normal(rng, jitter["log_sigma"], size=7))
    delay_s = float(np.clip(lerp["delay_s"] + _normal(rng, jitter["delay_sd_s"]),
                            *jitter["delay_range_s"]))
    return Traits(
        delay=delay_steps(delay_s, dt, speed),
        noise=float(lerp["noise"] * jit[0]),
        sticky=float(min(lerp["sticky"] * jit[1], jitter["sticky_max"])),
        burst_rate=float(lerp["burst_rate"] * jit[2]),
        burst_length=float(max(lerp["burst_length"] * jit[3], 1.0)),
        gain=float(lerp["gain"] * np.exp(_normal(rng, jitter["gain_log_sigma"]))),
        dead_zone=spec.dead_zone,
        saturation=float(np.clip(lerp["saturation"] + _normal(rng, jitter["saturation_sd"]),
                                 *jitter["saturation_range"])),
        learning_trials=float(lerp["learning_trials"] * jit[4]),
        plateau=float(np.clip(lerp["plateau"] * jit[5], *jitter["plateau_range"])),
        corrupt=float(min(lerp["corrupt"] * jit[6], 1.0)),
    )


def _expert_traits(spec: PopulationSpec, dt: float, speed: float) -> Traits:
    values = dict(spec.expert)
    delay = delay_steps(values.pop("delay_s"), dt, speed)
    return Traits(delay=delay, dead_zone=spec.dead_zone, **values)


def fix_traits(traits: Traits, values: Mapping[str, Any]) -> Traits:
    """``traits`` with the fields of ``values`` replaced; an ArgumentError names an unknown
    trait or a bad value."""
    known = Traits.__dataclass_fields__
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ArgumentError(f"unknown trait(s) {unknown}; known: {sorted(known)}")
    return dataclasses.replace(traits, **values)


def make_population(
    seed: int,
    n: int = 16,
    n_general: int = 3,
    *,
    population: str | Path | PopulationSpec = "calibrated",
    traits: Mapping[str, Any] | None = None,
    dt: float = PAPER_DT,
    speed: float = PAPER_SPEED,
) -> Population:
    """Draw a study population from one seed.

    ``n`` individuals ``P01``... with skills stratified over [0.15, 0.85] (one per stratum of
    width 0.7 / n, in a random order, so every population spans weak to good pilots),
    ``n_general`` novices ``G1``... with skills in [0, 0.15], and one expert ``E1``, their
    traits drawn from the ranges of ``population`` (see :mod:`~mpc_koopman.pilots.spec`).

    Parameters
    ----------
    seed : int
        Seed of everything drawn.
    n : int
        Individuals (the paper: 16).
    n_general : int
        Novices for the General model (the paper: 3).
    population : str, path or PopulationSpec
        A population name (:func:`~mpc_koopman.pilots.population_names`; default
        ``"calibrated"``, the paper's), a TOML file, or a spec.
    traits : dict, optional
        Trait values (:class:`Traits` fields, e.g. ``{"burst_rate": 0.03, "delay": 3}``) that
        replace the drawn ones of every individual and novice (not the expert's): a sweep's
        grid point. Every other draw is as without them.
    dt, speed : float
        Pacing the delays assume (see :func:`delay_steps`).

    Returns
    -------
    Population
    """
    check_scalar(seed, "seed", low=0, integer=True)
    check_scalar(n, "n", low=1, integer=True)
    check_scalar(n_general, "n_general", low=0, integer=True)
    spec = population_spec(population)
    ss_ind, ss_gen = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(ss_ind)
    skills = 0.15 + 0.7 * (rng.permutation(n) + rng.random(n)) / n
    people = []
    for i, child in enumerate(ss_ind.spawn(n)):
        s = float(skills[i])
        drawn = _draw_traits(s, np.random.default_rng(child), dt, speed, spec)
        people.append(Participant(f"P{i + 1:02d}", "individual", s, drawn))
    for i, r in enumerate(map(np.random.default_rng, ss_gen.spawn(n_general))):
        s = float(0.15 * r.random())
        people.append(Participant(f"G{i + 1}", "general", s, _draw_traits(s, r, dt, speed, spec)))
    if traits:
        people = [Participant(p.id, p.group, p.skill, fix_traits(p.traits, traits))
                  for p in people]
    people.append(Participant("E1", "expert", 1.0, _expert_traits(spec, dt, speed)))
    return Population(people, int(seed), {"dt": float(dt), "speed": float(speed)}, spec.name)
