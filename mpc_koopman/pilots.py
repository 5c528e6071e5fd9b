"""Synthetic participants: a scenario's heuristic pilot corrupted by human-like traits.

A :class:`Pilot` wraps a base policy ``policy(x) -> u`` (the scenario's heuristic pilot,
passed in; this module knows no scenario) and degrades it step by step, each trait a field of
:class:`Traits`:

1. **reaction delay** -- the pilot acts on the state seen ``delay`` steps ago, and holds the
   stick at rest (u = 0) until it has seen that many;
2. **gain** -- the intended input is scaled (< 1 under-corrects, as novices do; > 1 over-);
3. **bursts of wrong-direction input** -- a burst starts with probability ``burst_rate`` per
   step, lasts a geometric number of steps of mean ``burst_length``, and flips the sign of one
   input (chosen at the burst's start);
4. **remnant** -- white Gaussian noise of standard deviation ``noise`` on every input;
5. **sticky lag** -- with probability ``sticky`` the previous output is repeated unchanged
   (the "laggy" pilot of the shared-autonomy literature);
6. **joystick dead zone** (|u_i| < ``dead_zone`` -> 0, no rescaling) and **saturation**
   (clip to +-``saturation``, the range the participant actually deflects the stick).

**Learning with practice.** Before trial n the pilot's noise, sticky and burst
probabilities, and gain error (``gain - 1``) are the initial values times
``r(n) = plateau + (1 - plateau) exp(-n / learning_trials)``: an exponential skill curve from
the untrained traits (n = 0) toward a fraction ``plateau`` of them (``plateau = 1``: no
learning). Delay, dead zone and saturation do not learn: they are physiology and hardware.

**Pacing.** Delays are in environment steps. The population generator assumes the paper's
pacing: 0.02 s steps shown at 0.2x real time (10 steps per wall-clock second), so a human
reaction time of 0.2-0.4 s is 2-4 steps (:func:`delay_steps`; pass ``dt`` and ``speed`` to
:func:`make_population` for another pacing).

**Calibration of the population** (:func:`make_population`). The trait ranges were set to
the paper's *user-alone* evidence only, never to the shared-control effect: the lander is
"extremely challenging for a novice"; training runs until 3 successes in a row or 15 minutes;
successful trials were rare in the observation data; F(3,44) for time on successful trials
means about 16 of the 64 participant x paradigm cells had no success at all, and the
ergodicity tests (F(3,368) on failed, F(3,262) on successful trials) put about 42 % of all
639 paradigm trials as successes, shared control included. Targets: observation success of
the 16 individuals about 0.2-0.3 pooled, User Control about 0.3, a fifth to a quarter of them
with no User Control success in 10 trials, most never making 3 in a row in training (the
15-trial cap stands for the 15 minutes), the General novices almost never succeeding, the
expert nearly always. Delay (0.2-0.4 s, literature), dead zone (0.05) and saturation were
not tuned. The deficits that carry the difficulty are the wrong-direction bursts (the
"non-intuitive dynamics" and "momentum overwhelms" failures; the paper's novices, not a
per-step white remnant, which the plant filters out) and a novice gain of 0.65: a novice
(skill 0) spends about 45 % of steps with one input reversed (rate 0.07 per step, mean 12
steps, i.e. 1.2 s of wall-clock time at the paper's pacing), a skill-1 participant about
17 % (0.02, 10 steps); practice removes only 10 % (novice) to 40 % (skill 1) of the deficit.

What the population achieves alone (lunar lander, seeds 3-7 held out from the tuning on
seeds 0-2; training until 3 in a row or 15 trials, 10 observed, 10 User Control at each
person's Latin-square block position; success rate, mean over people):

===========================  ========  ===========  ============  ====================
group (skill)                training  observation  User Control  no User Control
                             capped                               success (10 trials)
===========================  ========  ===========  ============  ====================
general novices (0-0.15)     100 %     0.03         -             -
individuals, skill < 0.38    100 %     0.08         0.09          52 %
individuals, 0.38-0.62       77 %      0.23         0.31          8 %
individuals, >= 0.62         56 %      0.45         0.50          4 %
all 16 individuals           78 %      0.26         0.30          21 %
expert                       0 %       1.00         -             -
===========================  ========  ===========  ============  ====================

(The population before this calibration succeeded about 0.9 in observation and 0.95 in User
Control at seed 0.) To see it for one seed, run a study and tabulate its user-alone trials::

    mpc-koopman study --seed 0 --out /tmp/s0 --no-progress
    python -c "import pandas as pd; t = pd.read_csv('/tmp/s0/trials.csv'); \\
        print(t[t.paradigm.isin(['none', 'user'])].groupby(['group', 'phase', 'paradigm'])\\
        .success.mean())"

All randomness comes from the ``numpy.random.Generator`` given to :meth:`Pilot.start_trial`;
the same generator state and states give the same inputs. The base policy must be a pure
function of the state (it is called once more per trial, to learn the input size) and, for a
picklable pilot, itself picklable (a module-level function or a picklable object).
"""

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from ._validation import check_scalar
from .errors import ArgumentError

