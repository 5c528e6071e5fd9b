"""A pilot, and a squad of pilots stepped together in one vectorised call."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.pilots.traits import Traits

_CHUNK = 256  # steps of random numbers drawn at once (per-call overhead dominates otherwise)

#: A base policy: ``policy(x) -> u``, x (nx,), u (nu,).
Policy = Callable[[np.ndarray], ArrayLike]


@runtime_checkable
class PolicyRunner(Protocol):
    """The per-slot state of a base policy with memory (filters, a state history, its own
    noise), made by the policy's ``runner(capacity)``; a :class:`Squad` drives it.

    Attributes
    ----------
    nu : int
        Inputs per slot.
    """

    nu: int

    def start(self, slot: int, rng: np.random.Generator, traits: Traits) -> None:
        """Forget slot ``slot``'s memory; ``rng`` is the trial's own stream for the policy,
        ``traits`` the trial's effective traits (a pilot may adapt to its own delay)."""

    def move(self, src: int, dst: int) -> None:
        """Move slot ``src``'s memory to ``dst``."""

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Inputs (k, nu) of slots ``0..k-1`` for the states they see, X (k, nx); advances
        each slot's memory by one step."""


@dataclass(eq=False)
class Pilot:
    """A synthetic participant flying one trial at a time (a :class:`Squad` of one slot).

    Parameters
    ----------
    policy : callable
        ``policy(x) -> u``, the base (heuristic) pilot; x (nx,), u (nu,). A policy that also
        takes a batch of states (k, nx) -> (k, nu) (the lander's does) lets many trials fly at
        once; say so with a ``batch`` attribute naming that callable.
    traits : Traits
        The untrained traits (trial 0); see :meth:`Traits.at_trial`.
    id : str
        Participant id.

    Examples
    --------
    >>> pilot = Pilot(lambda x: -x[:2], Traits(delay=2, noise=0.1), id="P01")
    >>> pilot.start_trial(np.random.default_rng(0), trial_index=0)
    >>> u = pilot.act(np.ones(4))   # (2,); zeros plus noise until the delay has passed
    """

    policy: Policy
    traits: Traits = field(default_factory=Traits)
    id: str = "P00"
    _eff: Traits | None = field(default=None, init=False, repr=False)
    _squad: Squad | None = field(default=None, init=False, repr=False)

    def start_trial(self, rng: np.random.Generator, trial_index: int = 0) -> None:
        """Begin a trial: reset the pilot's memory and set the traits for this much practice.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of every random draw in the trial.
        trial_index : int
            Trials flown before this one (training and observed trials included).
        """
        self._eff = self.traits.at_trial(trial_index)
        if self._squad is None:
            self._squad = Squad(self.policy, capacity=1)
        self._squad.start(0, self._eff, rng)

    reset = start_trial

    @property
    def effective(self) -> Traits | None:
        """The traits in force in the current trial (None before :meth:`start_trial`)."""
        return self._eff

    def act(self, x: ArrayLike) -> np.ndarray:
        """The pilot's input for the current state.

        Parameters
        ----------
        x : array_like, (nx,)
            State now (the pilot acts on the one seen ``delay`` steps ago).

        Returns
        -------
        ndarray, (nu,)
        """
        if self._eff is None or self._squad is None:  # both set by start_trial
            raise RuntimeError("call start_trial(rng, trial_index) before act(x)")
        result: np.ndarray = self._squad.act(np.asarray(x, dtype=float)[None])[0].copy()
        return result

    __call__ = act


