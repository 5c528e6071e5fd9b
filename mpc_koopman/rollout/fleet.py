"""Fly many trials at once: the study's flying loop, in lockstep over up to ``capacity`` trials.

Every step, the pilots of all trials in flight act in one vectorised call
(:class:`~mpc_koopman.pilots.Squad`); the trials whose controller offers a clipped affine law
(``affine_law(x_ref)``, the LQR) get u* from their laws stacked into one product and one
arbitration per distinct gate (:func:`~mpc_koopman.shared.controller.propose`,
:func:`~mpc_koopman.shared.controller.arbitrate`); then the trials' environments step: each in
turn, or, when the fleet has a vector environment (``make_vector``, the lander's
:class:`~scenarios.lunar_lander.vector.LunarLanderVector`), all in one call. Any other
controller may have memory (the MPC's warm starts): it steps one trial at a time through
:meth:`SharedController.step <mpc_koopman.shared.controller.SharedController.step>`, reset at
the start of each (``controller.reset()``, a :class:`~mpc_koopman.control.protocol.Resettable`);
the other trials of its block get copies with a controller of their own (``controller.spawn()``,
a :class:`~mpc_koopman.control.protocol.Spawnable`), or wait. A trial flies the same whichever
trials share its steps: the arithmetic is elementwise per trial, each trial has its own
generator (seeded from its seed) and its own environment (or sub-environment of the vector)
reset with its seed, and a sub-environment flies as its environment alone. ``docs/rollout.md``
has the measured costs and which back ends reproduce to the bit.

Who decides what to fly is a *program*: a generator that yields a list of :class:`Flight` and
receives, in the same order, their results (:class:`~mpc_koopman.rollout.records.TrialRecord`
when the flight names a file, else :func:`fly`'s arrays); its return value is the program's
result. A training loop that needs each outcome before it goes on yields one flight at a time; a
block of independent trials yields them together.
"""

from __future__ import annotations

import copy
import json
import warnings
from collections import deque
from collections.abc import Callable, Generator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from mpc_koopman.control.lqr import AffineLaw
from mpc_koopman.control.protocol import AffineController, Resettable, Spawnable
from mpc_koopman.core.errors import ArgumentError, ModelFileError
from mpc_koopman.pilots import Squad, Traits
from mpc_koopman.rollout.records import TrialRecord
from mpc_koopman.shared.controller import arbitrate, propose

__all__ = ["Flight", "Fleet", "fly", "is_trial_of", "CAPACITY", "VECTOR_MIN"]

USER, LAW, STEP = 0, 1, 2  # a slot's shared control: none, a stacked affine law, its own step

#: Trials in flight at once at most, by default: more trials share a step's work better, but
#: each has its own environment, which takes memory and time to make (``docs/rollout.md``).
CAPACITY = 128

#: Trials waiting at the start of a run from which the fleet flies them in a vector
#: environment (given ``make_vector``). A vector's step costs a fixed part (its array
#: operations) plus a part per trial in flight, and costs less than an environment each
#: only from a crossover number of trials in flight on (the lander's: ``docs/rollout.md``);
#: a run's last steps fly its longest trials with few others, so a run needs more to gain.
VECTOR_MIN = 64


#: Keys of a record's ``extra`` that the flight itself wrote (what happened, not what was
#: asked for): left out when a file on disk is compared with the trial to fly.
RESULT_KEYS = frozenset({"device_nonfinite_steps", "latency"})


def is_trial_of(rec: TrialRecord, seed: int, meta: Mapping[str, Any]) -> bool:
    """Whether the TrialRecord ``rec`` (read from disk) is the trial with ``seed`` and the
    record fields ``meta`` (participant, paradigm, phase, trial, dt and ``extra``, which in a
    study holds the configuration's digest, the gate, the model's digest): a resume takes a
    file on disk for a trial only if all of it matches."""
    if rec.seed != seed:
        return False
    for key, want in meta.items():
        if key == "extra":
            found = {k: v for k, v in rec.extra.items() if k not in RESULT_KEYS}
            # as it reads back from the file's JSON (tuples become lists)
            if found != json.loads(json.dumps(want)):
                return False
        elif getattr(rec, key) != want:
            return False
    return True


