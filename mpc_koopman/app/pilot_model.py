"""A model that works on a fresh machine: the task's heuristic pilot's, cached on disk.

:func:`mpc_koopman.demonstrations.pilot_model` learns it (EDMD, linearised at the goal); this
module keeps it under ``$MPC_KOOPMAN_CACHE`` (default ``$XDG_CACHE_HOME/mpc-koopman`` or
``~/.cache/mpc-koopman``), named by a digest of the recipe, so a second run loads it.
"""

import hashlib
import json
import os
from pathlib import Path

from ..demonstrations import pilot_model as learn_pilot_model
from ..errors import ModelFileError
from ..linear_model import LinearModel

__all__ = ["cache_dir", "pilot_model"]

#: Bump when the recipe changes, so old cache files are not reused.
RECIPE = 2


def cache_dir():
    """The model cache folder (not created)."""
    if os.environ.get("MPC_KOOPMAN_CACHE"):
        return Path(os.environ["MPC_KOOPMAN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mpc-koopman"


def pilot_model(task, n_episodes=10, seed=0, cache=True):
    """The pilot's :class:`LinearModel` of ``task``, from the cache or learned (and cached).

    Parameters
    ----------
    task : Task
    n_episodes : int
        Demonstrations flown.
    seed : int
        Seed of the first demonstration.
    cache : bool
        Read and write the cache.
    """
    recipe = {
        "recipe": RECIPE,
        "task": task.name,
        "goal": [float(g) for g in task.x_goal],
        "episodes": n_episodes,
        "seed": seed,
    }
    digest = hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:16]
    path = cache_dir() / f"pilot-{task.name}-{digest}.npz"
    if cache and path.exists():
        try:
            return LinearModel.load(path)
        except ModelFileError:
            pass  # damaged: learn it again
    model = learn_pilot_model(task, n_episodes=n_episodes, seed=seed)
    model.extra = {"source": "heuristic pilot", **recipe}
    if cache:
        model.save(path)
    return model
