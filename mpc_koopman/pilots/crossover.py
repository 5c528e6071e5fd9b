"""A crossover-model pilot: McRuer's human operator as a multi-loop controller.

Near crossover a practised human adapts to the controlled element ``Yc`` so that the open
loop looks like a gain over ``s`` with an effective delay (McRuer and Jex 1967)::

    Yp(jw) Yc(jw) ~= wc exp(-j w tau_e) / (j w)

For a controlled element that is (near crossover) a double integrator, ``Yc = Kc / s^2`` (an
attitude driven by a torque, a height driven by a thrust, a position driven by a tilt), the
human supplies lead: the precision model ``Yp = Kp (T_L s + 1) / (T_N s + 1) exp(-tau s)``
with a lead time ``T_L`` and the first-order neuromuscular lag ``T_N`` of the hand (Hess's
structural model has the same elements: a gain and lead on the displayed error and rate, a
delay, and the neuromuscular system). One :class:`Loop` is one such adaptation: the loop's
output is ``Kp (e - T_L v)`` for its displayed error ``e = r - x[position]`` and rate
``v = x[rate]``, where the gain ``Kp`` is chosen so that ``|Yp Yc (j wc)| = 1`` exactly at the
loop's crossover ``wc`` (:meth:`Loop.gain`) and the lead is a fixed multiple of ``1/wc``
(``T_L = lead / wc``); its phase margin is then ``atan(lead) - wc tau - atan(wc T_N)``
(:func:`loop_margins`), which the crossover model's ``90 deg - wc tau_e`` approximates for a
large lead. Written as ``Kp T_L (e / T_L - v)``, the loop asks for a rate ``e / T_L``; a
human does not ask for any rate, so it is clipped to ``max_rate`` (large errors are flown at
a steady rate, small ones by the linear law). Loops nest: an outer loop's output is the
reference of an inner one (the lander's horizontal position sets the wanted tilt, which the
side engines fly).

**Adaptation** (McRuer's crossover regression): a human with a longer delay crosses over
lower. Each trial's pilot takes each loop's ``wc`` as its preference and lowers it until the
phase margin is at least ``min_margin`` for its own effective delay ``tau_e`` = the trial's
reaction delay + half a step (the sample and hold), and an outer loop keeps its fraction of
the inner loop's crossover (:meth:`CrossoverPilot.crossovers`).

The delay ``tau`` is the pilot's reaction delay, the :class:`~mpc_koopman.pilots.Traits`
``delay`` applied to every family alike (the pilot acts on the state seen ``delay`` steps
ago); the neuromuscular lag acts on the inputs only.

**Remnant** (the part of a human's output no linear model explains) is noise scaled with the
signal and filtered: on each input, ``remnant * rms(o) * n(t)`` where ``rms(o)`` is the
running root mean square of that input's loop output (time constant ``rms_time``) and ``n``
a first-order (AR(1)) low-pass noise of unit variance and break frequency ``remnant_break``,
Levison's observation-noise remnant lumped at the output. It comes on top of the traits'
white ``noise``, from the pilot's own stream (a child of the trial's generator).

Times and frequencies of a :class:`CrossoverPilot` are in simulated seconds; the family
(:class:`~mpc_koopman.pilots.families.Crossover`) states them in wall-clock seconds and
converts them with the pacing (:data:`~mpc_koopman.pilots.traits.PAPER_SPEED`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.pilots.traits import Traits

__all__ = ["Loop", "CrossoverPilot", "loop_margins", "phase_margin", "adapted_crossover"]


@dataclass(frozen=True)
class Loop:
    """One loop of a :class:`CrossoverPilot` (see the module docstring).

    Attributes
    ----------
    position, rate : int
        State indices of the controlled quantity and of its rate.
    plant_gain : float
        ``Kc``: the rate's change per second per unit of the loop's output (the controlled
        element near crossover is ``Kc / s^2``), nonzero; its sign sets the output's.
    wc : float
        Preferred crossover frequency, rad/s (simulated time), > 0.
    lead : float
        ``wc T_L``: the lead time in units of ``1 / wc``, >= 0.
    output : int
        The input the loop drives (a neuromuscular lag, the remnant and the trim apply), or,
        with ``feeds``, ignored.
    feeds : int or None
        The index (in the pilot's loops) of the inner loop whose reference this loop's output
        sets; None: the loop drives input ``output``.
    reference : float
        The loop's reference when no outer loop sets it.
    trim : float
        The output at zero error and rate (a hover thrust).
    limit : float
        Largest ``|output - trim|`` (a tilt the pilot will not exceed), > 0.
    max_rate : float
        Largest rate the loop asks for (``e / T_L`` clipped), > 0; inf: none.
    climb : tuple of float or None
        ``(index, centre, slope, width)``: the reference rises by ``slope`` per unit of
        ``|x[index] - centre| - width`` beyond ``width`` (keep height while far off the pad).
    """

    position: int
    rate: int
    plant_gain: float
    wc: float
    lead: float
    output: int = 0
    feeds: int | None = None
    reference: float = 0.0
    trim: float = 0.0
    limit: float = math.inf
    max_rate: float = math.inf
    climb: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        check_scalar(self.wc, "wc", low=0.0, low_inclusive=False)
        check_scalar(self.lead, "lead", low=0.0)
        for name in ("limit", "max_rate"):
            if not getattr(self, name) > 0.0:  # inf: no limit
                raise ArgumentError(f"`{name} == {getattr(self, name)}`, must be > 0")
        if not (math.isfinite(self.plant_gain) and self.plant_gain != 0.0):
            raise ArgumentError(f"`plant_gain == {self.plant_gain}`, must be finite and nonzero")

    def gain(self, wc: float, lag: float = 0.0) -> float:
        """``Kp`` such that ``|Kp Kc (1 + j wc T_L) / ((1 + j wc T_N) (j wc)^2)| = 1`` with
        ``T_L = lead / wc``.

        Parameters
        ----------
        wc : float
            The crossover frequency, rad/s.
        lag : float
            The neuromuscular lag ``T_N`` (s) in the loop (0 for an outer loop).
        """
        return wc * wc * math.hypot(1.0, wc * lag) / (self.plant_gain * math.hypot(1.0, self.lead))


def phase_margin(wc: float, lead: float, delay: float, lag: float = 0.0) -> float:
    """The phase margin (deg) at ``wc`` of ``L = Kp Kc (1 + T_L s) exp(-tau s) / ((1 + T_N s)
    s^2)`` with ``T_L = lead / wc``, ``tau = delay`` and ``T_N = lag`` (s):
    ``atan(lead) - wc tau - atan(wc T_N)``."""
    return math.degrees(math.atan(lead) - wc * delay - math.atan(wc * lag))


def loop_margins(loop: Loop, delay: float, lag: float = 0.0,
                 wc: float | None = None) -> dict[str, float]:
    """The crossover frequency and phase margin of one loop on its ``Kc / s^2`` element.

    Parameters
    ----------
    loop : Loop
    delay : float
        The effective delay ``tau`` before the lag, s.
    lag : float
        The neuromuscular lag ``T_N``, s.
    wc : float, optional
        The crossover the pilot flies (default the loop's preferred ``wc``).

    Returns
    -------
    dict
        ``wc`` (rad/s), ``phase_margin`` (deg, :func:`phase_margin`), and
        ``crossover_model`` (deg), the crossover model's ``90 - wc tau_e`` with
        ``tau_e = tau + T_N``.
    """
    w = loop.wc if wc is None else wc
    return {"wc": w, "phase_margin": phase_margin(w, loop.lead, delay, lag),
            "crossover_model": 90.0 - math.degrees(w * (delay + lag))}


def adapted_crossover(loop: Loop, delay: float, lag: float, min_margin: float) -> float:
    """The highest crossover up to ``loop.wc`` whose phase margin is at least ``min_margin``
    (deg) for the effective ``delay`` and ``lag`` (s); the margin falls with wc, so it is
    found by bisection (a tiny crossover where even that is short of the margin)."""
    if phase_margin(loop.wc, loop.lead, delay, lag) >= min_margin:
        return loop.wc
    lo, hi = 0.0, loop.wc
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if phase_margin(mid, loop.lead, delay, lag) >= min_margin else (lo, mid)
    return max(lo, 1e-3 * loop.wc)


class CrossoverPilot:
    """A multi-loop crossover-model pilot (a base policy with memory; module docstring).

    Parameters
    ----------
    loops : sequence of Loop
        Outer loops before the inner loops they feed; every input driven by one loop.
    nu : int
        Inputs.
    dt : float
        Seconds (simulated) per step.
    lag : float
        Neuromuscular lag ``T_N`` on every input, s; 0: none.
    remnant : float
        Remnant-to-signal ratio (standard deviation of the remnant over the running rms of
        the loop's output), >= 0.
    remnant_break : float
        The remnant's break frequency, rad/s.
    rms_time : float
        Time constant of the running rms, s.
    min_margin : float
        The phase margin (deg) each trial's pilot keeps by lowering its crossover; None: no
        adaptation (each loop flies its ``wc``).
    u_min, u_max : array_like, (nu,)
        The input box the outputs are clipped to.

    Examples
    --------
    >>> loop = Loop(position=0, rate=1, plant_gain=1.0, wc=2.0, lead=1.5)
    >>> pilot = CrossoverPilot([loop], nu=1, dt=0.01)
    >>> pilot(np.array([1.0, 0.0])).shape     # memoryless use: the loops' static law
    (1,)
    """

    def __init__(self, loops: Sequence[Loop], nu: int, dt: float, *, lag: float = 0.0,
                 remnant: float = 0.0, remnant_break: float = 10.0, rms_time: float = 1.0,
                 min_margin: float | None = None, u_min: ArrayLike | None = None,
                 u_max: ArrayLike | None = None) -> None:
        self.loops = tuple(loops)
        self.nu = int(check_scalar(nu, "nu", low=1, integer=True))
        self.dt = float(check_scalar(dt, "dt", low=0.0, low_inclusive=False))
        self.lag = float(check_scalar(lag, "lag", low=0.0))
        self.remnant = float(check_scalar(remnant, "remnant", low=0.0))
        self.remnant_break = float(check_scalar(remnant_break, "remnant_break", low=0.0,
                                                low_inclusive=False))
        self.rms_time = float(check_scalar(rms_time, "rms_time", low=0.0, low_inclusive=False))
        self.min_margin = None if min_margin is None else float(
            check_scalar(min_margin, "min_margin", low=-90.0, high=90.0))
        self.u_min = np.full(self.nu, -np.inf) if u_min is None else np.asarray(u_min, float)
        self.u_max = np.full(self.nu, np.inf) if u_max is None else np.asarray(u_max, float)
        driven = [lp.output for lp in self.loops if lp.feeds is None]
        if sorted(driven) != list(range(self.nu)):
            raise ArgumentError(f"every input must be driven by exactly one loop, got {driven}")
        for i, lp in enumerate(self.loops):
            if lp.feeds is not None and not i < lp.feeds < len(self.loops):
                raise ArgumentError(f"loop {i} feeds loop {lp.feeds}: an outer loop must come "
                                    "before the inner loop it feeds")
        self._kp = self.gains(0)
        self.trim = np.zeros(self.nu)  # (nu,) each input's trim: the remnant scales with o - trim
        for lp in self.loops:
            if lp.feeds is None:
                self.trim[lp.output] = lp.trim

    def _lag_of(self, loop: Loop) -> float:
        return self.lag if loop.feeds is None else 0.0

    def crossovers(self, delay_steps: int) -> np.ndarray:
        """Each loop's crossover (rad/s) for a reaction delay of ``delay_steps`` steps: its
        ``wc`` lowered to keep ``min_margin`` (see the module docstring)."""
        tau = (delay_steps + 0.5) * self.dt
        if self.min_margin is None:
            return np.array([lp.wc for lp in self.loops])
        wc = np.array([adapted_crossover(lp, tau, self._lag_of(lp), self.min_margin)
                       for lp in self.loops])
        for i in reversed(range(len(self.loops))):  # inner loops first
            inner = self.loops[i].feeds
            if inner is not None:  # an outer loop keeps its fraction of the inner's crossover
                wc[i] = min(wc[i], self.loops[i].wc * wc[inner] / self.loops[inner].wc)
        return wc

    def gains(self, delay_steps: int) -> np.ndarray:
        """``(Kp, T_L)`` per loop (2, n_loops) at the crossovers of :meth:`crossovers`."""
        wc = self.crossovers(delay_steps)
        kp = [lp.gain(w, self._lag_of(lp)) for lp, w in zip(self.loops, wc)]
        return np.array([kp, [lp.lead / w for lp, w in zip(self.loops, wc)]])

    def targets(self, X: np.ndarray, gains: np.ndarray | None = None) -> np.ndarray:
        """The loops' wanted outputs before the lag and the remnant: (k, nu) for X (k, nx),
        with per-state ``gains`` (k, 2, n_loops) of :meth:`gains` (default: no delay)."""
        X = np.asarray(X, dtype=float)
        k = len(X)
        g = np.broadcast_to(self._kp if gains is None else gains, (k, 2, len(self.loops)))
        refs = np.array([[lp.reference for lp in self.loops]] * k, dtype=float).reshape(k, -1)
        out = np.zeros((k, self.nu))
        for i, lp in enumerate(self.loops):
            r = refs[:, i]
            if lp.climb is not None:
                j, centre, slope, width = lp.climb
                r = r + slope * np.maximum(np.abs(X[:, int(j)] - centre) - width, 0.0)
            kp, t_lead = g[:, 0, i], g[:, 1, i]
            e = r - X[:, lp.position]
            if math.isfinite(lp.max_rate):  # the rate asked for, e / T_L, clipped
                e = t_lead * np.clip(e / t_lead, -lp.max_rate, lp.max_rate)
            o = kp * (e - t_lead * X[:, lp.rate])
            o = lp.trim + np.clip(o, -lp.limit, lp.limit)
            if lp.feeds is not None:
                refs[:, lp.feeds] = o
            else:
                out[:, lp.output] = o
        return out

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The static law (no lag, no remnant): (nu,) for x (nx,), (k, nu) for (k, nx)."""
        x = np.asarray(x, dtype=float)
        u = np.clip(self.targets(np.atleast_2d(x)), self.u_min, self.u_max)
        return u[0] if x.ndim == 1 else u

    def runner(self, capacity: int) -> CrossoverRunner:
        """Per-slot memory for a :class:`~mpc_koopman.pilots.Squad` of ``capacity`` slots."""
        return CrossoverRunner(self, capacity)


_CHUNK = 256  # steps of remnant draws made at once per slot


class CrossoverRunner:
    """The lag, remnant filter and running rms of ``capacity`` slots of one pilot; each
    slot's remnant draws come from its own generator, 256 steps of normals at a time."""

    def __init__(self, pilot: CrossoverPilot, capacity: int) -> None:
        self.pilot, self.nu = pilot, pilot.nu
        dt = pilot.dt
        self._a_lag = 1.0 - math.exp(-dt / pilot.lag) if pilot.lag > 0 else 1.0
        self._a_rem = math.exp(-dt * pilot.remnant_break)
        self._a_rms = math.exp(-dt / pilot.rms_time)
        self._y = np.zeros((capacity, self.nu))  # the hand's output (after the lag)
        self._n = np.zeros((capacity, self.nu))  # the remnant's filtered unit noise
        self._ms = np.zeros((capacity, self.nu))  # running mean square of the loop outputs
        self._fresh = np.ones(capacity, dtype=bool)  # started, not yet stepped
        self._rng: list[np.random.Generator | None] = [None] * capacity
        self._gains = np.zeros((capacity, 2, len(pilot.loops)))  # (Kp, T_L) per loop
        self._draws = np.zeros((capacity, _CHUNK, self.nu))
        self._t = np.zeros(capacity, dtype=np.int64)  # steps flown

    def start(self, slot: int, rng: np.random.Generator, traits: Traits) -> None:
        self._rng[slot] = rng
        self._gains[slot] = self.pilot.gains(traits.delay)
        self._fresh[slot] = True
        self._y[slot] = self._ms[slot] = 0.0
        self._t[slot] = 0
        self._n[slot] = rng.standard_normal(self.nu) if self.pilot.remnant > 0 else 0.0

    def move(self, src: int, dst: int) -> None:
        self._rng[dst] = self._rng[src]
        for a in (self._y, self._n, self._ms, self._fresh, self._draws, self._t, self._gains):
            a[dst] = a[src]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        p, k = self.pilot, len(X)
        o = p.targets(X, self._gains[:k])
        fresh = self._fresh[:k]
        y = self._y[:k]
        y[fresh] = o[fresh]  # the hand starts where the pilot wants it
        y += self._a_lag * (o - y)
        fresh[:] = False
        u = y.copy()
        if p.remnant > 0.0:
            ms = self._ms[:k]
            ms *= self._a_rms
            ms += (1.0 - self._a_rms) * (o - p.trim) ** 2
            t = self._t[:k]
            for s in np.flatnonzero(t % _CHUNK == 0).tolist():
                rng = self._rng[s]
                assert rng is not None  # set by start
                self._draws[s] = rng.standard_normal((_CHUNK, self.nu))
            w = self._draws[np.arange(k), t % _CHUNK]
            t += 1
            n = self._n[:k]
            n *= self._a_rem
            n += math.sqrt(1.0 - self._a_rem ** 2) * w
            u += p.remnant * np.sqrt(ms) * n
        return np.clip(u, p.u_min, p.u_max)
