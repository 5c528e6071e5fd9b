"""Demonstrations of three Gymnasium environments by noisy controllers, saved as local Minari
datasets (docs/any-system.md).

    python examples/any_system/make_demos.py OUT [--episodes N] [--seed S]

writes ``OUT/mpc-koopman/<name>-noisy-v0`` for Pendulum-v1, MountainCarContinuous-v0 and
LunarLanderContinuous-v3, each with Minari's DataCollector (``pip install
"minari[hdf5,create]"``). The controllers stand for a user's own: an energy-pumping swing-up
with a PD catch (pendulum), a push along the velocity (mountain car) and Gymnasium's own
heuristic (lander), each with Gaussian input noise, clipped to the action box. Nothing is
downloaded.
"""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np


def pendulum(obs: np.ndarray) -> np.ndarray:
    """Swing up by pumping energy, catch with a PD law within ~25 degrees of upright."""
    cos, sin, omega = obs
    theta = np.arctan2(sin, cos)
    if cos > 0.9:
        return np.array([-10.0 * theta - 2.0 * omega])
    energy = omega**2 / 6.0 + 5.0 * cos           # (m l^2 / 3) omega^2 / 2 + m g l / 2 cos
    return np.array([2.0 * np.sign((5.0 - energy) * omega + 1e-9)])


def mountain_car(obs: np.ndarray) -> np.ndarray:
    """Push along the velocity (pumping), forward when at rest."""
    return np.array([1.0 if obs[1] >= 0 else -1.0])


def lunar_lander(obs: np.ndarray) -> np.ndarray:
    """Gymnasium's own heuristic of the continuous lander."""
    from types import SimpleNamespace

    from gymnasium.envs.box2d.lunar_lander import heuristic

    return np.asarray(heuristic(SimpleNamespace(unwrapped=SimpleNamespace(continuous=True)),
                                obs), dtype=float)


#: name -> (Gymnasium ID, controller, input noise sd)
SYSTEMS = {
    "pendulum": ("Pendulum-v1", pendulum, 0.4),
    "mountaincar": ("MountainCarContinuous-v0", mountain_car, 0.3),
    "lunarlander": ("LunarLanderContinuous-v3", lunar_lander, 0.2),
}


def record(out: Path, name: str, episodes: int, seed: int) -> Path:
    """Fly ``episodes`` episodes of system ``name`` and save them as a Minari dataset under
    ``out``; returns the dataset's folder."""
    from minari import DataCollector

    env_id, controller, noise = SYSTEMS[name]
    os.environ["MINARI_DATASETS_PATH"] = str(out)
    rng = np.random.default_rng(seed)
    env = DataCollector(gym.make(env_id))
    low, high = env.action_space.low, env.action_space.high
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done = False
        while not done:
            u = controller(obs) + rng.normal(0.0, noise, size=low.shape)
            obs, _, terminated, truncated, _ = env.step(np.clip(u, low, high).astype(np.float32))
            done = terminated or truncated
    dataset_id = f"mpc-koopman/{name}-noisy-v0"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env.create_dataset(dataset_id, algorithm_name=f"noisy {controller.__name__}",
                           author="mpc-koopman", author_email="none@example.org",
                           code_permalink="examples/any_system/make_demos.py",
                           description=f"{env_id} by a noisy controller (sd {noise})")
    env.close()
    return out / "mpc-koopman" / f"{name}-noisy-v0"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="folder of the datasets")
    parser.add_argument("--episodes", type=int, default=30, help="episodes per system")
    parser.add_argument("--seed", type=int, default=1000, help="first episode's seed")
    parser.add_argument("--only", choices=sorted(SYSTEMS), action="append")
    args = parser.parse_args()
    for name in args.only or SYSTEMS:
        path = record(args.out, name, args.episodes, args.seed)
        print(f"{name}: {path}")


if __name__ == "__main__":
    main()
