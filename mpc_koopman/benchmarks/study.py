"""``mpc-koopman bench study``: the study loop's cost per simulated step against the raw
physics step, measured in the same process, and the wall time of a paper-sized study.

Loops timed (steps per second, reported as the ratio raw / loop = the loop's cost in raw
physics steps):

* ``raw``: ``env.step`` with a fixed hover input (the baseline);
* ``user``: synthetic pilots flying alone (User Control, training, observation);
* ``lqr``: the pilots under shared control with the clipped LQR and the half-plane gate;
* ``mpc``: the same with the MPC (DAQP back end, horizon 30).

The pilots loops fly a paradigm block of each of 16 participants (10 trials each, as in the
paper) the way a study flies them: in lockstep (:class:`~mpc_koopman.study.fleet.Fleet`).
"""

import tempfile
import time

import numpy as np

from ..demonstrations import pilot_model
from ..pilots import make_population
from ..study import StudyConfig, run_study
from ..study.fleet import Fleet, Flight
from ..study.trial import shared_control


def _raw_rate(env, n):
    env.reset(seed=1)
    a = np.array([0.57, 0.0])
    t0 = time.perf_counter()
    for _ in range(n):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def _loop_rate(task, people, shared, n_steps):
    """Steps per second of blocks of 10 trials of each of ``people`` (a Population's
    participants) under ``shared`` (a SharedController factory, or None), until n_steps."""

    def block(p, b):
        ctrl = None if shared is None else shared()
        flights = [
            Flight(p.traits.at_trial(20 + k), seed=1000 * b + 10 * int(p.id[1:]) + k, shared=ctrl)
            for k in range(10)
        ]
        results = yield flights
        return sum(len(r["U_applied"]) for r in results)

    fleet = Fleet(task.pilot, task.make_env, 1000)
    steps, b = 0, 0
    t0 = time.perf_counter()
    while steps < n_steps:
        steps += sum(fleet.run([block(p, b) for p in people]))
        b += 1
    return steps / (time.perf_counter() - t0)


def run(args):
    task = args.task
    n = 5_000 if args.quick else 30_000
    env = task.make_env()
    people = make_population(0).individuals
    model = pilot_model(task)
    rates = {"raw": np.median([_raw_rate(env, n) for _ in range(3)])}
    rates["user"] = _loop_rate(task, people, None, n)
    for name in ("lqr", "mpc"):
        config = StudyConfig(controller=name, solver="daqp")
        rates[name] = _loop_rate(
            task, people, lambda c=config: shared_control(model, task, c)[0], n
        )
    print(f"study loop, steps per second ({n:,} steps each, same process)")
    print(f"{'loop':6s} {'steps/s':>10s} {'x raw step':>11s}")
    for k, v in rates.items():
        print(f"{k:6s} {v:10.0f} {rates['raw'] / v:11.2f}")
    result = {
        "steps_per_s": rates,
        "cost_in_raw_steps": {k: rates["raw"] / v for k, v in rates.items()},
    }
    sizes = [(4, 3)] if args.quick else [(16, 10)]
    for participants, trials in sizes:
        for controller in ("lqr", "mpc"):
            with tempfile.TemporaryDirectory() as out:
                cfg = StudyConfig(
                    participants=participants, trials=trials, observed=trials, controller=controller
                )
                t0 = time.perf_counter()
                run_study(cfg, task, out, progress=False)
                wall = time.perf_counter() - t0
            key = f"study_{participants}x{trials}_{controller}_s"
            result[key] = wall
            print(
                f"study of {participants} participants x {trials} trials, {controller}, "
                f"1 process: {wall:.1f} s (trials only, no report)"
            )
    print("target: lqr <= 2x the raw step")
    return result