@dataclass(eq=False)
class Flight:
    """One trial to fly.

    Attributes
    ----------
    traits : Traits
        The pilot's effective traits for this trial (:meth:`Traits.at_trial`).
    seed : int
        Resets the environment; ``[seed, 1]`` seeds the pilot's generator.
    shared : SharedController or None
        None flies the user's input unchanged.
    path : path, optional
        The trial's file: an existing valid file is loaded instead of flying, and a flown
        trial is written there (atomically) as soon as it ends.
    meta : dict, optional
        The :class:`TrialRecord` fields besides the arrays, outcome and seed (participant,
        paradigm, phase, trial, dt, extra); required with ``path``.
    """

    traits: Traits
    seed: int
    shared: Any = None
    path: Any = None
    meta: Any = None

    def __post_init__(self):
        if self.path is not None:
            if self.meta is None:
                raise ArgumentError("a Flight with a path needs the record's meta to write it")
            self.path = Path(self.path)

    def load(self) -> TrialRecord | None:
        """The record on disk, or None if there is none, or it is damaged, or it is not this
        trial (another seed, other options: :func:`is_trial_of`); the last two are flown
        again, with a warning."""
        if self.path is None or not self.path.exists():
            return None
        try:
            rec = TrialRecord.load(self.path)
        except ModelFileError as exc:
            warnings.warn(f"flying {self.path} again: {exc}", stacklevel=2)
            return None
        if not is_trial_of(rec, self.seed, self.meta):
            warnings.warn(
                f"flying {self.path} again: the file on disk is another trial (seed "
                f"{rec.seed}, expected {self.seed}) or was flown with other options",
                stacklevel=2,
            )
            return None
        return rec

    def finish(self, arrays: dict[str, Any]) -> Any:
        """The flight's result from its arrays: a saved TrialRecord, or the arrays."""
        if self.meta is None:
            return arrays
        rec = TrialRecord(seed=self.seed, **self.meta, **arrays)
        if self.path is not None:
            rec.save(self.path)
        return rec


