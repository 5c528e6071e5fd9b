"""Demonstrations by a task's heuristic pilot, and the model EDMD learns from them.

Used wherever a learned model of a scenario is needed without a study: the participant
program's default model, the solver comparison's lander problem, the study benchmark.
"""

from __future__ import annotations

import numpy as np

from mpc_koopman.core.task import Task
from mpc_koopman.models.basis import Basis
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.pilots import Pilot, Traits
from mpc_koopman.rollout import fly

__all__ = ["pilot_demonstrations", "pilot_model"]


def pilot_demonstrations(
    task: Task, n_episodes: int = 10, seed: int = 0, noise: float = 0.1
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Episodes ``[(X, U), ...]`` of the task's heuristic pilot with a little input noise.

    The noise (standard deviation ``noise`` per input) keeps the inputs varied enough for the
    least-squares fit to identify every input's effect.
    """
    env = task.make_env()
    pilot = Pilot(task.pilot, Traits(noise=noise), id="demo")
    episodes: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(n_episodes):
        out = fly(env, pilot, None, seed=seed + k, practice=0, max_steps=10_000)
        episodes.append((out["X"], out["U_applied"]))
    env.close()
    return episodes


def pilot_model(
    task: Task, basis: Basis | str = "linear", n_episodes: int = 10, seed: int = 0
) -> LinearModel:
    """A LinearModel learned by EDMD from :func:`pilot_demonstrations`, linearised at the
    task's goal with the demonstrations' mean input."""
    return fit_model(pilot_demonstrations(task, n_episodes, seed), "joint", basis=basis,
                     task=task)
