"""Pilot populations as data: the trait ranges a population is drawn from, read from TOML.

A population file (the package's are in ``populations/``, one per population; a user's own
file works the same way) holds::

    name = "delay"                    # optional; default: the file's stem
    description = "..."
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
file and the key.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.pilots.traits import Traits

__all__ = ["PopulationSpec", "population_spec", "population_names", "RANGE_KEYS", "JITTER"]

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
    """

    name: str
    description: str
    novice: dict[str, float]
    skilled: dict[str, float]
    expert: dict[str, float]
    dead_zone: float = 0.05
    jitter: dict[str, Any] = field(default_factory=lambda: dict(JITTER))
    source: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (without ``source``: two files saying the same are the same)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"}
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
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ArgumentError(f"{path}: not a readable TOML file: {exc}") from exc
    try:
        return _spec(data, path)
    except ArgumentError as exc:
        raise ArgumentError(f"{path}: {exc}") from None


def _spec(data: dict[str, Any], path: Path) -> PopulationSpec:
    known = {"name", "description", "dead_zone", "novice", "skilled", "expert", "jitter"}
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
        jitter[key] = _range(value, key) if isinstance(JITTER[key], tuple) else float(
            check_scalar(value, key, low=0.0))
    name, description = data.get("name", path.stem), data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ArgumentError(f"{key} must be a string, got {value!r}")
    dead_zone = float(check_scalar(data.get("dead_zone", 0.05), "dead_zone", low=0.0, high=1.0,
                                   ))
    spec = PopulationSpec(name, description, dead_zone=dead_zone, jitter=jitter,
                          source=str(path), **tables)
    for key in ("novice", "skilled", "expert"):  # every end of the line a valid person
        _person(getattr(spec, key), dead_zone, key)
    return spec


def _traits_table(table: dict[str, Any], where: str) -> dict[str, float]:
    _no_unknown(table, RANGE_KEYS, f"[{where}] trait")
    out = dict(_IDEAL)
    for key, value in table.items():
        out[key] = float(check_scalar(value, f"[{where}] {key}"))
    return out


def _person(values: dict[str, Any], dead_zone: float, where: str) -> None:
    """Refuse trait values no person can have (Traits' own checks, the delay's sign)."""
    check_scalar(values["delay_s"], f"[{where}] delay_s", low=0.0)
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