__all__ = [
    "Traits",
    "Pilot",
    "Participant",
    "Population",
    "make_population",
    "GROUPS",
    "DEAD_ZONE",
    "delay_steps",
    "PAPER_DT",
    "PAPER_SPEED",
]

PAPER_DT = 0.02  # seconds of simulated time per environment step
PAPER_SPEED = 0.2  # simulated seconds per wall-clock second (0.02 s steps at 10 Hz)

_CHUNK = 256  # steps of random numbers drawn at once (per-call overhead dominates otherwise)


def delay_steps(delay_s, dt=PAPER_DT, speed=PAPER_SPEED):
    """Steps of a human delay of ``delay_s`` wall-clock seconds at the given pacing.

    Parameters
    ----------
    delay_s : float
        Reaction delay (seconds of wall-clock time).
    dt : float
        Simulated seconds per step.
    speed : float
        Simulated seconds per wall-clock second (1 = real time).

    Returns
    -------
    int
        ``round(delay_s * speed / dt)``.
    """
    check_scalar(delay_s, "delay_s", low=0.0)
    check_scalar(dt, "dt", low=0.0, low_inclusive=False)
    check_scalar(speed, "speed", low=0.0, low_inclusive=False)
    return int(round(delay_s * speed / dt))


@dataclass(frozen=True)
class Traits:
    """A participant's traits; the defaults are the ideal pilot (the base policy itself).

    Attributes
    ----------
    delay : int
        Reaction delay (steps), >= 0.
    noise : float
        Remnant: standard deviation of the noise added to each input (input units), >= 0.
    sticky : float
        Probability per step of repeating the last output, in [0, 1].
    burst_rate : float
        Probability per step of starting a wrong-direction burst, in [0, 1].
    burst_length : float
        Mean burst length (steps), >= 1.
    gain : float
        Scale on the base policy's input, > 0.
    dead_zone : float
        Stick dead zone (input units), in [0, 1).
    saturation : float
        Largest |u_i| the participant produces (input units), > 0.
    learning_trials : float
        Time constant of the skill curve (trials), > 0.
    plateau : float
        Fraction of the initial deficit left after long practice, in [0, 1].
    """

    delay: int = 0
    noise: float = 0.0
    sticky: float = 0.0
    burst_rate: float = 0.0
    burst_length: float = 1.0
    gain: float = 1.0
    dead_zone: float = 0.0
    saturation: float = 1.0
    learning_trials: float = 1.0
    plateau: float = 1.0

    def __post_init__(self):
        check_scalar(self.delay, "delay", low=0, integer=True)
        check_scalar(self.noise, "noise", low=0.0)
        check_scalar(self.sticky, "sticky", low=0.0, high=1.0)
        check_scalar(self.burst_rate, "burst_rate", low=0.0, high=1.0)
        check_scalar(self.burst_length, "burst_length", low=1.0)
        check_scalar(self.gain, "gain", low=0.0, low_inclusive=False)
        check_scalar(self.dead_zone, "dead_zone", low=0.0)
        if self.dead_zone >= 1.0:
            raise ArgumentError(f"`dead_zone == {self.dead_zone}`, must be < 1")
        check_scalar(self.saturation, "saturation", low=0.0, low_inclusive=False)
        check_scalar(self.learning_trials, "learning_trials", low=0.0, low_inclusive=False)
        check_scalar(self.plateau, "plateau", low=0.0, high=1.0)

    def residual(self, trial_index):
        """r(n): the fraction of the initial deficit left before trial ``trial_index``."""
        check_scalar(trial_index, "trial_index", low=0, integer=True)
        return self.plateau + (1.0 - self.plateau) * math.exp(-trial_index / self.learning_trials)

    def at_trial(self, trial_index):
        """The effective traits before trial ``trial_index`` (0-based) of practice.

        Returns
        -------
        Traits
            Noise, sticky, burst rate and gain error scaled by :meth:`residual`; the learning
            parameters are kept, so ``t.at_trial(n)`` describes the same person.
        """
        r = self.residual(trial_index)
        return Traits(
            delay=self.delay,
            noise=self.noise * r,
            sticky=self.sticky * r,
            burst_rate=self.burst_rate * r,
            burst_length=self.burst_length,
            gain=1.0 + (self.gain - 1.0) * r,
            dead_zone=self.dead_zone,
            saturation=self.saturation,
            learning_trials=self.learning_trials,
            plateau=self.plateau,
        )

    def to_dict(self):
        """JSON-ready dict of the traits."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ArgumentError(f"unknown trait(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**d)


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

    policy: Callable
    traits: Traits = field(default_factory=Traits)
    id: str = "P00"
    _eff: Traits = field(default=None, init=False, repr=False)
    _squad: "Squad" = field(default=None, init=False, repr=False)

    def start_trial(self, rng, trial_index=0):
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
    def effective(self):
        """The traits in force in the current trial (None before :meth:`start_trial`)."""
        return self._eff

    def act(self, x):
        """The pilot's input for the current state.

        Parameters
        ----------
        x : array_like, (nx,)
            State now (the pilot acts on the one seen ``delay`` steps ago).

        Returns
        -------
        ndarray, (nu,)
        """
        if self._eff is None:
            raise RuntimeError("call start_trial(rng, trial_index) before act(x)")
        return self._squad.act(np.asarray(x, dtype=float)[None])[0].copy()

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
    (the bursts), noise and sticky flag.

    Parameters
    ----------
    policy : callable
        The base policy (see :class:`Pilot`); its ``batch`` attribute, if any, takes (k, nx).
    capacity : int
        Number of slots.
    """

    _SCALARS = ("gain", "noise", "sticky", "rate", "dead_zone", "saturation", "log_q")
    _COUNTERS = ("delay", "t", "burst_left", "burst_dim")

    def __init__(self, policy, capacity):
        self.policy = policy
        self._batch = getattr(policy, "batch", None) or _Rowwise(policy)
        self.capacity = int(check_scalar(capacity, "capacity", low=1, integer=True))
        self._shape = None  # (nx, nu), known at the first act
        cap = self.capacity
        self._rng = [None] * cap
        self._until_draw = 0  # acts until a slot needs its next chunk of draws
        self._k_drawn = 0  # the slots 0..k-1 that count covers
        for name in self._SCALARS:
            setattr(self, "_" + name, np.zeros(cap))
        for name in self._COUNTERS:
            setattr(self, "_" + name, np.zeros(cap, dtype=np.int64))

    def start(self, slot, traits, rng):
        """Begin a trial in ``slot`` with the effective ``traits`` (see
        :meth:`Traits.at_trial`) and the generator ``rng`` of its every random draw."""
        if not isinstance(rng, np.random.Generator):
            raise ArgumentError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._rng[slot] = rng
        q = 1.0 / traits.burst_length
        values = {
            "gain": traits.gain,
            "noise": traits.noise,
            "sticky": traits.sticky,
            "rate": traits.burst_rate,
            "dead_zone": traits.dead_zone,
            "saturation": traits.saturation,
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
        if self._shape is not None and traits.delay >= self._depth:
            self._grow_history(traits.delay + 1)

    def move(self, src, dst):
        """Move the trial in slot ``src`` to slot ``dst`` (keeps the flying slots packed)."""
        self._rng[dst] = self._rng[src]
        for name in self._SCALARS + self._COUNTERS:
            a = getattr(self, "_" + name)
            a[dst] = a[src]
        if self._shape is not None:
            self._last[dst] = self._last[src]
            for a, n in ((self._hist, self._depth), (self._draws, _CHUNK)):
                a[dst * n : (dst + 1) * n] = a[src * n : (src + 1) * n]

    def _allocate(self, X):
        nx = X.shape[1]
        nu = np.shape(self._batch(X[:1]))[-1]
        cap = self.capacity
        self._shape = (nx, nu)
        self._depth = int(self._delay.max()) + 1
        # flat (slot, index) arrays: one 1-D gather per step instead of a 2-D fancy index
        self._hist = np.zeros((cap * self._depth, nx))  # ring of seen states, step t at t % depth
        self._draws = np.zeros((cap * _CHUNK, 2 * nu + 1))  # gain x flip, noise, sticky
        self._last = np.zeros((cap, nu))
        self._slot_chunk = np.arange(cap) * _CHUNK
        self._ring = np.arange(cap) * self._depth

    def _grow_history(self, depth):
        # a longer ring: re-place each slot's seen states at their indices in the new one
        old, d0 = self._hist, self._depth
        new = np.zeros((self.capacity * depth, old.shape[1]))
        for s in range(self.capacity):
            for step in range(max(int(self._t[s]) - d0, 0), int(self._t[s])):
                new[s * depth + step % depth] = old[s * d0 + step % d0]
        self._hist, self._depth = new, depth
        self._ring = np.arange(self.capacity) * depth

    def _draw_chunk(self, s):
        """The random part of slot ``s``'s next 256 steps."""
        nu, rng = self._shape[1], self._rng[s]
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
        early = int(self._delay[s]) - t0  # steps of this chunk before the delay has passed
        if early > 0:
            rows[:early, :nu] = 0.0

    def act(self, X):
        """Inputs of slots ``0..k-1`` for their current states ``X`` (k, nx): ndarray (k, nu).

        Each slot's trial acts on the state it saw ``delay`` steps ago (zeros before it has
        seen that many), scaled by its gain, with its wrong-direction bursts, noise, dead zone,
        saturation and sticky lag (see the module docstring).
        """
        X = np.asarray(X, dtype=float)
        k = len(X)
        if self._shape is None:
            self._allocate(X)
        nu = self._shape[1]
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
        u = np.where(draws[:, 2 * nu, None] > 0.0, self._last[:k], u)  # sticky: repeat
        self._last[:k] = u
        t += 1
        return u


class _Rowwise:
    """A batch form of a policy of one state: its rows, one call each (picklable)."""

    def __init__(self, policy):
        self.policy = policy

    def __call__(self, X):
        return np.array([np.ravel(self.policy(x)) for x in X], dtype=float)


GROUPS = ("individual", "general", "expert")


@dataclass
class Participant:
    """One member of a population.

    Attributes
    ----------
    id : str
        ``"P01"``..., ``"G1"``..., ``"E1"``.
    group : str
        ``"individual"`` (a study participant), ``"general"`` (a novice whose data train the
        General model) or ``"expert"``.
    skill : float
        The latent skill in [0, 1] the traits were drawn from (0 novice, 1 expert).
    traits : Traits
    """

    id: str
    group: str
    skill: float
    traits: Traits

    def __post_init__(self):
        if self.group not in GROUPS:
            raise ArgumentError(f"group must be one of {GROUPS}, got {self.group!r}")

    def pilot(self, policy):
        """A :class:`Pilot` with this participant's traits flying ``policy``."""
        return Pilot(policy, self.traits, self.id)

    def to_dict(self):
        """JSON-ready dict."""
        return {
            "id": self.id,
            "group": self.group,
            "skill": float(self.skill),
            "traits": self.traits.to_dict(),
        }

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["id"]), str(d["group"]), float(d["skill"]), Traits.from_dict(d["traits"]))


