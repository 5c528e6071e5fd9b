"""The paper's protocol as data: counterbalanced orders, seeds, and the study's options.

Protocol per participant: training trials until ``streak`` successes in a row (or
``max_training`` trials), then ``observed`` trials whose data train the participant's own
(Individual) model, then the four paradigms of ``trials`` trials each, in the order of the
participant's row of a balanced Latin square. The General model is learned from the
observed trials of the ``general`` novices, the Expert model from the expert's.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import solvers
from mpc_koopman.control.mpc import check_size
from mpc_koopman.control.mpc.engine import require_solver
from mpc_koopman.control.mpc.formulation import check_horizon
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import content_digest
from mpc_koopman.core.task import Task
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.models.basis import get as get_basis
from mpc_koopman.models.delay import check_delays, embedded_size
from mpc_koopman.models.edmd import MAX_RIDGE
from mpc_koopman.pilots import Traits, fix_traits, population_spec
from mpc_koopman.pilots.spec import check_least_able
from mpc_koopman.rollout import PARADIGMS
from mpc_koopman.shared.gates import HalfPlane
from mpc_koopman.shared.gates import get as get_gate
from mpc_koopman.shared.safety import check_safe_set
from mpc_koopman.study.families import flown_pilot, one_spelling, pilot_family
from mpc_koopman.study.trial import make_gate

__all__ = [
    "MODEL_GROUPS", "StudyConfig", "latin_square", "paradigm_order", "trial_seed", "MAX_COUNT"
]

#: Paradigm -> whose observed trials train its model (None: the participant's own).
MODEL_GROUPS = {"individual": None, "general": "general", "expert": "expert"}

#: Largest count a study takes (participants, trials per block, training trials, ...).
MAX_COUNT = 1000
#: The most folds of a study's ``cv``.
MAX_CV_FOLDS = 20


def latin_square(n: int) -> np.ndarray:
    """A balanced (Williams) Latin square for even ``n``: (n, n) array of condition indices.

    Every condition appears once in each row and each column, and every ordered pair of
    conditions is adjacent exactly once, so first-order carry-over effects balance out.
    """
    n = check_scalar(n, "n", low=2, integer=True)
    if n % 2:
        raise ArgumentError(f"a balanced Latin square needs an even n, got {n}")
    first = [0]
    for k in range(1, n):  # 0, 1, n-1, 2, n-2, ...
        first.append((k + 1) // 2 if k % 2 else n - k // 2)
    return np.array([[(c + r) % n for c in first] for r in range(n)])


def paradigm_order(index: int) -> list[str]:
    """The paradigm order of the ``index``-th participant (0-based): a Latin-square row."""
    return [PARADIGMS[i] for i in latin_square(len(PARADIGMS))[index % len(PARADIGMS)]]


def trial_seed(study_seed: int, participant: str, phase: str, paradigm: str, trial: int
               ) -> int:
    """A 32-bit seed determined by the study seed and the trial's identity (not by the order
    in which workers happen to run trials)."""
    words = [int(study_seed)] + [zlib.crc32(s.encode()) for s in (participant, phase, paradigm)]
    seq = np.random.SeedSequence(words + [int(trial)])
    return int(seq.generate_state(1)[0])


@dataclass
class StudyConfig:
    """Options of a study (all JSON-serialisable; saved beside the results).

    Attributes
    ----------
    participants : int
        Individuals taking part in the paradigms (the paper: 16).
    trials : int
        Trials per paradigm block (the paper: 10).
    observed : int
        Observed trials that train the Individual model (the paper: 10).
    general : int
        Novices whose data make the General model (the paper: 3).
    streak, max_training : int
        Training ends after ``streak`` successes in a row or ``max_training`` trials.
    seed : int
    gate : str
        Gate spec (``"half-plane"``, ``"magnitude:delta=0.3"``, ...).
    actuator_aware : bool
        Compare inputs through the actuators' dead zones in the gate. Off by default: the
        paper compared raw signs, and with its LQR the stricter actuator-aware gate blocks
        more of the users' side-engine firings (its effect on success: docs/pilots.md); both
        agreements are in ``trials.csv``.
    controller : {"lqr", "mpc"}
    solver : str
        QP back end of the MPC.
    horizon : int
        MPC horizon in steps.
    basis : str
        EDMD basis spec.
    form : {"joint", "lifted", "ltv"}
        The model: EDMD on the joint state [x, u], linearised at the goal (the paper); the
        lifted (Korda-Mezic) predictor with the basis on x, controlled by the lifted MPC
        (:mod:`~mpc_koopman.models.lifted`); or EDMD's nonlinear model re-linearised along the plan
        at every step (:mod:`~mpc_koopman.control.mpc.ltv`). The last two need ``controller``
        ``"mpc"``.
    ridge : float
        EDMD ridge.
    scenario : str
        Scenario package under ``scenarios``.
    population : str
        The pilot population: a name of :func:`~mpc_koopman.pilots.population_names` (default
        ``"calibrated"``) or a TOML file (see :mod:`~mpc_koopman.pilots.spec`).
    traits : dict
        Trait values fixed for every individual and novice (a sweep's grid point; see
        :func:`~mpc_koopman.pilots.make_population`); empty: as drawn.
    pilot : str
        The base-pilot family (:mod:`~mpc_koopman.pilots.families`: ``"heuristic"``,
        ``"crossover"``, ``"cloned"``, with options as ``"crossover:wc=2.5"``); empty: the
        one the population file names, else the scenario's heuristic pilot.
    online : bool
        Learning while flying (:mod:`~mpc_koopman.study.online`): each shared-control block's
        model learns every trial flown in it (recursive least squares) and the next trial's
        controller is built on the updated model, in every form.
    forgetting : float
        The recursion's forgetting factor per transition, in (0, 1] (1: none); with
        ``online`` only.
    task_file : str
        The task file of a ``gym:ID`` or ``module:factory`` scenario (``--task``; an absolute
        path), empty: the scenario's own task.
    demos : str
        The demonstrations whose cloned pilot flies instead of the scenario's heuristic one
        (``--demos``; an absolute path), empty: none. Both enter the digest by their content,
        so a resume on another or an edited file is another study. ``pilot``
        ``cloned:demos=P,method=nearest``, the family ``--demos P`` stands for, is recorded
        as ``demos`` P (so either spelling resumes the other).
    delays : int
        Time-delay observables (:mod:`~mpc_koopman.models.delay`) of the lifted and ltv
        forms' models: each fitted on its state stacked with the last ``delays`` states and
        inputs, its MPC keeping that history; in [0, ``MAX_DELAYS``], 0: none. Not with the
        joint or switched form (their controllers keep no history), nor with ``online``.
    cv : int
        Model selection per fit: with ``cv`` >= 2, each model the study fits (each
        Individual's, each group's) takes ``basis`` or the linear basis, whichever predicts
        its own data better 30 steps ahead in ``cv``-fold cross-validation over its
        episodes (:func:`~mpc_koopman.study.runner.chosen_basis`; with the ``ltv`` form and
        no delays, ``basis`` shrunk toward the linear model by the weight that predicts
        best, :mod:`~mpc_koopman.models.shrink`, on held-out pilots for the group models:
        the General's by leave-pilots-out folds, the Expert's on the participants'
        observed trials); 0: ``basis`` always. For
        a nonlinear basis fitted on too little data, whose predictions diverge off it. Not
        with the linear basis (nothing to choose), the switched form or ``online``.
    """

    participants: int = 16
    trials: int = 10
    observed: int = 10
    general: int = 3
    streak: int = 3
    max_training: int = 15
    seed: int = 0
    gate: str = HalfPlane.name
    actuator_aware: bool = False
    controller: str = "lqr"
    solver: str = "daqp"
    horizon: int = 30
    basis: str = "linear"
    form: str = "joint"
    ridge: float = 0.0
    scenario: str = "lunar_lander"
    population: str = "calibrated"
    pilot: str = ""
    traits: dict = field(default_factory=dict)
    online: bool = False
    forgetting: float = 1.0
    task_file: str = ""
    demos: str = ""
    delays: int = 0
    cv: int = 0

    def __post_init__(self) -> None:
        for name in ("participants", "trials", "observed", "streak", "max_training", "general"):
            check_scalar(getattr(self, name), name, low=1, high=MAX_COUNT, integer=True)
        check_horizon(self.horizon)
        check_scalar(self.seed, "seed", low=0, high=2**63 - 1, integer=True)
        check_scalar(self.ridge, "ridge", low=0.0, high=MAX_RIDGE)
        check_scalar(self.forgetting, "forgetting", low=0.0, high=1.0, low_inclusive=False)
        for name in ("actuator_aware", "online"):
            if not isinstance(getattr(self, name), bool):
                raise ArgumentError(f"{name} must be True or False, got {getattr(self, name)!r}")
        for name in ("gate", "solver", "basis", "scenario", "population", "pilot",
                     "task_file", "demos"):
            if not isinstance(getattr(self, name), str):
                raise ArgumentError(f"{name} must be a string, got {getattr(self, name)!r}")
        # --pilot cloned:demos=P,method=nearest is --demos P: one study, recorded as the latter
        self.pilot, self.demos = one_spelling(self.pilot, self.demos, self.population)
        for name in ("task_file", "demos"):
            path = getattr(self, name)
            if path and not (Path(path).is_file() or (name == "demos" and Path(path).is_dir())):
                what = "file" if name == "task_file" else "file or folder"
                raise ArgumentError(f"{name}: no such {what}: {path}")
        if self.controller not in ("lqr", "mpc"):
            raise ArgumentError(f"controller must be 'lqr' or 'mpc', got {self.controller!r}")
        if self.form not in ("joint", "lifted", "ltv", "switched"):
            raise ArgumentError(f"form must be 'joint', 'lifted', 'ltv' or 'switched', got "
                                f"{self.form!r}")
        if self.form == "switched" and self.online:
            raise ArgumentError("the switched form has no recursive update: use it without "
                                "online")
        if self.form not in ("joint", "switched") and self.controller != "mpc":
            raise ArgumentError(f"the {self.form} form is controlled by an MPC (the lifted MPC, "
                                f"the re-linearised MPC): use controller 'mpc' with form "
                                f"'{self.form}'")
        self.delays = check_delays(self.delays)
        if self.delays and self.form in ("joint", "switched"):
            raise ArgumentError(f"delays {self.delays}: the {self.form} form's controller keeps "
                                "no history; use form 'lifted' or 'ltv' with delays")
        if self.delays and self.online:
            raise ArgumentError(f"delays {self.delays}: learning while flying takes no delays; "
                                "use delays without online")
        check_scalar(self.cv, "cv", low=0, high=MAX_CV_FOLDS, integer=True)
        if self.cv == 1:
            raise ArgumentError("cv 1: cross-validation needs at least 2 folds (0: none)")
        if self.cv and (self.basis == "linear" or self.form == "switched" or self.online):
            why = ("the linear basis leaves nothing to choose" if self.basis == "linear" else
                   f"the {self.form} form takes its basis as given" if not self.online else
                   "learning while flying keeps its first model's basis")
            raise ArgumentError(f"cv {self.cv} chooses between --basis and the linear basis: "
                                f"{why}")
        if self.forgetting != 1.0 and not self.online:
            raise ArgumentError(f"forgetting {self.forgetting:g} is the factor of learning "
                                "while flying: use it with online")
        # Fail before any trial is flown, not when the first shared-control block starts.
        get_gate(self.gate)
        get_basis(self.basis)
        spec = population_spec(self.population)
        pilot_family(self.pilot, self.population)  # an unknown family: refused here
        if not isinstance(self.traits, dict):
            raise ArgumentError(f"traits must be a dict, got {self.traits!r}")
        fix_traits(Traits(), self.traits)
        check_least_able(spec, self.traits)
        require_solver(self.solver)  # checked with the LQR too: a typo is a typo

    def check_task(self, task: Task, *, synthetic: bool = True) -> None:
        """Refuse, before any trial is flown, options that the task's sizes make impossible:
        a basis too large for the joint state, a gate whose dead zones do not fit the
        inputs, a gate that needs the states (a safety filter) on a scenario without a safe
        set (or with one of another state size), an MPC whose QP would not fit in memory;
        with ``synthetic`` (the study's own participants fly: study, sweep, power), a base
        pilot the scenario cannot give (a ``gym:ID`` scenario without demonstrations). A
        person at the controls (play, session, serve) needs no pilot: ``synthetic=False``."""
        nx = embedded_size(self.delays, task.nx, task.nu)  # (the state with its history)
        get_basis(self.basis).check_dimension(nx + (task.nu if self.form == "joint" else 0))
        if self.form == "switched":  # (the task's modes: a task file's [modes])
            from mpc_koopman.models.switched import mode_rule

            mode_rule(task)
        gate = make_gate(task, self)
        gate.check_nu(task.nu)
        if synthetic:
            family = pilot_family(self.pilot, self.population)
            if self.demos and getattr(family, "demos", ""):
                raise ArgumentError(f"--demos {self.demos} and --pilot {self.pilot} each name "
                                    "the demonstrations of the pilot: give one of them")
            pilot_family(self.flown_pilot(), self.population).check_task(task)
        if getattr(gate, "needs_state", False):
            if task.safe_set is None:
                raise ArgumentError(f"the {gate.name} gate needs the scenario's safe set, and "
                                    f"scenario {task.name!r} defines none (Task.safe_set): "
                                    "choose a gate that needs no states")
            check_safe_set(task.safe_set, task.nx)
            if self.form != "joint":  # (StateGate.bind needs x+ = A x + B u + c on the states)
                raise ArgumentError(f"the {gate.name} gate binds to a linear model of the "
                                    f"states, and --form {self.form} has none: use --form "
                                    "joint or a gate that needs no states")
        if self.controller == "mpc":
            dense = solvers.get(self.solver).holds_dense
            check_size(task.nx, task.nu, self.horizon, dense=dense)

    def flown_pilot(self) -> str:
        """The family spec the study's base pilot is made by (``pilot``, or the clone of
        ``demos`` where the scenario's own pilot would fly;
        :func:`~mpc_koopman.study.families.flown_pilot`)."""
        return flown_pilot(self.pilot, self.demos, self.population)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def digest(self) -> str:
        """A short hash of the options: every trial file of a study carries it, so a resume
        never takes a file flown under other options for one of its own. A population other
        than the calibrated one (every study's before populations could be chosen) enters
        by its content, so an edited population file is another study."""
        options = self.to_dict()
        if not self.traits:
            del options["traits"]
        if self.form == "joint":  # (every study's before the lifted form existed)
            del options["form"]
        if not self.online:  # (every study's before learning while flying)
            del options["online"], options["forgetting"]
        if not self.delays:  # (every study's before time delays)
            del options["delays"]
        else:  # (the history at the reference's rest and its steady input: since a2db29e)
            options["delay_rest"] = "steady"
        if not self.cv:  # (every study's before model selection)
            del options["cv"]
        elif self.form == "ltv" and not self.delays:  # (its folds: held-out pilots)
            options["cv_rule"] = "shrink-heldout"
        family = pilot_family(self.pilot, self.population)
        if family != pilot_family("", self.population):  # (the population's or heuristic)
            options["pilot"] = family.spec
        else:
            del options["pilot"]
        if self.population == "calibrated":
            del options["population"]
        else:
            options["population"] = population_spec(self.population).digest()
        for name in ("task_file", "demos"):  # (every study's before other systems)
            if options[name]:
                options[name] = content_digest(options[name])
            else:
                del options[name]
        text = json.dumps(options, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]
