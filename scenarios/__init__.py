"""The systems the toolkit flies, by name: one entry of :data:`REGISTRY` per scenario.

>>> import scenarios
>>> scenarios.names()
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
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from mpc_koopman.core.errors import UnknownNameError
from mpc_koopman.core.task import Task

__all__ = ["REGISTRY", "Scenario", "entry", "get", "names"]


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
    """

    package: str
    summary: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def bench(self) -> str:
        """The module of its simulator benchmark (``mpc-koopman bench sim``)."""
        return f"{self.package}.bench"

    def make_task(self, **kwargs: Any) -> Task:
        """The variant's :class:`~mpc_koopman.core.task.Task`; ``kwargs`` override its own
        ``make_task`` arguments (a ``goal``, say)."""
        task: Task = importlib.import_module(self.package).make_task(**{**self.kwargs, **kwargs})
        return task


#: name -> scenario; the name is ``Task.name`` and what ``--scenario`` takes.
REGISTRY: dict[str, Scenario] = {
    "lunar_lander": Scenario("scenarios.lunar_lander", "the seed paper's lunar lander on pymunk"),
    "cartpole": Scenario("scenarios.cartpole", "cart-pole: balance and move to the goal",
                         {"kind": "balance"}),
    "cartpole_swingup": Scenario("scenarios.cartpole", "cart-pole: swing up from hanging",
                                 {"kind": "swing-up"}),
}


def names() -> list[str]:
    """The registered scenario names, sorted."""
    return sorted(REGISTRY)


def entry(name: str) -> Scenario:
    """The :class:`Scenario` registered as ``name``.

    Raises
    ------
    UnknownNameError
        ``name`` is not one of :func:`names` (the message lists them).
    """
    if not isinstance(name, str) or name not in REGISTRY:
        shown = repr(name) if isinstance(name, str) else type(name).__name__
        raise UnknownNameError(f"unknown scenario {shown[:60]}; available: {', '.join(names())}")
    return REGISTRY[name]


def get(name: str, **kwargs: Any) -> Task:
    """The :class:`~mpc_koopman.core.task.Task` of scenario ``name`` (``kwargs``: its
    ``make_task``'s, over the variant's own).

    Raises
    ------
    UnknownNameError
        ``name`` is not one of :func:`names`.
    """
    return entry(name).make_task(**kwargs)