class Fleet:
    """Flies the flights of programs, up to ``capacity`` at once.

    Parameters
    ----------
    policy : callable
        The base policy of every pilot (the scenario's heuristic pilot).
    make_env : callable
        ``make_env() -> env``; one environment per slot, reused across trials.
    max_steps : int
        A bound on each trial's steps (the environment's own limit normally ends it).
    capacity : int
        Trials in flight at once, at most.
    envs : list, optional
        Environments to use first; the fleet adds those it makes to this list (the caller
        closes them). Default: a list of the fleet's own. With ``make_vector``, the first
        vector environment in it that fits (``autoreset_mode`` DISABLED, at least
        ``capacity`` sub-environments) is used, if any.
    make_vector : callable, optional
        ``make_vector(num_envs, autoreset_mode=AutoresetMode.DISABLED) -> VectorEnv`` of
        ``make_env()``'s environments (a scenario's ``Task.make_vector_env``): the fleet then
        flies every trial in a sub-environment of one such vector (made once, with
        ``capacity`` sub-environments, and added to ``envs``) and steps them all in one
        call, in each run (:meth:`run`) that starts with at least :data:`VECTOR_MIN` trials
        to fly. The vector must reset a sub-environment with ``reset(seed=[...],
        options={"reset_mask": mask})`` as Gymnasium's do, and leave a sub-environment whose
        episode has ended as it is (not stepped) until reset, as LunarLanderVector does in
        that mode. None (the default): an environment per slot, stepped in turn.
    """

    def __init__(self, policy: Any, make_env: Callable[[], Any], max_steps: int,
                 capacity: int = CAPACITY, envs: list[Any] | None = None,
                 make_vector: Callable[..., Any] | None = None) -> None:
        self.make_env, self.max_steps, self.capacity = make_env, int(max_steps), int(capacity)
        self.make_vector = make_vector
        self.squad = Squad(policy, self.capacity)
        self.envs = [] if envs is None else envs
        self._shape = None  # (nx, nu)
        self._gates: list[Any] = []  # the distinct gates seen
        self._gate_ids: dict[Any, int] = {}  # and their indexes

    # -- programs ---------------------------------------------------------------------------

    def run(self, programs: list[Generator[Any, Any, Any]]) -> list[Any]:
        """Run the ``programs`` (generators, see the module docstring) to their ends; returns
        their return values in order."""
        programs = list(programs)
        results = [None] * len(programs)
        self._queue: deque[Any] = deque()  # (program, position, flight) waiting for a slot
        self._pending: dict[int, Any] = {}  # program -> [results so far, flights not done]
        for i in range(len(programs)):
            self._advance(programs, i, None, results)
        self._fly(lambda i, j, value: self._deliver(programs, i, j, value, results))
        return results

    def _advance(self, programs, i, value, results):
        """Send ``value`` to program ``i``; queue what it asks for (loading what is on disk)."""
        while True:
            try:
                flights = programs[i].send(value)
            except StopIteration as stop:
                results[i] = stop.value
                return
            out, missing = [None] * len(flights), 0
            for j, flight in enumerate(flights):
                out[j] = flight.load()
                if out[j] is None:
                    self._queue.append((i, j, flight))
                    missing += 1
            if missing:
                self._pending[i] = [out, missing]
                return
            value = out  # everything was on disk: the program goes on at once

    def _deliver(self, programs, i, j, value, results):
        entry = self._pending[i]
        entry[0][j] = value
        entry[1] -= 1
        if entry[1] == 0:
            del self._pending[i]
            self._advance(programs, i, entry[0], results)

    # -- flying -----------------------------------------------------------------------------

    def _fly(self, deliver):
        """Fly the queue (which ``deliver`` may grow) until it and the slots are empty."""
        # per slot: [program, position, flight, driver(, outcome once ended)]; the driver is
        # the SharedController that steps the trial (for a stateful controller, the flight's
        # own or a spawned copy of it: one trial per controller at a time)
        self._slots = []
        self._hangar = self._open_hangar(len(self._queue))
        self._busy = set()  # ids of the flights' stateful SharedControllers in use
        self._spares = {}  # id of a flight's SharedController -> idle spawned copies
        while self._queue or self._slots:
            self._fill()
            if not self._slots:
                raise RuntimeError("flights are waiting for controllers that are never freed")
            for s in sorted(self._step(), reverse=True):  # descending: packing moves tails
                deliver(*self._land(s))

    def _fill(self):
        """Start queued flights in the free slots."""
        waiting = deque()
        while self._queue and len(self._slots) < self.capacity:
            i, j, flight = self._queue.popleft()
            driver = flight.shared
            if driver is not None and _affine_law(driver) is None:
                driver = self._take_driver(driver)
                if driver is None:  # its controller is busy and cannot be spawned: wait
                    waiting.append((i, j, flight))
                    continue
            self._start(len(self._slots), i, j, flight, driver)
        self._queue.extendleft(reversed(waiting))

    def _take_driver(self, shared):
        """A SharedController free to step a trial of ``shared``: itself, an idle copy, a new
        copy with a spawned controller (``controller.spawn()``), or None."""
        if id(shared) not in self._busy:
            self._busy.add(id(shared))
            return shared
        spares = self._spares.setdefault(id(shared), [])
        if spares:
            return spares.pop()
        if not isinstance(shared.controller, Spawnable):
            return None
        controller = shared.controller.spawn()
        driver = copy.copy(shared)
        driver.controller = controller
        return driver

    def _release_driver(self, flight, driver):
        if driver is flight.shared:
            self._busy.discard(id(driver))
        else:
            self._spares[id(flight.shared)].append(driver)

    def _open_hangar(self, waiting):
        """Where the slots' trials fly: an environment each, or one vector environment when
        there is a ``make_vector`` and at least :data:`VECTOR_MIN` trials are ``waiting``."""
        if self.make_vector is None or waiting < VECTOR_MIN:
            return _Envs(self.envs, self.make_env)
        for env in self.envs:
            if (isinstance(env, VectorEnv) and env.num_envs >= self.capacity
                    and env.metadata.get("autoreset_mode") == AutoresetMode.DISABLED):
                return _Vector(env)
        vector = self.make_vector(self.capacity, autoreset_mode=AutoresetMode.DISABLED)
        self.envs.append(vector)
        return _Vector(vector)

    def _start(self, s, i, j, flight, driver):
        obs = np.asarray(self._hangar.start(s, flight.seed), dtype=float)
        if self._shape is None:
            self._allocate(len(obs), self._hangar.nu)
        self.squad.start(s, flight.traits, np.random.default_rng([flight.seed, 1]))
        kind = USER
        if driver is not None:
            law = _affine_law(driver)
            if law is None:
                kind = STEP
                if isinstance(driver.controller, Resettable):
                    driver.controller.reset()
            else:
                kind = LAW
                self._u0[s], self._K[s] = law.u0, law.K
                self._lo[s], self._hi[s] = law.u_min, law.u_max
                self._blo[s], self._bhi[s] = driver.u_min, driver.u_max
                self._gid[s] = self._gate_group(driver.gate)
                self._zero[s] = driver.on_failure == "zero"
        self._slots.append([i, j, flight, driver])
        self._kind[s], self._t[s] = kind, 0
        self._X[s] = obs
        self._logX[s, 0] = obs

    def _allocate(self, nx, nu):
        cap, T = self.capacity, self.max_steps
        self._shape = (nx, nu)
        self._X = np.zeros((cap, nx))
        self._logX = np.zeros((cap, T + 1, nx))
        self._logU = np.zeros((cap, T, 3, nu))  # user, optimal, applied inputs
        self._u0, self._lo, self._hi = np.zeros((cap, nu)), np.zeros((cap, nu)), np.zeros((cap, nu))
        self._blo, self._bhi = np.zeros((cap, nu)), np.zeros((cap, nu))
        self._K = np.zeros((cap, nu, nx))
        self._gid = np.zeros(cap, dtype=np.int64)  # slot -> index into self._gates
        self._kind = np.zeros(cap, dtype=np.int64)  # USER, LAW or STEP
        self._t = np.zeros(cap, dtype=np.int64)  # steps flown
        self._zero = np.zeros(cap, dtype=bool)

    def _gate_group(self, gate):
        """The index of ``gate`` among the distinct gates seen: gates are values, so one
        arbitration serves all the trials whose gates are equal."""
        if gate not in self._gate_ids:
            self._gate_ids[gate] = len(self._gates)
            self._gates.append(gate)
        return self._gate_ids[gate]

    def _step(self):
        """One step of every trial in flight; returns the slots whose trials ended."""
        k = len(self._slots)
        X, kind, t = self._X[:k], self._kind[:k], self._t[:k]
        u_user = self.squad.act(X)
        u_opt = np.full_like(u_user, np.nan)
        u = u_user.copy()
        n_law = np.count_nonzero(kind == LAW)
        if n_law:
            self._laws(slice(None, k) if n_law == k else np.flatnonzero(kind == LAW),
                       X, u_user, u_opt, u)
        if n_law < k:
            for s in np.flatnonzero(kind == STEP).tolist():  # (a state of its own, fresh)
                u[s], info = self._slots[s][3].step(X[s].copy(), u_user[s])
                if info["u_opt"] is not None:
                    u_opt[s] = info["u_opt"]
        rows = np.arange(k)
        self._logU[rows, t] = np.stack((u_user, u_opt, u), axis=1)
        t += 1
        X[:], outcomes = self._hangar.step(u)
        ended = []
        for s, outcome in outcomes:
            self._slots[s].append(outcome)
            ended.append(s)
        self._logX[rows, t] = X
        if t.max() >= self.max_steps:  # the fleet's own bound (the env's normally comes first)
            for s in np.flatnonzero(t >= self.max_steps).tolist():
                if s not in ended:
                    self._slots[s].append("timeout")
                    ended.append(s)
        return ended

    def _laws(self, s, X, u_user, u_opt, u):
        """The shared-control step of the trials in slots ``s`` (clipped affine laws): their
        laws stacked into one u*, then one arbitration per gate."""
        law = AffineLaw(self._u0[s], self._K[s], self._lo[s], self._hi[s])
        u_opt[s], ok, _ = propose(law, X[s], u.shape[1], finite_only=False)
        if len(self._gates) == 1:
            groups = [(self._gates[0], s, ok)]
        else:
            gid, slots = self._gid[s], np.arange(len(X))[s]
            groups = [(self._gates[g], slots[gid == g], None if ok is None else ok[gid == g])
                      for g in np.unique(gid).tolist()]
        for gate, rows, good in groups:
            u[rows] = arbitrate(gate, u_user[rows], u_opt[rows], good, self._zero[rows],
                                self._blo[rows], self._bhi[rows], X=X[rows])[0]

    def _land(self, s):
        """End the trial in slot ``s``: its result, and the slot freed (the last slot's trial
        moves into it, keeping the slots in flight packed at 0..k-1)."""
        i, j, flight, driver, outcome = self._slots[s]
        T = int(self._t[s])
        arrays = {
            "X": self._logX[s, : T + 1].copy(),
            "U_user": self._logU[s, :T, 0].copy(),
            "U_opt": self._logU[s, :T, 1].copy(),
            "U_applied": self._logU[s, :T, 2].copy(),
            "outcome": outcome,
        }
        if self._kind[s] == STEP:
            self._release_driver(flight, driver)
        last = len(self._slots) - 1
        if s != last:
            self._slots[s] = self._slots[last]
            self._hangar.move(last, s)
            self.squad.move(last, s)
            for a in (self._X, self._logX, self._logU, self._u0, self._K, self._lo, self._hi):
                a[s] = a[last]
            for a in (self._blo, self._bhi, self._zero, self._gid, self._kind, self._t):
                a[s] = a[last]
        self._slots.pop()
        return i, j, flight.finish(arrays)


