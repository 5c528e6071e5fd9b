"""Pilot populations as data: the trait ranges a population is drawn from, read from TOML.

A population file (the package's are in ``populations/``, one per population; a user's own
file works the same way) holds::

    name = "delay"                    # optional; default: the file's stem
    description = "..."
    pilot = "crossover"               # optional: the base-pilot family (default heuristic)
    dead_zone = 0.05                  # every person's stick dead zone (input units)
    [novice]                          # traits at skill 0 ...
    delay_s = 0.8                     # reaction delay, wall-clock seconds
    [skilled]                         # ... and at skill 1, linearly interpolated between
    delay_s = 0.3
    [expert]                          # the expert E1 (no jitter)
    delay_s = 0.18
    [jitter]                          # optional: how each person departs from the line
    delay_range_s = [0.1, 1.2]

The keys of ``[novice]``, ``[skilled]`` and ``[expert]`` are :data:`RANGE_KEYS`: the fields of
:class:`~mpc_koopman.pilots.Traits` with the delay in seconds (``delay_s``) instead of
steps; a key left out is the ideal pilot's value (no delay, no deficit, no learning). The
``[jitter]`` keys and their defaults are :data:`JITTER`. :func:`population_spec` reads a
name or a path; unknown keys, bad values and malformed files are an ArgumentError naming the
file and the key. A file is read once (then taken from a cache while its size and time stamp
stay the same), and one larger than :data:`MAX_FILE_BYTES` is refused unread.

Not only the novice, skilled and expert values are checked: the jitter's normal draws are
truncated at :data:`JITTER_Z` standard deviations, so every trait a person can be drawn with
lies in a bounded support (:func:`trait_support`), and that whole support must lie within the
trait's bounds (:data:`~mpc_koopman.pilots.traits.TRAIT_BOUNDS`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import read_document
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.pilots.families import get as get_family
from mpc_koopman.pilots.traits import (
    MAX_DELAY_S,
    TRAIT_BOUNDS,
    Traits,
    check_reach,
    check_trait,
)

__all__ = ["PopulationSpec", "population_spec", "population_names", "trait_support",
           "check_least_able",
           "RANGE_KEYS", "JITTER", "JITTER_Z", "MAX_LOG_SIGMA", "MAX_FILE_BYTES"]

#: The largest population file read (bytes): the package's are a few hundred bytes, and a
#: larger file is refused before it is parsed.
MAX_FILE_BYTES = 1_000_000

#: The jitter's normal draws are truncated at this many standard deviations (a draw beyond is
#: clipped to it), which bounds the support of every drawn trait.
JITTER_Z = 6.0

#: The largest ``log_sigma`` and ``gain_log_sigma`` of a ``[jitter]`` table.
MAX_LOG_SIGMA = 2.0

FOLDER = Path(__file__).resolve().parent / "populations"
DEFAULT = "calibrated"

#: The keys of a trait table; ``delay_s`` in seconds, the others as the Traits fields.
RANGE_KEYS = ("delay_s",) + tuple(f.name for f in fields(Traits) if f.name not in
                                  ("delay", "dead_zone"))

#: ``[jitter]`` keys and defaults (the calibrated population's): the log-normal spread of
#: noise, sticky, burst rate and length, learning time, plateau and corruption; that of the
#: gain; the normal spread of the delay (s) and of the saturation; and the ranges they are
#: clipped to.
JITTER = {
    "log_sigma": 0.2,
    "gain_log_sigma": 0.15,
    "delay_sd_s": 0.03,
    "delay_range_s": (0.12, 0.6),
    "saturation_sd": 0.03,
    "saturation_range": (0.6, 1.0),
    "sticky_max": 0.9,
    "plateau_range": (0.05, 1.0),
}
_IDEAL = {"delay_s": 0.0, **{k: v for k, v in Traits().to_dict().items() if k in RANGE_KEYS}}


@dataclass(frozen=True)
class PopulationSpec:
    """What a population is drawn from (see the module docstring).

    Attributes
    ----------
    name, description : str
    novice, skilled, expert : dict
        Every key of :data:`RANGE_KEYS`, float values.
    dead_zone : float
    jitter : dict
        Every key of :data:`JITTER`.
    source : str
        The file it was read from.
    pilot : str
        The base-pilot family the file names (:mod:`~mpc_koopman.pilots.families`); empty:
        none (a study's own choice, else the heuristic).
    """

    name: str
    description: str
    novice: dict[str, float]
    skilled: dict[str, float]
    expert: dict[str, float]
    dead_zone: float = 0.05
    jitter: dict[str, Any] = field(default_factory=lambda: dict(JITTER))
    source: str = ""
    pilot: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (without ``source``: two files saying the same are the same; and
        without ``pilot`` when it names none, as every file's before families existed)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"}
        if not self.pilot:
            del d["pilot"]
        d["jitter"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.jitter.items()}
        return d

    def digest(self) -> str:
        """A short hash of :meth:`to_dict`: a study's trials carry it (a changed file is a
        changed study)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def population_names() -> list[str]:
    """The names of the package's populations."""
    return sorted(p.stem for p in FOLDER.glob("*.toml"))


