"""A model that works on a fresh machine: learned from the task's heuristic pilot, cached.

The pilot flies a few seeded episodes with a little input noise (so the data excite every
input), EDMD (linear basis) learns the joint model, and it is linearised at the goal with the
data's mean input, as the study linearises a participant's model. The result is cached under
``$MPC_KOOPMAN_CACHE`` (default ``$XDG_CACHE_HOME/mpc-koopman`` or ``~/.cache/mpc-koopman``),
named by a digest of the recipe, so a second run loads it.
"""

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from ..edmd import EDMD
from ..errors import ModelFileError
from ..linear_model import LinearModel

__all__ = ["cache_dir", "pilot_episodes", "pilot_model"]

#: Bump when the recipe changes, so old cache files are not reused.
RECIPE = 1


def cache_dir():
    """The model cache folder (not created)."""
    if os.environ.get("MPC_KOOPMAN_CACHE"):
        return Path(os.environ["MPC_KOOPMAN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mpc-koopman"


def pilot_episodes(task, episodes, seed, noise):
    """Episodes (X (T+1, nx), U (T, nu)) of ``task.pilot`` with Gaussian input noise ``noise``
    (clipped to the input bounds), the environment reset with seeds ``seed, seed + 1, ...``."""
    env = task.make_env()
    rng = np.random.default_rng(seed)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        X, U = [obs], []
        done = False
        while not done:
            u = np.clip(
                task.pilot(obs) + noise * rng.standard_normal(task.nu), task.u_min, task.u_max
            )
            obs, _, terminated, truncated, _ = env.step(u)
            X.append(obs)
            U.append(u)
            done = terminated or truncated
        out.append((np.array(X), np.array(U)))
    env.close()
    return out


def pilot_model(task, episodes=10, seed=0, noise=0.1, cache=True):
    """The pilot's linear model of ``task`` (a :class:`LinearModel`), fitted or from the cache.

    Parameters
    ----------
    task : Task
    episodes : int
        Demonstrations flown.
    seed : int
        Seed of the first episode and of the noise.
    noise : float
        Standard deviation of the input noise.
    cache : bool
        Read and write the cache.
    """
    recipe = {
        "recipe": RECIPE,
        "task": task.name,
        "goal": [float(g) for g in task.x_goal],
        "episodes": episodes,
        "seed": seed,
        "noise": noise,
    }
    digest = hashlib.sha256(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:16]
    path = cache_dir() / f"pilot-{task.name}-{digest}.npz"
    if cache and path.exists():
        try:
            return LinearModel.load(path)
        except ModelFileError:
            pass  # damaged: fit it again
    data = pilot_episodes(task, episodes, seed, noise)
    km = EDMD("linear", dt=task.dt).fit(data)
    model = km.linearize(np.asarray(task.x_goal, dtype=float), km.z_mean[km.nx :])
    model.extra = {"source": "heuristic pilot", **recipe}
    if cache:
        model.save(path)
    return model
