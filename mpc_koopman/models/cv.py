"""Choosing a model by k-fold cross-validation over held-out trajectories, on the error that
matters to a predictive controller: the multi-step (open-loop) prediction error.

The episodes are dealt into ``k`` folds (whole trajectories, shuffled by a seed); each
candidate (form, basis spec, ridge, delays) is fitted on k - 1 folds and scored on the
held-out one by :func:`multi_step_error`: the relative RMS error of ``horizon``-step
open-loop predictions from windows along each held-out trajectory (each state divided by its
spread in the held-out data; the windows start from the step of the most delays among the
candidates, so that all are scored on the same windows), the same horizon the MPC plans
over. A model whose prediction leaves the float range, or that cannot be fitted on a fold,
scores ``inf``. The candidate of least mean
error is chosen; :func:`cross_validate` returns the whole table.

A fold's score is that pooled RMS error (``aggregate="rms"``), which one window whose
prediction diverges makes ``inf``, or the median of its windows' errors
(:func:`window_errors`; ``aggregate="median"``), which a diverging window moves by one rank
only: a model that predicts well on most windows of data it has and diverges on a few where
it has little is not ruled out by those few.

The folds need not be random episodes: with ``groups`` (a label per episode, e.g. its
pilot) whole groups are held out together, so that each candidate is scored on pilots it
was not fitted on; with ``validation`` each candidate is fitted on all the episodes and
scored on other data sets (e.g. the pilots who will fly the model), one fold each.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError, MPCKoopmanError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.models.delay import MAX_DELAYS, embed, embedded_size
from mpc_koopman.models.edmd import check_episodes
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.shrink import fit_toward_linear

__all__ = ["Candidate", "CVRow", "CVResult", "multi_step_error", "window_errors",
           "cross_validate", "default_candidates", "RIDGES", "DELAYS", "RULES", "AGGREGATES",
           "SPLITS"]

#: The ridges of :func:`default_candidates`.
RIDGES = (0.0, 1e-6, 1e-3)
#: The numbers of time delays of :func:`default_candidates`.
DELAYS = (1, 2)


@dataclass(frozen=True)
class Candidate:
    """One model to score: ``form`` (``"ltv"``: EDMD's nonlinear model, what the joint form
    linearises; ``"lifted"``), ``basis`` spec, ``ridge``, time ``delays``
    (:mod:`~mpc_koopman.models.delay`), ``shrink``: the weight of the nonlinear features'
    shrinkage toward the linear model (:func:`~mpc_koopman.models.shrink.fit_toward_linear`;
    the ``ltv`` form without delays only; 0: none)."""

    basis: str
    ridge: float = 0.0
    form: str = "ltv"
    delays: int = 0
    shrink: float = 0.0

    @property
    def label(self) -> str:
        lag = f" delays={self.delays}" if self.delays else ""
        toward = f" shrink={self.shrink:g}" if self.shrink else ""
        return f"{self.form} {self.basis}{lag} ridge={self.ridge:g}{toward}"


@dataclass(frozen=True)
class CVRow:
    """A candidate's held-out errors, one per fold, their mean and standard deviation."""

    candidate: Candidate
    errors: tuple[float, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.errors))

    @property
    def sd(self) -> float:
        finite = np.isfinite(self.errors).all()
        return float(np.std(self.errors)) if finite else math.inf


@dataclass(frozen=True)
class CVResult:
    """``rows`` sorted by mean error (best first; of equal errors the first given), ``k``
    folds, ``horizon`` steps, ``rule`` and the row it ``chosen``, the folds' score
    ``aggregate``, the folds' ``split`` (one of :data:`SPLITS`: random ``"episodes"``,
    whole ``"groups"``, ``"validation"`` sets; :func:`cross_validate`)."""

    rows: tuple[CVRow, ...]
    k: int
    horizon: int
    rule: str = "min"
    chosen: int = 0
    aggregate: str = "rms"
    split: str = "episodes"

    @property
    def best(self) -> Candidate:
        return self.rows[self.chosen].candidate

    def without_delays(self, nx: int, nu: int) -> CVResult:
        """This result choosing, by its rule, among the candidates without delays only (a
        model of the state alone, as the joint form's is); nx, nu: the data's widths.

        Raises
        ------
        ArgumentError
            No candidate without delays predicts finitely.
        """
        among = [i for i, r in enumerate(self.rows)
                 if not r.candidate.delays and math.isfinite(r.mean)]
        if not among:
            raise ArgumentError(f"no candidate without delays predicts finitely over "
                                f"{self.horizon} steps in every one of the {self.k} folds")
        chosen = _choose(self.rows, among, self.rule, self.k, nx, nu)
        return dataclasses.replace(self, chosen=chosen)

    def table(self) -> str:
        """The table chosen from, as text (one row a candidate, the chosen one marked)."""
        rule = "" if self.rule == "min" else ", the smallest within one standard error"
        score = ("relative RMS on held-out trajectories" if self.aggregate == "rms" else
                 "median over the held-out windows of their relative RMS")
        folds = {"episodes": f"{self.k}-fold cross-validation",
                 "groups": f"{self.k}-fold cross-validation over held-out groups",
                 "validation": f"fitted on all, scored on {self.k} validation sets"}
        lines = [f"{folds[self.split]}, {self.horizon}-step prediction error "
                 f"({score}){rule}",
                 f"  {'candidate':62s} {'mean':>9s} {'sd':>9s}"]
        for i, r in enumerate(self.rows):
            mark = "*" if i == self.chosen else " "
            lines.append(f"{mark} {r.candidate.label[:62]:62s} {r.mean:9.4g} {r.sd:9.3g}")
        return "\n".join(lines)