class _Envs:
    """Slot ``s`` flies in environment ``envs[s]`` (made when first needed); a step steps
    them in turn."""

    def __init__(self, envs, make_env):
        self.envs, self.make_env = envs, make_env

    @property
    def nu(self):
        return self.envs[0].action_space.shape[0]

    def start(self, s, seed):
        """Reset slot ``s``'s environment with ``seed``; returns the observation."""
        if s == len(self.envs):
            self.envs.append(self.make_env())
        return self.envs[s].reset(seed=seed)[0]

    def step(self, u):
        """Step slot ``s``'s environment with ``u[s]`` for each of the ``len(u)`` slots in
        flight; returns their observations (a list) and ``(slot, outcome)`` of those ended."""
        states, ended = [], []
        # (self.envs[s] is slot s's environment; the rows of u as a list of views at once)
        for s, (env, action) in enumerate(zip(self.envs, list(u))):
            obs, _, terminated, truncated, info = env.step(action)
            states.append(obs)
            if terminated or truncated:
                ended.append((s, info.get("outcome") or ("timeout" if truncated else "crash")))
        return states, ended

    def move(self, last, s):
        """Slot ``last``'s trial moves to slot ``s`` (whose trial has landed)."""
        self.envs[s], self.envs[last] = self.envs[last], self.envs[s]


