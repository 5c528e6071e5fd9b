"""Which base-pilot family a study flies, and its base policy on the study's task.

The family is the study's ``pilot`` option when given, else the one the population file
names (``pilot = "..."``), else :data:`~mpc_koopman.pilots.families.DEFAULT` (the scenario's
heuristic pilot, the task as it is). A family that learns from demonstrations gets episodes
of the scenario's heuristic pilot (:func:`~mpc_koopman.rollout.demonstrations.
pilot_demonstrations`, seeds 0, 1, ...: the same for every study, so the same "person"); the
clone gets its ``source`` family's flights, or the episodes of its ``demos`` file
(:func:`~mpc_koopman.study.demos.read_demos`). The base policy is made once per process and
family.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from mpc_koopman.core.task import Task
from mpc_koopman.pilots import families, population_spec
from mpc_koopman.rollout.demonstrations import pilot_demonstrations

__all__ = ["pilot_family", "pilot_task"]

_POLICIES: dict[tuple[Any, ...], Any] = {}


def pilot_family(pilot: str, population: str) -> families.PilotFamily:
    """The family of a study's ``pilot`` option (``""``: the population's, else the
    default)."""
    return families.get(pilot or population_spec(population).pilot or families.DEFAULT)


def pilot_task(task: Task, pilot: str, population: str) -> Task:
    """``task`` with its ``pilot`` the family's base policy (``task`` itself for the
    scenario's heuristic pilot)."""
    family = pilot_family(pilot, population)
    if isinstance(family, families.Heuristic):
        return task
    family.check_task(task)
    key = (family.spec, task.name, task.x_goal.tobytes(), task.dt)
    if key not in _POLICIES:
        _POLICIES[key] = family.policy(task, _demonstrations(task, family))
    return dataclasses.replace(task, pilot=_POLICIES[key])


def _demonstrations(task: Task, family: families.PilotFamily) -> list[Any] | None:
    """The episodes ``family`` learns from (None: it learns from none)."""
    if not family.demonstrations:
        return None
    if getattr(family, "demos", ""):
        from mpc_koopman.study.demos import read_demos

        return list(read_demos(family.demos, task))  # type: ignore[attr-defined]
    source = getattr(family, "source", families.DEFAULT)
    flown = pilot_task(task, source, "") if source != families.DEFAULT else task
    return pilot_demonstrations(flown, family.demonstrations, 0)