#: The rules of choice of :func:`cross_validate`.
RULES = ("min", "1se")
#: The scores of a fold of :func:`cross_validate` (module docstring).
AGGREGATES = ("rms", "median")
#: The folds of :func:`cross_validate`: random episodes, whole groups, validation sets.
SPLITS = ("episodes", "groups", "validation")


def multi_step_error(model: Any, episodes: Sequence[tuple[Any, Any]], horizon: int = 30,
                     stride: int | None = None, start: int = 0) -> float:
    """Relative RMS error of ``horizon``-step open-loop predictions of ``model`` (with
    ``rollout(x0, U) -> X``: a KoopmanModel or a LiftedModel) on
    ``episodes`` (module docstring), windows every ``stride`` steps (default ``horizon``)
    from step ``start`` on (a model with delays needs ``start`` >= its delays: its windows
    start from the embedded state of the episode's own history, and only the measured
    state is scored); ``inf`` where a prediction leaves the float range."""
    total, count = 0.0, 0
    for err in _scaled_errors(model, episodes, horizon, stride, start):
        if err is None:
            return math.inf
        with np.errstate(over="ignore"):  # (an error that overflows squared: inf)
            total += float((err**2).sum())
        count += err.size
    return math.sqrt(total / max(count, 1))


def window_errors(model: Any, episodes: Sequence[tuple[Any, Any]], horizon: int = 30,
                  stride: int | None = None, start: int = 0) -> np.ndarray:
    """The relative RMS error of each ``horizon``-step open-loop prediction window of
    ``model`` on ``episodes``, (n_windows,): the windows, scaling and delays of
    :func:`multi_step_error` (whose pooled error this splits by window), ``inf`` for a
    window whose prediction leaves the float range or cannot be made."""
    out = []
    for err in _scaled_errors(model, episodes, horizon, stride, start):
        with np.errstate(all="ignore"):
            out.append(math.inf if err is None else math.sqrt(float(np.mean(err**2))))
    return np.asarray(out, dtype=float)