class Squad:
    """The pilots of ``capacity`` trials acting at once, vectorised over slots.

    Slot ``i`` flies one trial with its own effective traits and generator; :meth:`act` takes
    the states of slots ``0..k-1`` and returns their inputs. Every operation is elementwise
    per slot, so a trial's inputs do not depend on which other trials share its steps: the
    same generator, traits and states give the same inputs in any slot, alone or in company.

    The random part of a pilot does not depend on the states, so it is drawn and worked out
    ahead, 256 steps at a time per slot: 4 uniforms per step (sticky, burst start, burst
    length, burst input) then ``nu`` normals per step, and from them each step's sign flips
    (the bursts), noise and sticky flag; a pilot with corruption draws ``2 nu`` uniforms per
    step more (which inputs, and their values), after those.

    Parameters
    ----------
    policy : callable
        The base policy (see :class:`Pilot`); its ``batch`` attribute, if any, takes (k, nx).
    capacity : int
        Number of slots.
    """

    _SCALARS = ("gain", "noise", "sticky", "rate", "dead_zone", "saturation", "log_q", "corrupt")
    _COUNTERS = ("delay", "t", "burst_left", "burst_dim")
    # per slot (capacity,), made in __init__ from the two lists above
    _gain: np.ndarray
    _noise: np.ndarray
    _sticky: np.ndarray
    _rate: np.ndarray
    _dead_zone: np.ndarray
    _saturation: np.ndarray
    _log_q: np.ndarray
    _corrupt: np.ndarray
    _delay: np.ndarray
    _t: np.ndarray
    _burst_left: np.ndarray
    _burst_dim: np.ndarray

    def __init__(self, policy: Policy, capacity: int) -> None:
        self.policy = policy
        self.capacity = int(check_scalar(capacity, "capacity", low=1, integer=True))
        make_runner = getattr(policy, "runner", None)
        # a policy with memory: its per-slot state, stepped once per act
        self._runner: PolicyRunner | None = (None if make_runner is None
                                             else make_runner(self.capacity))
        self._batch = self._runner or getattr(policy, "batch", None) or _Rowwise(policy)
        self._shape: tuple[int, int] | None = None  # (nx, nu), known at the first act
        cap = self.capacity
        self._rng: list[np.random.Generator | None] = [None] * cap
        self._until_draw = 0  # acts until a slot needs its next chunk of draws
        self._k_drawn = 0  # the slots 0..k-1 that count covers
        self._corrupting = False  # whether any trial started so far corrupts its inputs
        for name in self._SCALARS:
            setattr(self, "_" + name, np.zeros(cap))
        for name in self._COUNTERS:
            setattr(self, "_" + name, np.zeros(cap, dtype=np.int64))

    def start(self, slot: int, traits: Traits, rng: np.random.Generator) -> None:
        """Begin a trial in ``slot`` with the effective ``traits`` (see
        :meth:`Traits.at_trial`) and the generator ``rng`` of its every random draw."""
        if not isinstance(rng, np.random.Generator):
            raise ArgumentError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._rng[slot] = rng
        if self._runner is not None:
            # the policy's own stream: a child of the trial's, which leaves its draws as they are
            self._runner.start(slot, rng.spawn(1)[0], traits)
        q = 1.0 / traits.burst_length
        values = {
            "gain": traits.gain,
            "noise": traits.noise,
            "sticky": traits.sticky,
            "rate": traits.burst_rate,
            "dead_zone": traits.dead_zone,
            "saturation": traits.saturation,
            "corrupt": traits.corrupt,
            # the length of a burst is geometric (>= 1) of mean burst_length, by inversion
            # of a uniform: 1 + floor(log(1 - U) / log(1 - q)); q = 1 gives 1 (log_q = -inf)
            "log_q": math.log1p(-q) if q < 1.0 else -math.inf,
            "delay": traits.delay,
            "t": 0,
            "burst_left": 0,
            "burst_dim": 0,
        }
        for name, v in values.items():
            getattr(self, "_" + name)[slot] = v
        self._until_draw = 0  # its first act draws
        self._corrupting = self._corrupting or traits.corrupt > 0.0
        if self._shape is not None and traits.delay >= self._depth:
            self._grow_history(traits.delay + 1)

    def move(self, src: int, dst: int) -> None:
        """Move the trial in slot ``src`` to slot ``dst`` (keeps the flying slots packed)."""
        self._rng[dst] = self._rng[src]
        if self._runner is not None:
            self._runner.move(src, dst)
        for name in self._SCALARS + self._COUNTERS:
            a = getattr(self, "_" + name)
            a[dst] = a[src]
        if self._shape is not None:
            self._last[dst] = self._last[src]
            for a, n in ((self._hist, self._depth), (self._draws, _CHUNK)):
                a[dst * n : (dst + 1) * n] = a[src * n : (src + 1) * n]

    def _allocate(self, X: np.ndarray) -> tuple[int, int]:
        """Make the per-slot buffers for states X (k, nx); returns (nx, nu)."""
        nx = X.shape[1]
        nu = self._runner.nu if self._runner is not None else np.shape(self._batch(X[:1]))[-1]
        cap = self.capacity
        self._shape = (nx, nu)
        self._depth = int(self._delay.max()) + 1
        # flat (slot, index) arrays: one 1-D gather per step instead of a 2-D fancy index
        self._hist = np.zeros((cap * self._depth, nx))  # ring of seen states, step t at t % depth
        # gain x flip, noise, sticky, corrupted value (NaN: none)
        self._draws = np.zeros((cap * _CHUNK, 3 * nu + 1))
        self._last = np.zeros((cap, nu))
        self._slot_chunk = np.arange(cap) * _CHUNK
        self._ring = np.arange(cap) * self._depth
        return self._shape

    def _grow_history(self, depth: int) -> None:
        # a longer ring: re-place each slot's seen states at their indices in the new one
        old, d0 = self._hist, self._depth
        new = np.zeros((self.capacity * depth, old.shape[1]))
        for s in range(self.capacity):
            for step in range(max(int(self._t[s]) - d0, 0), int(self._t[s])):
                new[s * depth + step % depth] = old[s * d0 + step % d0]
        self._hist, self._depth = new, depth
        self._ring = np.arange(self.capacity) * depth

    def _draw_chunk(self, s: int) -> None:
        """The random part of slot ``s``'s next 256 steps."""
        shape, rng = self._shape, self._rng[s]
        assert shape is not None and rng is not None  # set by the first act and by start
        nu = shape[1]
        uni = rng.random((_CHUNK, 4))
        nrm = rng.standard_normal((_CHUNK, nu))
        rows = self._draws[s * _CHUNK : (s + 1) * _CHUNK]
        rows[:, nu : 2 * nu] = self._noise[s] * nrm
        rows[:, 2 * nu] = uni[:, 0] < self._sticky[s]
        t0 = int(self._t[s])
        if t0 == 0:
            rows[0, 2 * nu] = False  # nothing to repeat yet
        flip = np.ones((_CHUNK, nu))
        rate = self._rate[s]
        if rate > 0.0:
            # the burst process: outside a burst, one starts with probability rate per step;
            # walked from start to start (a few per chunk) rather than step by step
            left, dim, log_q = int(self._burst_left[s]), int(self._burst_dim[s]), self._log_q[s]
            free = min(left, _CHUNK)  # the first step that may start a burst
            flip[:free, dim] = -1.0
            left -= free
            for c in np.flatnonzero(uni[:, 1] < rate).tolist():
                if c < free or left:
                    continue
                dim = min(int(uni[c, 3] * nu), nu - 1)
                end = c + 1 + int(math.log1p(-uni[c, 2]) / log_q)
                flip[c : min(end, _CHUNK), dim] = -1.0
                free, left = end, max(end - _CHUNK, 0)
            self._burst_left[s], self._burst_dim[s] = left, dim
        rows[:, :nu] = self._gain[s] * flip
        rows[:, 2 * nu + 1 :] = np.nan
        if self._corrupt[s] > 0.0:
            which, value = np.split(rng.random((_CHUNK, 2 * nu)), 2, axis=1)
            corrupted = which < self._corrupt[s]
            values = (2.0 * value - 1.0) * self._saturation[s]
            rows[:, 2 * nu + 1 :][corrupted] = values[corrupted]
        early = int(self._delay[s]) - t0  # steps of this chunk before the delay has passed
        if early > 0:
            rows[:early, :nu] = 0.0

    def act(self, X: ArrayLike) -> np.ndarray:
        """Inputs of slots ``0..k-1`` for their current states ``X`` (k, nx): ndarray (k, nu).

        Each slot's trial acts on the state it saw ``delay`` steps ago (zeros before it has
        seen that many), scaled by its gain, with its wrong-direction bursts, noise, dead zone,
        saturation, corruption and sticky lag (see the package docstring).
        """
        X = np.asarray(X, dtype=float)
        k = len(X)
        nu = (self._shape if self._shape is not None else self._allocate(X))[1]
        t = self._t[:k]
        self._until_draw -= 1
        if self._until_draw <= 0 or k > self._k_drawn:  # a slot may be at a chunk's end
            row = t % _CHUNK
            for s in np.flatnonzero(row == 0).tolist():
                self._draw_chunk(s)
                if t[s] == 0:
                    # no states seen yet: the ring holds the first one, so that the policy
                    # sees a real state in the steps before the delay (their inputs are 0)
                    d = self._depth
                    self._hist[s * d : (s + 1) * d] = X[s]
            self._until_draw, self._k_drawn = int((_CHUNK - row).min()), k
        draws = self._draws.take(self._slot_chunk[:k] + t % _CHUNK, axis=0)
        ring = self._ring[:k]
        self._hist[ring + t % self._depth] = X
        seen = self._hist.take(ring + (t - self._delay[:k]) % self._depth, axis=0)
        u = self._batch(seen) * draws[:, :nu]  # gain x flip: 0 before the delay has passed
        u += draws[:, nu : 2 * nu]
        sat = self._saturation[:k, None]
        u = np.where(
            np.abs(u) < self._dead_zone[:k, None], 0.0, np.minimum(np.maximum(u, -sat), sat)
        )
        if self._corrupting:
            corrupted = draws[:, 2 * nu + 1 :]
            u = np.where(np.isnan(corrupted), u, corrupted)
        u = np.where(draws[:, 2 * nu, None] > 0.0, self._last[:k], u)  # sticky: repeat
        self._last[:k] = u
        t += 1
        return u


class _Rowwise:
    """A batch form of a policy of one state: its rows, one call each (picklable)."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return np.array([np.ravel(self.policy(x)) for x in X], dtype=float)