def population_spec(population: str | Path | PopulationSpec = DEFAULT) -> PopulationSpec:
    """The :class:`PopulationSpec` of a package population's name or of a TOML file's path.

    Raises ArgumentError for an unknown name, a file that does not exist or cannot be read
    as TOML, an unknown key or a bad value (each message starts with the file).
    """
    if isinstance(population, PopulationSpec):
        return population
    if not isinstance(population, (str, Path)):
        raise ArgumentError(f"population must be a name or a path, got {population!r}")
    text = str(population)
    path = FOLDER / f"{text}.toml" if text in population_names() else Path(text)
    if not path.is_file():
        raise ArgumentError(f"population {text!r} is neither one of {population_names()} "
                            "nor a TOML file")
    stat = path.stat()
    return _read_spec(str(path.resolve()), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _read_spec(path_text: str, size: int, mtime_ns: int) -> PopulationSpec:
    """The spec of the file at ``path_text``, parsed and checked once per (size, mtime):
    the option check, the study's check, its digest and every sweep cell share it."""
    path = Path(path_text)
    data = read_document(path, "population file", toml=True, max_bytes=MAX_FILE_BYTES)
    try:
        return _spec(data, path)
    except ArgumentError as exc:
        raise ArgumentError(f"{path}: {exc}") from None


def _spec(data: dict[str, Any], path: Path) -> PopulationSpec:
    known = {"name", "description", "pilot", "dead_zone", "novice", "skilled", "expert",
             "jitter"}
    _no_unknown(data, known, "top-level key")
    for key in ("novice", "skilled", "expert"):
        if not isinstance(data.get(key), dict):
            raise ArgumentError(f"[{key}] must be a table of traits")
    tables = {key: _traits_table(data[key], key) for key in ("novice", "skilled", "expert")}
    jitter = dict(JITTER)
    given = data.get("jitter", {})
    if not isinstance(given, dict):
        raise ArgumentError("[jitter] must be a table")
    _no_unknown(given, JITTER, "[jitter] key")
    for key, value in given.items():
        high = MAX_LOG_SIGMA if key.endswith("log_sigma") else None
        jitter[key] = _range(value, key) if isinstance(JITTER[key], tuple) else float(
            check_scalar(value, f"[jitter] {key}", low=0.0, high=high))
    name, description = data.get("name", path.stem), data.get("description", "")
    pilot = data.get("pilot", "")
    for key, value in (("name", name), ("description", description), ("pilot", pilot)):
        if not isinstance(value, str):
            raise ArgumentError(f"{key} must be a string, got {value!r}")
    if pilot:
        get_family(pilot)  # an unknown family or a bad option: refused here, by name
    dead_zone = float(check_scalar(data.get("dead_zone", 0.05), "dead_zone", low=0.0,
                                   high=TRAIT_BOUNDS["dead_zone"][1]))
    spec = PopulationSpec(name, description, dead_zone=dead_zone, jitter=jitter,
                          source=str(path), pilot=pilot, **tables)
    for key in ("novice", "skilled", "expert"):  # every end of the line a valid person
        _person(getattr(spec, key), dead_zone, key)
    support = trait_support(spec)
    for trait, (low, high, keys) in support.items():  # and every person between
        for value in (low, high):
            try:
                if trait == "delay_s":
                    check_scalar(value, trait, low=0.0, high=MAX_DELAY_S)
                else:
                    check_trait(trait, value)
            except ArgumentError as exc:
                raise ArgumentError(f"{keys}: a person can be drawn with {exc}") from None
    check_least_able(spec)
    return spec


def check_least_able(spec: PopulationSpec, fixed: dict[str, Any] | None = None) -> None:
    """Refuse a population (with the trait values ``fixed`` for everyone, a sweep's grid
    point) in which a person can be drawn who never acts (:func:`check_reach`): the lowest
    gain of its support, with its least noise and corruption, against its dead zone."""
    fixed = fixed or {}
    support = trait_support(spec)

    def least(trait: str) -> float:
        return float(fixed.get(trait, support[trait][0]))

    try:
        check_reach(least("gain"), float(fixed.get("dead_zone", spec.dead_zone)),
                    least("noise") + least("corrupt"))
    except ArgumentError as exc:
        where = f"{spec.source or spec.name}: " + (
            f"with {', '.join(f'{k}={v:g}' for k, v in sorted(fixed.items()))}, " if fixed
            else f"{support['gain'][2]}, noise and corrupt: ")
        raise ArgumentError(f"{where}a person can be drawn with {exc}") from None


def trait_support(spec: PopulationSpec) -> dict[str, tuple[float, float, str]]:
    """The range of every trait a person of ``spec`` can be drawn with (any skill in [0, 1]).

    Mirrors :func:`~mpc_koopman.pilots.population.make_population`'s draw: the line from
    novice to skilled, jittered by normal draws truncated at :data:`JITTER_Z` standard
    deviations, then clipped as ``[jitter]`` says.

    Returns
    -------
    dict
        ``{trait: (low, high, keys)}`` for ``delay_s`` (wall-clock seconds) and the other
        :class:`~mpc_koopman.pilots.Traits` fields but ``delay`` and ``dead_zone``; ``keys``
        names the file's keys that set the range (for messages).
    """
    j = spec.jitter
    out: dict[str, tuple[float, float, str]] = {}

    def ends(key: str) -> tuple[float, float]:
        return min(spec.novice[key], spec.skilled[key]), max(spec.novice[key], spec.skilled[key])

    def clip(value: float, bounds: tuple[float, float]) -> float:
        return min(max(value, bounds[0]), bounds[1])

    def where(key: str, *jitter_keys: str) -> str:
        return f"[novice]/[skilled] {key} with [jitter] {', '.join(jitter_keys)}"

    for key, sigma in (("noise", "log_sigma"), ("sticky", "log_sigma"),
                       ("burst_rate", "log_sigma"), ("burst_length", "log_sigma"),
                       ("gain", "gain_log_sigma"), ("learning_trials", "log_sigma"),
                       ("plateau", "log_sigma"), ("corrupt", "log_sigma")):
        factor = math.exp(JITTER_Z * j[sigma])  # finite: the sigmas are <= MAX_LOG_SIGMA
        lo, hi = ends(key)
        out[key] = (lo / factor, hi * factor, where(key, sigma))
    lo, hi, _ = out["sticky"]
    out["sticky"] = (min(lo, j["sticky_max"]), min(hi, j["sticky_max"]),
                     where("sticky", "log_sigma", "sticky_max"))
    lo, hi, keys = out["burst_length"]
    out["burst_length"] = (max(lo, 1.0), max(hi, 1.0), keys)
    lo, hi, _ = out["plateau"]
    out["plateau"] = (clip(lo, j["plateau_range"]), clip(hi, j["plateau_range"]),
                      where("plateau", "log_sigma", "plateau_range"))
    lo, hi, keys = out["corrupt"]
    out["corrupt"] = (min(lo, 1.0), min(hi, 1.0), keys)
    for key, sd, bounds in (("delay_s", "delay_sd_s", "delay_range_s"),
                            ("saturation", "saturation_sd", "saturation_range")):
        lo, hi = ends(key)
        spread = JITTER_Z * j[sd]
        out[key] = (clip(lo - spread, j[bounds]), clip(hi + spread, j[bounds]),
                    where(key, sd, bounds))
    return out


def _traits_table(table: dict[str, Any], where: str) -> dict[str, float]:
    _no_unknown(table, RANGE_KEYS, f"[{where}] trait")
    out = dict(_IDEAL)
    for key, value in table.items():
        out[key] = float(check_scalar(value, f"[{where}] {key}"))
    return out


def _person(values: dict[str, Any], dead_zone: float, where: str) -> None:
    """Refuse trait values no person can have (Traits' own checks, the delay's bounds)."""
    check_scalar(values["delay_s"], f"[{where}] delay_s", low=0.0, high=MAX_DELAY_S)
    try:
        Traits(dead_zone=dead_zone, **{k: v for k, v in values.items() if k != "delay_s"})
    except ArgumentError as exc:
        raise ArgumentError(f"[{where}]: {exc}") from None


def _range(value: object, key: str) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            or not value[0] <= value[1]):
        raise ArgumentError(f"[jitter] {key} must be [low, high] with low <= high, got {value!r}")
    return float(value[0]), float(value[1])


def _no_unknown(table: Iterable[str], known: Iterable[str], what: str) -> None:
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ArgumentError(f"unknown {what}(s) {unknown}; known: {sorted(known)}")