def _scaled_errors(model, episodes, horizon, stride, start):
    """Per window of :func:`multi_step_error`, in order: its prediction errors (steps, nx)
    divided by the episodes' spread per state, or None where the prediction cannot be made
    or is not finite."""
    pairs, nx, _ = check_episodes(episodes)
    stride = horizon if stride is None else stride
    k = int(getattr(model, "delays", 0))
    if start < k:
        raise ArgumentError(f"a model with delays = {k} is scored from step {k} on, got "
                            f"start = {start}")
    spread = np.concatenate([X for X, _ in pairs]).std(axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    for X, U in pairs:
        for t0 in range(start, max(start + 1, len(U) - horizon + 1), stride):
            steps = min(horizon, len(U) - t0)
            if steps < 1:
                continue
            x0 = embed(X[t0 - k : t0 + 1], U[t0 - k : t0], k)[0] if k else X[t0]
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    P = model.rollout(x0, U[t0 : t0 + steps])[:, :nx]
                except (MPCKoopmanError, ArithmeticError):
                    yield None
                    continue
                err = (P[1:] - X[t0 + 1 : t0 + 1 + steps]) / spread
            yield err if np.isfinite(err).all() else None


def default_candidates(nx: int, nu: int, form: str = "ltv",
                       extra: Sequence[str] = (), delays: Sequence[int] = DELAYS
                       ) -> list[Candidate]:
    """The default grid: the linear basis, polynomials of degree 2 and 3, thin-plate RBFs
    of 10, 30 and 60 centres and Gaussian RBFs of 30 centres of width 0.5, 1 and 2 (on
    [x, u] for ``ltv``, on x for ``lifted``; the polynomials only while they stay small),
    and the specs of ``extra`` (e.g. a task's ``ltv_basis``), each with the ridges of
    :data:`RIDGES`; then the linear basis, the quadratic (while small) and the thin-plate
    RBFs of 30 centres on the embedded state of each number of ``delays`` (> 0; default
    :data:`DELAYS`), with the same ridges."""
    from mpc_koopman.models.basis import n_monomials

    d = nx + nu if form == "ltv" else nx
    bases = ["linear"] + [f"poly:degree={k}" for k in (2, 3) if n_monomials(d, k) <= 200]
    bases += [f"rbf:n_centers={n},kind=thinplate" for n in (10, 30, 60)]
    bases += [f"rbf:n_centers=30,kind=gauss,width={w}" for w in (0.5, 1.0, 2.0)]
    bases += [b for b in extra if b not in bases]
    out = [Candidate(b, r, form) for b in bases for r in RIDGES]
    for k in (int(check_scalar(k, "delays", low=1, high=MAX_DELAYS, integer=True))
              for k in delays):
        dk = embedded_size(k, nx, nu) + (nu if form == "ltv" else 0)
        lagged = ["linear"] + (["poly:degree=2"] if n_monomials(dk, 2) <= 200 else [])
        lagged += ["rbf:n_centers=30,kind=thinplate"]
        out += [Candidate(b, r, form, k) for b in lagged for r in RIDGES]
    return out


def cross_validate(episodes: Sequence[tuple[Any, Any]], candidates: Sequence[Candidate],
                   k: int = 5, horizon: int = 30, dt: float = 1.0, seed: int = 0,
                   rule: str = "min", aggregate: str = "rms",
                   groups: Sequence[Hashable] | None = None,
                   validation: Sequence[Sequence[tuple[Any, Any]]] | None = None) -> CVResult:
    """Score every candidate by k-fold cross-validation over whole episodes, whole groups
    of them, or on validation sets (module docstring).

    Parameters
    ----------
    episodes : list of (X (T+1, nx), U (T, nu))
        At least ``k`` of them (without ``groups`` or ``validation``).
    candidates : list of Candidate
    k : int
        Folds, >= 2 (ignored with ``validation``: one fold a set).
    horizon : int
        Steps of the open-loop predictions scored, >= 1.
    dt : float
        Seconds per step of the models.
    seed : int
        Of the shuffle that deals the episodes (or the groups) into folds.
    rule : {"min", "1se"}
        The choice: ``"min"`` the least mean error; ``"1se"`` the smallest model (fewest
        features on the data's widths, then the largest ridge) whose mean error is within
        one standard error (sd / sqrt(k)) of the least: of models that predict alike
        within the folds' scatter, the one with least to overfit (the true order of a
        system where richer models only fit noise).
    aggregate : {"rms", "median"}
        A fold's score (module docstring): the pooled RMS error of its windows
        (:func:`multi_step_error`), or their median (:func:`window_errors`; finite unless
        half or more of the fold's windows diverge).
    groups : sequence of hashable, optional
        A label per episode (e.g. its pilot): the distinct labels, shuffled by ``seed``,
        are dealt into ``k`` folds, and a fold holds out every episode of its labels
        (at least ``k`` distinct labels).
    validation : list of lists of (X (T+1, nx), U (T, nu)), optional
        Data sets (e.g. one per pilot) of the episodes' widths: each candidate is fitted
        once on all ``episodes`` and scored on each set, one fold a set. Not with
        ``groups``.

    Raises
    ------
    ArgumentError
        Fewer episodes (or groups) than folds, no candidate, a bad ``k``, ``horizon``,
        ``rule`` or ``aggregate``, ``groups`` of another length than the episodes, both
        ``groups`` and ``validation``, an empty ``validation`` or one of other widths, a
        ``shrink`` on a lifted or delayed candidate; no candidate whose score is finite in
        every fold.
    """
    pairs, nx, nu = check_episodes(episodes)
    if rule not in RULES:
        raise ArgumentError(f"rule must be one of {RULES}, got {rule!r:.40}")
    if aggregate not in AGGREGATES:
        raise ArgumentError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r:.40}")
    horizon = int(check_scalar(horizon, "horizon", low=1, integer=True))
    if not candidates:
        raise ArgumentError("cross-validation needs at least one candidate")
    if any(c.shrink and (c.form != "ltv" or c.delays) for c in candidates):
        raise ArgumentError("a candidate's shrink needs the ltv form without delays")
    if groups is not None and validation is not None:
        raise ArgumentError("cross-validation takes groups or validation sets, not both")
    start = max(c.delays for c in candidates)  # the same windows for every candidate
    # each fold: the indices of its training episodes (None: all of them), its test data
    splits: list[tuple[list[int] | None, list[tuple[Any, Any]]]]
    if validation is not None:
        if not validation:
            raise ArgumentError("cross-validation on validation sets needs at least one")
        splits = []
        for held in validation:
            test, tx, tu = check_episodes(held)
            if (tx, tu) != (nx, nu):
                raise ArgumentError(f"a validation set has {tx} states and {tu} inputs, "
                                    f"the episodes {nx} and {nu}")
            splits.append((None, test))
        k, split = len(splits), "validation"
    else:
        k = int(check_scalar(k, "k", low=2, integer=True))
        if groups is None:
            units, split = [[i] for i in range(len(pairs))], "episodes"
        else:
            labels = list(groups)
            if len(labels) != len(pairs):
                raise ArgumentError(f"groups must give a label per episode: {len(labels)} "
                                    f"labels for {len(pairs)} episodes")
            distinct = list(dict.fromkeys(labels))
            units = [[i for i, g in enumerate(labels) if g == d] for d in distinct]
            split = "groups"
        if len(units) < k:
            what = "episodes" if groups is None else "groups"
            raise ArgumentError(f"cross-validation with k = {k} folds needs at least {k} "
                                f"{what}, got {len(units)}")
        order = np.random.default_rng(seed).permutation(len(units))
        splits = []
        for i in range(k):
            out = {j for u in order[i::k] for j in units[u]}
            splits.append(([j for u in order for j in units[u] if j not in out],
                           [pairs[j] for u in order[i::k] for j in units[u]]))
    rows = []
    for cand in candidates:
        errors, whole = [], None  # (whole: the fit on all the episodes, made once)
        for train, test in splits:
            try:
                if train is None:
                    whole = _fit(cand, pairs, dt) if whole is None else whole
                    model = whole
                else:
                    model = _fit(cand, [pairs[j] for j in train], dt)
                errors.append(multi_step_error(model, test, horizon, start=start)
                              if aggregate == "rms" else
                              float(np.median(window_errors(model, test, horizon,
                                                            start=start))))
            except (MPCKoopmanError, np.linalg.LinAlgError):
                errors.append(math.inf)
        rows.append(CVRow(cand, tuple(errors)))
    rows.sort(key=lambda r: r.mean)  # (stable: of equal errors, the first given)
    if not math.isfinite(rows[0].mean):
        raise ArgumentError(f"no candidate predicts finitely over {horizon} steps in every "
                            f"one of the {k} folds: try other bases or more data")
    chosen = _choose(rows, range(len(rows)), rule, k, nx, nu)
    return CVResult(tuple(rows), k, horizon, rule, chosen, aggregate, split)


