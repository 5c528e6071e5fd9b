"""The systems the toolkit flies, by name: one entry of :data:`REGISTRY` per scenario.

>>> import scenarios
>>> [n for n in scenarios.names() if n in scenarios.REGISTRY]   # (+ installed packages')
['cartpole', 'cartpole_swingup', 'lunar_lander']
>>> task = scenarios.get("cartpole_swingup")      # a Task (mpc_koopman.core.task)
>>> task.name
'cartpole_swingup'

A scenario is a package ``scenarios/<package>/`` whose ``make_task(**kwargs)`` returns its
:class:`~mpc_koopman.core.task.Task` (and, for ``mpc-koopman bench sim``, a ``bench``
module with ``run(args)``); its environments derive from :class:`scenarios.base.EpisodeEnv`
and its renderer from :class:`scenarios.render.Renderer`. A variant of a system (another
task on the same environment, as the cart-pole's swing-up) is another entry on the same
package with other ``make_task`` arguments, not another package. Adding a scenario: its
package, and one line in :data:`REGISTRY`. The packages are imported only when a task is
made, so listing the names imports no physics.

Three more ways to name a system, none of them a package in here (docs/any-system.md):

- ``gym:ID``: any registered Gymnasium environment with a Box action space, on a task file
  (:mod:`scenarios.gym`; ``get("gym:Pendulum-v1", task_file="task.toml")``);
- ``module:factory``: the user's callable that returns a ``gymnasium.Env`` (with a task file)
  or a ready ``Task``;
- an installed package's entry point in the group ``mpc_koopman.scenarios`` (the
  convention of Gymnasium's and pytest's plugins): its name is listed by :func:`names` and
  its value is a module with ``make_task`` (``"pkg.mod"``) or a callable returning the
  ``Task`` (``"pkg.mod:make_task"``).
"""

from __future__ import annotations

import importlib
import importlib.metadata
from dataclasses import dataclass, field
from typing import Any

from mpc_koopman.core.errors import UnknownNameError
from mpc_koopman.core.task import Task

__all__ = ["ENTRY_POINTS", "REGISTRY", "Scenario", "adapter", "entry", "get", "names"]

#: The entry-point group of third-party scenarios.
ENTRY_POINTS = "mpc_koopman.scenarios"


@dataclass(frozen=True)
class Scenario:
    """A registered scenario: the package that builds its task, and the arguments that make
    this variant of it.

    Attributes
    ----------
    package : str
        The package (``"scenarios.cartpole"``) whose ``make_task`` builds the task.
    summary : str
        One line for listings.
    kwargs : dict
        ``make_task``'s arguments for this variant (``{"kind": "swing-up"}``).
    attribute : str
        The callable of ``package`` that builds the task (an entry point may name another).
    """

    package: str
    summary: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    attribute: str = "make_task"

    @property
    def bench(self) -> str:
        """The module of its simulator benchmark (``mpc-koopman bench sim``)."""
        return f"{self.package}.bench"

    def make_task(self, **kwargs: Any) -> Task:
        """The variant's :class:`~mpc_koopman.core.task.Task`; ``kwargs`` override its own
        ``make_task`` arguments (a ``goal``, say)."""
        make = getattr(importlib.import_module(self.package), self.attribute)
        task: Task = make(**{**self.kwargs, **kwargs})
        return task


#: name -> scenario; the name is ``Task.name`` and what ``--scenario`` takes.
REGISTRY: dict[str, Scenario] = {
    "lunar_lander": Scenario("scenarios.lunar_lander", "the seed paper's lunar lander on pymunk"),
    "cartpole": Scenario("scenarios.cartpole", "cart-pole: balance and move to the goal",
                         {"kind": "balance"}),
    "cartpole_swingup": Scenario("scenarios.cartpole", "cart-pole: swing up from hanging",
                                 {"kind": "swing-up"}),
}


def _plugins() -> dict[str, importlib.metadata.EntryPoint]:
    """The installed packages' scenarios (group :data:`ENTRY_POINTS`) not shadowing a
    built-in name, by name."""
    found = importlib.metadata.entry_points(group=ENTRY_POINTS)
    return {ep.name: ep for ep in found if ep.name not in REGISTRY}


def names() -> list[str]:
    """The registered scenario names and the installed packages' (entry points), sorted;
    ``gym:ID`` and ``module:factory`` are not listed (any ID or factory works)."""
    return sorted({*REGISTRY, *_plugins()})


def adapter(name: str) -> bool:
    """Whether ``name`` is a ``gym:ID`` or ``module:factory`` scenario (one that takes a task
    file), not a registered or installed one."""
    return isinstance(name, str) and ":" in name and name not in REGISTRY \
        and name not in _plugins()


def entry(name: str) -> Scenario:
    """The :class:`Scenario` named ``name``: registered, installed (an entry point),
    ``gym:ID`` or ``module:factory``.

    Raises
    ------
    UnknownNameError
        ``name`` is none of these (the message lists the names).
    """
    if isinstance(name, str) and name in REGISTRY:
        return REGISTRY[name]
    plugin = _plugins().get(name) if isinstance(name, str) else None
    if plugin is not None:
        module, _, attribute = plugin.value.partition(":")
        summary = f"from the installed package {plugin.dist.name if plugin.dist else '?'}"
        return Scenario(module.strip(), summary, {}, attribute.strip() or "make_task")
    if isinstance(name, str) and name.startswith("gym:") and len(name) > 4:
        return Scenario("scenarios.gym", f"the Gymnasium environment {name[4:]}",
                        {"env_id": name[4:]})
    if adapter(name):
        module, _, attribute = name.partition(":")
        if module and attribute and all(p.isidentifier() for p in
                                        module.split(".") + attribute.split(".")):
            return Scenario("scenarios.gym", f"the environment {name} makes", {"factory": name})
    shown = repr(name) if isinstance(name, str) else type(name).__name__
    raise UnknownNameError(f"unknown scenario {shown[:60]}; available: {', '.join(names())}, "
                           "gym:ID (a Gymnasium environment) or module:factory")


def get(name: str, **kwargs: Any) -> Task:
    """The :class:`~mpc_koopman.core.task.Task` of scenario ``name`` (``kwargs``: its
    ``make_task``'s, over the variant's own; ``task_file=`` for ``gym:ID`` and
    ``module:factory``).

    Raises
    ------
    UnknownNameError
        ``name`` is not a scenario (:func:`entry`).
    """
    return entry(name).make_task(**kwargs)
