"""Why the half-plane gate does not help on the Box2D lander (docs/any-system.md): the
numbers of that section, regenerated.

    python examples/any_system/diagnose_lander.py DEMOS [--starts N] [--task FILE]
    python examples/any_system/diagnose_lander.py --blocks STUDY [STUDY ...]

``DEMOS`` is the folder ``make_demos.py`` wrote. Three tables:

1. **Which input the gate hurts.** The pilot cloned from the lander's demonstrations and the
   LQR of their model (as ``evaluate.py``), flown from ``N`` new starts (seeds 10000, ...):
   the clone alone, the LQR alone, and the half-plane rule (the user's value where its sign
   is u*'s, else 0) on the main engine only, on the side engines only, and on both.
2. **The model straddles flight and ground contact.** The demonstrations' linear model
   (EDMD on [1, x, u], linearised at the goal on the pad) fitted on every step, and on the
   steps before each episode's first leg contact only: the change of the vertical speed per
   step it predicts in free fall and at full main thrust (at y = 0.8, vy = -0.3), against the
   environment's own, its steady input at the goal, and its LQR alone and through the
   half-plane gate from the same starts.
3. With ``--blocks``: from studies' trial files (``mpc-koopman study ... --out STUDY``), per
   shared paradigm, how often u* fires the main engine, how often the gate blocked the user's
   main engine and side engines, and how often a blocked side firing met u* firing the other
   side; per study, how many of its models hold the goal with the main engine on; per
   paradigm, the crashes, their touchdown speed (the lowest vertical speed of the
   last four states) and how many tipped over.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

import scenarios
from mpc_koopman import make_controller
from mpc_koopman.models.fit import fit_model, linearized
from mpc_koopman.study.demos import demo_task
from scenarios.gym.task import make_task

ENV_ID = "LunarLanderContinuous-v3"


def fly(task, controller, gated, starts):
    """Successes from ``starts``: the clone's input with the half-plane rule on the inputs
    ``gated`` (indices; None: the controller alone)."""
    env = task.make_env()
    wins = 0
    for seed in starts:
        x, info = env.reset(seed=int(seed))
        while info["outcome"] is None:
            u_opt = controller.control(x, task.x_goal)
            if gated is None:
                u = u_opt
            else:
                u = np.clip(task.pilot(x), task.u_min, task.u_max)
                for i in gated:
                    if np.sign(u[i]) != np.sign(u_opt[i]):
                        u[i] = 0.0
            x, _, _, _, info = env.step(u)
        wins += info["outcome"] == "success"
    env.close()
    return wins


def true_dvy(u_main: float) -> float:
    """The environment's change of the (normalised) vertical speed in one step of main power
    ``u_main``, after 20 steps of free fall from the start of seed 1."""
    import gymnasium

    env = gymnasium.make(f"{ENV_ID}")
    env.reset(seed=1)
    for _ in range(20):
        obs, *_ = env.step(np.array([-1.0, 0.0], np.float32))
    after, *_ = env.step(np.array([u_main, 0.0], np.float32))
    env.close()
    return float(after[3] - obs[3])


def demonstrations(demos: Path, task_file: Path | None):
    """The task with the cloned pilot, its episodes, and the episodes cut at their first leg
    contact (read from the raw observations' contact flags)."""
    import minari

    folder = demos / "mpc-koopman" / "lunarlander-noisy-v0"
    task, episodes = demo_task(make_task(ENV_ID, task_file=task_file), folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = [np.asarray(e.observations)
               for e in minari.MinariDataset(str(folder / "data")).iterate_episodes()]
    flight = []
    for (X, U), obs in zip(episodes, raw, strict=True):
        contact = obs[:, 6:8].max(axis=1) > 0
        k = int(np.argmax(contact)) if contact.any() else len(U)
        if k >= 2:
            flight.append((X[: k + 1], U[:k]))
    return task, episodes, flight


def diagnose(demos: Path, starts: np.ndarray, task_file: Path | None) -> None:
    """Print tables 1 and 2."""
    task, episodes, flight = demonstrations(demos, task_file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = {name: linearized(fit_model(eps, "ltv", basis="linear", task=task),
                                   task.x_goal)
                  for name, eps in (("every step", episodes), ("before contact", flight))}
    lqr = make_controller(models["every step"], task, "lqr")
    print(f"| {len(starts)} new starts | successes |\n|---|---|")
    rows = (("clone alone", ()), ("LQR alone", None), ("half-plane on the main engine", (0,)),
            ("half-plane on the side engines", (1,)), ("half-plane on both", (0, 1)))
    for label, gated in rows:
        print(f"| {label} | {fly(task, lqr, gated, starts)} |", flush=True)
    to_state = task.extra["observation_to_state"]  # (the task file's units)
    x = to_state(np.array([[0.0, 0.8, 0.0, -0.3, 0.0, 0.0, 0.0, 0.0]]))[0]
    scale = float(to_state(np.eye(8)[3:4])[0, 3])  # state vy per observed vy
    print("\n| model (steps) | dvy/step, main off | dvy/step, full main | u_ss at the goal | "
          "LQR alone | half-plane |\n|---|---|---|---|---|---|")
    print(f"| the environment | {true_dvy(-1.0) * scale:.4f} | {true_dvy(1.0) * scale:.4f} | "
          "- | - | - |")
    for name, model in models.items():
        eps = episodes if name == "every step" else flight
        dv = [float((model.A @ x + model.B @ np.array([u, 0.0]) + model.c)[3] - x[3])
              for u in (-1.0, 1.0)]
        ctl = make_controller(model, task, "lqr")
        steps = sum(len(U) for _, U in eps)
        print(f"| {name} ({steps}) | {dv[0]:.4f} | {dv[1]:.4f} | "
              f"{np.round(model.steady_input(task.x_goal), 2).tolist()} | "
              f"{fly(task, ctl, None, starts)} | {fly(task, ctl, (0, 1), starts)} |", flush=True)


def _study_task(study: Path):
    """The task a study flew (its study.json's scenario and task file)."""
    config = json.loads((study / "study.json").read_text())["config"]
    task_file = config.get("task_file")
    return scenarios.get(config["scenario"], **({"task_file": task_file} if task_file else {}))


def blocks(studies: list[Path]) -> None:
    """Print table 3."""
    from mpc_koopman.rollout import TrialRecord

    print("| study | paradigm | steps | u*'s main on | user's main on: blocked | user's side "
          "firings: blocked | of those, u* firing the other side |\n|---|---|---|---|---|---|---|")
    for study in studies:
        for paradigm in ("individual", "general", "expert"):
            n = opt_on = main_on = main_blocked = side = side_blocked = opposite = 0
            for f in sorted((study / "trials").rglob(f"*-{paradigm}-*.npz")):
                rec = TrialRecord.load(f)
                user, opt, applied = rec.U_user, rec.U_opt, rec.U_applied
                fire = np.abs(user[:, 1]) > 0.5
                cut = fire & (np.abs(applied[:, 1]) <= 0.5)
                n += len(user)
                opt_on += int((opt[:, 0] > 0).sum())
                main_on += int((user[:, 0] > 0).sum())
                main_blocked += int(((user[:, 0] > 0) & (applied[:, 0] <= 0)).sum())
                side += int(fire.sum())
                side_blocked += int(cut.sum())
                opposite += int((cut & (np.abs(opt[:, 1]) > 0.5)).sum())
            if n:
                print(f"| {study.name} | {paradigm} | {n} | {opt_on / n:.2f} "
                      f"| {main_blocked / max(main_on, 1):.2f} "
                      f"| {side_blocked / max(side, 1):.2f} "
                      f"| {opposite / max(side_blocked, 1):.2f} |")

    from mpc_koopman.models.linear import LinearModel

    print("\n| study | models | main engine's steady input at the goal: on (> 0) | range |"
          "\n|---|---|---|---|")
    for study in studies:
        task = _study_task(study)
        u_ss = [LinearModel.load(f).steady_input(task.x_goal)[0]
                for f in sorted((study / "models").glob("*.npz"))]
        if u_ss:
            print(f"| {study.name} | {len(u_ss)} | {sum(u > 0 for u in u_ss)} "
                  f"| {min(u_ss):.2f} to {max(u_ss):.2f} |")
    print("\n| study | paradigm | crashes | touchdown vy, median (state units) | tipped "
          "(|angle| > 0.4 rad at the end) |\n|---|---|---|---|---|")
    for study in studies:
        names = _study_task(study).state_names
        i_vy, i_angle = names.index("vy"), names.index("angle" if "angle" in names else "theta")
        for paradigm in ("user", "individual", "general", "expert"):
            files = sorted((study / "trials").rglob(f"paradigm-{paradigm}-*.npz"))
            crashes = [r for r in map(TrialRecord.load, files) if r.outcome == "crash"]
            if crashes:
                vy = np.median([r.X[-4:, i_vy].min() for r in crashes])
                tipped = np.mean([abs(r.X[-1, i_angle]) > 0.4 for r in crashes])
                print(f"| {study.name} | {paradigm} | {len(crashes)}/{len(files)} | {vy:.2f} "
                      f"| {tipped:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("demos", type=Path, nargs="?")
    parser.add_argument("--starts", type=int, default=40)
    parser.add_argument("--task", type=Path, help="the lander's task file (default: shipped)")
    parser.add_argument("--blocks", type=Path, nargs="+", metavar="STUDY")
    args = parser.parse_args()
    if args.blocks:
        blocks(args.blocks)
    if args.demos is not None:
        diagnose(args.demos, np.arange(10000, 10000 + args.starts), args.task)


if __name__ == "__main__":
    main()