def _fit(cand: Candidate, train: list[tuple[Any, Any]], dt: float) -> Any:
    """Candidate ``cand``'s model fitted on the episodes ``train``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if cand.shrink:
            return fit_toward_linear(train, cand.basis, cand.shrink, ridge=cand.ridge, dt=dt)
        return fit_model(train, cand.form, basis=cand.basis, ridge=cand.ridge, dt=dt,
                         delays=cand.delays)


def _choose(rows: Sequence[CVRow], among: Iterable[int], rule: str, k: int, nx: int,
            nu: int) -> int:
    """The index of the row ``rule`` chooses of ``rows`` (sorted by mean error) among the
    indices ``among`` (:func:`cross_validate`'s rules; k folds, data of nx states, nu inputs)."""
    among = list(among)
    best = among[0]
    if rule == "1se" and math.isfinite(rows[best].mean):
        limit = rows[best].mean + rows[best].sd / math.sqrt(k)
        near = [i for i in among if rows[i].mean <= limit]
        best = min(near, key=lambda i: (_size(rows[i].candidate, nx, nu),
                                        -rows[i].candidate.ridge, i))
    return best


def _size(c: Candidate, nx: int, nu: int) -> int:
    """The features of candidate ``c`` on the widths of the data (its embedded state's with
    delays; [x, u] for the ``ltv`` form)."""
    from mpc_koopman.models.basis import get as get_basis

    d = embedded_size(c.delays, nx, nu) + (nu if c.form != "lifted" else 0)
    return get_basis(c.basis).n_features_for(d)