class _Vector:
    """Slot ``s`` flies in sub-environment ``sub[s]`` of one vector environment (autoreset
    DISABLED); a step steps them all in one call. ``sub`` is a permutation of the
    sub-environments: the slots in flight first, then the free ones."""

    def __init__(self, vector):
        self.vector = vector
        self.sub = np.arange(vector.num_envs)
        self.actions = np.zeros(vector.action_space.shape)  # a free one's row is ignored

    @property
    def nu(self):
        return self.vector.single_action_space.shape[0]

    def start(self, s, seed):
        """Reset slot ``s``'s sub-environment alone, with ``seed``; its observation."""
        i = int(self.sub[s])
        seeds = [None] * self.vector.num_envs
        seeds[i] = seed
        mask = np.zeros(self.vector.num_envs, dtype=bool)
        mask[i] = True
        return self.vector.reset(seed=seeds, options={"reset_mask": mask})[0][i]

    def step(self, u):
        """As :meth:`_Envs.step`: the observations as an array (len(u), nx)."""
        sub = self.sub[: len(u)]
        self.actions[sub] = u
        obs, _, terminated, truncated, info = self.vector.step(self.actions)
        ended = []
        for s in np.flatnonzero(terminated[sub] | truncated[sub]).tolist():
            i = sub[s]
            ended.append((s, info["outcome"][i] or ("timeout" if truncated[i] else "crash")))
        return obs[sub], ended

    def move(self, last, s):
        self.sub[[s, last]] = self.sub[[last, s]]


def _affine_law(shared):
    """The affine law of ``shared``'s controller at its reference, or None if it has none."""
    if not isinstance(shared.controller, AffineController):
        return None
    return shared.controller.affine_law(shared.x_ref)


def fly(env: Any, pilot: Any, shared: Any, *, seed: int, practice: int,
        max_steps: int) -> dict[str, Any]:
    """Run one trial to its end and return the arrays of a :class:`TrialRecord`.

    (A study flies its trials many at once, :class:`Fleet`; this is the same flight alone,
    with the same result.)

    Parameters
    ----------
    env : gymnasium.Env
        Observation = physical state; ``info["outcome"]`` set when the episode ends.
    pilot : Pilot
        The synthetic participant: its policy and untrained traits.
    shared : SharedController or None
        None flies the user's input unchanged (User Control, training, observation).
    seed : int
        Seeds the environment's reset and, through a derived stream, the pilot.
    practice : int
        Trials the pilot has flown before (its learning curve).
    max_steps : int
        A bound on the steps flown; the environment's own limit normally ends the episode.

    Returns
    -------
    dict
        ``X`` (T+1, nx), ``U_user``, ``U_opt`` (NaN without shared control), ``U_applied``
        (T, nu), ``outcome``.
    """
    def program():
        (arrays,) = yield [Flight(pilot.traits.at_trial(practice), seed, shared)]
        return arrays

    return Fleet(pilot.policy, lambda: env, max_steps, capacity=1).run([program()])[0]