@dataclass
class Population:
    """The participants of a study.

    Attributes
    ----------
    participants : list of Participant
        Individuals first, then the general novices, then the expert(s).
    seed : int or None
        Seed it was drawn from.
    pacing : dict
        ``{"dt": ..., "speed": ...}`` the delays assume (see :func:`delay_steps`).
    """

    participants: list
    seed: int | None = None
    pacing: dict = field(default_factory=lambda: {"dt": PAPER_DT, "speed": PAPER_SPEED})

    def __post_init__(self):
        ids = [p.id for p in self.participants]
        if len(set(ids)) != len(ids):
            raise ArgumentError(f"participant ids must be unique, got {ids}")

    def __len__(self):
        return len(self.participants)

    def __iter__(self):
        return iter(self.participants)

    def __getitem__(self, pid):
        for p in self.participants:
            if p.id == pid:
                return p
        raise KeyError(f"no participant {pid!r}; ids: {self.ids}")

    @property
    def ids(self):
        """All participant ids, in order."""
        return [p.id for p in self.participants]

    def group(self, name):
        """The participants of one group (``"individual"``, ``"general"``, ``"expert"``)."""
        if name not in GROUPS:
            raise ArgumentError(f"group must be one of {GROUPS}, got {name!r}")
        return [p for p in self.participants if p.group == name]

    @property
    def individuals(self):
        return self.group("individual")

    @property
    def general(self):
        return self.group("general")

    @property
    def expert(self):
        """The (first) expert."""
        return self.group("expert")[0]

    def to_dict(self):
        """JSON-ready dict."""
        return {
            "seed": self.seed,
            "pacing": dict(self.pacing),
            "participants": [p.to_dict() for p in self.participants],
        }

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`."""
        return cls(
            [Participant.from_dict(p) for p in d["participants"]],
            d.get("seed"),
            dict(d.get("pacing", {"dt": PAPER_DT, "speed": PAPER_SPEED})),
        )


# Trait ranges from a novice (skill 0) to a skilled pilot (skill 1), each jittered per person.
# Reaction delays follow the visual reaction times of the manual-control literature
# (0.2-0.4 s); remnant, stickiness and bursts shrink and gain rises toward 1 with skill. The
# burst, gain, sticky, noise and learning values are calibrated to the paper's user-alone
# evidence (see "Calibration of the population" in the module docstring); skill 1 is the
# best of the study's novices, not an expert.
_NOVICE = dict(
    delay_s=0.40,
    noise=0.30,
    sticky=0.50,
    burst_rate=0.07,
    burst_length=12.0,
    gain=0.65,
    saturation=0.80,
    learning_trials=12.0,
    plateau=0.90,
)
_SKILLED = dict(
    delay_s=0.20,
    noise=0.10,
    sticky=0.20,
    burst_rate=0.02,
    burst_length=10.0,
    gain=1.00,
    saturation=1.00,
    learning_trials=4.0,
    plateau=0.60,
)
_EXPERT_DELAY_S = 0.18
_EXPERT = dict(
    noise=0.03,
    sticky=0.02,
    burst_rate=0.0005,
    burst_length=3.0,
    gain=1.0,
    saturation=1.0,
    learning_trials=1.0,
    plateau=1.0,
)
DEAD_ZONE = 0.05  # a gamepad driver's typical stick dead zone


def _draw_traits(skill, rng, dt, speed):
    """Traits of a person of the given skill, with log-normal jitter on each trait."""
    lerp = {k: _NOVICE[k] + (_SKILLED[k] - _NOVICE[k]) * skill for k in _NOVICE}
    jit = np.exp(rng.normal(0.0, 0.2, size=7))
    delay_s = float(np.clip(lerp["delay_s"] + rng.normal(0.0, 0.03), 0.12, 0.6))
    return Traits(
        delay=delay_steps(delay_s, dt, speed),
        noise=float(lerp["noise"] * jit[0]),
        sticky=float(min(lerp["sticky"] * jit[1], 0.9)),
        burst_rate=float(lerp["burst_rate"] * jit[2]),
        burst_length=float(max(lerp["burst_length"] * jit[3], 1.0)),
        gain=float(lerp["gain"] * np.exp(rng.normal(0.0, 0.15))),
        dead_zone=DEAD_ZONE,
        saturation=float(np.clip(lerp["saturation"] + rng.normal(0.0, 0.03), 0.6, 1.0)),
        learning_trials=float(lerp["learning_trials"] * jit[4]),
        plateau=float(np.clip(lerp["plateau"] * jit[5], 0.05, 1.0)),
    )


def make_population(seed, n=16, n_general=3, *, dt=PAPER_DT, speed=PAPER_SPEED):
    """Draw a study population from one seed.

    ``n`` individuals ``P01``... with skills stratified over [0.15, 0.85] (one per stratum of
    width 0.7 / n, in a random order, so every population spans weak to good pilots),
    ``n_general`` novices ``G1``... with skills in [0, 0.15], and one expert ``E1`` (short
    delay, little remnant, no bursts to speak of, no further learning).

    Parameters
    ----------
    seed : int
        Seed of everything drawn.
    n : int
        Individuals (the paper: 16).
    n_general : int
        Novices for the General model (the paper: 3).
    dt, speed : float
        Pacing the delays assume (see :func:`delay_steps`).

    Returns
    -------
    Population
    """
    check_scalar(seed, "seed", low=0, integer=True)
    check_scalar(n, "n", low=1, integer=True)
    check_scalar(n_general, "n_general", low=0, integer=True)
    ss_ind, ss_gen = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(ss_ind)
    skills = 0.15 + 0.7 * (rng.permutation(n) + rng.random(n)) / n
    people = []
    for i, child in enumerate(ss_ind.spawn(n)):
        s = float(skills[i])
        traits = _draw_traits(s, np.random.default_rng(child), dt, speed)
        people.append(Participant(f"P{i + 1:02d}", "individual", s, traits))
    for i, r in enumerate(map(np.random.default_rng, ss_gen.spawn(n_general))):
        s = float(0.15 * r.random())
        people.append(Participant(f"G{i + 1}", "general", s, _draw_traits(s, r, dt, speed)))
    expert = Traits(delay=delay_steps(_EXPERT_DELAY_S, dt, speed), dead_zone=DEAD_ZONE, **_EXPERT)
    people.append(Participant("E1", "expert", 1.0, expert))
    return Population(people, int(seed), {"dt": float(dt), "speed": float(speed)})
