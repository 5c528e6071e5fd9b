"""Choosing a model by k-fold cross-validation over held-out trajectories, on the error that
matters to a predictive controller: the multi-step (open-loop) prediction error.

The episodes are dealt into ``k`` folds (whole trajectories, shuffled by a seed); each
candidate (form, basis spec, ridge) is fitted on k - 1 folds and scored on the held-out one
by :func:`multi_step_error`: the relative RMS error of ``horizon``-step open-loop predictions
from windows along each held-out trajectory (each state divided by its spread in the
held-out data), the same horizon the MPC plans over. A model whose prediction leaves the
float range, or that cannot be fitted on a fold, scores ``inf``. The candidate of least mean
error is chosen; :func:`cross_validate` returns the whole table.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError, MPCKoopmanError
from mpc_koopman.core.validation import check_scalar
from mpc_koopman.models.edmd import check_episodes
from mpc_koopman.models.fit import fit_model

__all__ = ["Candidate", "CVRow", "CVResult", "multi_step_error", "cross_validate",
           "default_candidates", "RIDGES"]

#: The ridges of :func:`default_candidates`.
RIDGES = (0.0, 1e-6, 1e-3)


@dataclass(frozen=True)
class Candidate:
    """One model to score: ``form`` (``"ltv"``: EDMD's nonlinear model, what the joint form
    linearises; ``"lifted"``), ``basis`` spec, ``ridge``."""

    basis: str
    ridge: float = 0.0
    form: str = "ltv"

    @property
    def label(self) -> str:
        return f"{self.form} {self.basis} ridge={self.ridge:g}"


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
    """``rows`` sorted by mean error (best first; of equal errors the first given),
    ``best`` the chosen candidate, ``k``
    folds, ``horizon`` steps."""

    rows: tuple[CVRow, ...]
    k: int
    horizon: int

    @property
    def best(self) -> Candidate:
        return self.rows[0].candidate

    def table(self) -> str:
        """The table chosen from, as text (one row a candidate, the chosen one marked)."""
        lines = [f"{self.k}-fold cross-validation, {self.horizon}-step prediction error "
                 "(relative RMS on held-out trajectories)",
                 f"  {'candidate':54s} {'mean':>9s} {'sd':>9s}"]
        for i, r in enumerate(self.rows):
            mark = "*" if i == 0 else " "
            lines.append(f"{mark} {r.candidate.label[:54]:54s} {r.mean:9.4g} {r.sd:9.3g}")
        return "\n".join(lines)


def multi_step_error(model: Any, episodes: Sequence[tuple[Any, Any]], horizon: int = 30,
                     stride: int | None = None) -> float:
    """Relative RMS error of ``horizon``-step open-loop predictions of ``model`` (with
    ``rollout(x0, U) -> X``: a KoopmanModel, LiftedModel or LinearModel) on
    ``episodes`` (module docstring), windows every ``stride`` steps (default ``horizon``);
    ``inf`` where a prediction leaves the float range."""
    pairs, nx, _ = check_episodes(episodes)
    stride = horizon if stride is None else stride
    spread = np.concatenate([X for X, _ in pairs]).std(axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    total, count = 0.0, 0
    for X, U in pairs:
        for t0 in range(0, max(1, len(U) - horizon + 1), stride):
            steps = min(horizon, len(U) - t0)
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    P = model.rollout(X[t0], U[t0 : t0 + steps])
                except (MPCKoopmanError, ArithmeticError):
                    return math.inf
            err = (P[1:] - X[t0 + 1 : t0 + 1 + steps]) / spread
            if not np.isfinite(err).all():
                return math.inf
            total += float((err**2).sum())
            count += err.size
    return math.sqrt(total / max(count, 1))


def default_candidates(nx: int, nu: int, form: str = "ltv",
                       extra: Sequence[str] = ()) -> list[Candidate]:
    """The default grid: the linear basis, polynomials of degree 2 and 3, thin-plate RBFs
    of 10, 30 and 60 centres and Gaussian RBFs of 30 centres of width 0.5, 1 and 2 (on
    [x, u] for ``ltv``, on x for ``lifted``; the polynomials only while they stay small),
    and the specs of ``extra`` (e.g. a task's ``ltv_basis``), each with the ridges of
    :data:`RIDGES`."""
    from mpc_koopman.models.basis import n_monomials

    d = nx + nu if form == "ltv" else nx
    bases = ["linear"] + [f"poly:degree={k}" for k in (2, 3) if n_monomials(d, k) <= 200]
    bases += [f"rbf:n_centers={n},kind=thinplate" for n in (10, 30, 60)]
    bases += [f"rbf:n_centers=30,kind=gauss,width={w}" for w in (0.5, 1.0, 2.0)]
    bases += [b for b in extra if b not in bases]
    return [Candidate(b, r, form) for b in bases for r in RIDGES]


def cross_validate(episodes: Sequence[tuple[Any, Any]], candidates: Sequence[Candidate],
                   k: int = 5, horizon: int = 30, dt: float = 1.0, seed: int = 0
                   ) -> CVResult:
    """Score every candidate by k-fold cross-validation over whole episodes (module
    docstring).

    Parameters
    ----------
    episodes : list of (X (T+1, nx), U (T, nu))
        At least ``k`` of them.
    candidates : list of Candidate
    k : int
        Folds, >= 2.
    horizon : int
        Steps of the open-loop predictions scored, >= 1.
    dt : float
        Seconds per step of the models.
    seed : int
        Of the shuffle that deals the episodes into folds.

    Raises
    ------
    ArgumentError
        Fewer episodes than folds, no candidate, a bad ``k`` or ``horizon``.
    """
    pairs, _, _ = check_episodes(episodes)
    k = int(check_scalar(k, "k", low=2, integer=True))
    horizon = int(check_scalar(horizon, "horizon", low=1, integer=True))
    if len(pairs) < k:
        raise ArgumentError(f"cross-validation with k = {k} folds needs at least {k} "
                            f"episodes, got {len(pairs)}")
    if not candidates:
        raise ArgumentError("cross-validation needs at least one candidate")
    order = np.random.default_rng(seed).permutation(len(pairs))
    folds = [order[i::k] for i in range(k)]
    rows = []
    for cand in candidates:
        errors = []
        for held in folds:
            train = [pairs[i] for i in order if i not in set(held)]
            test = [pairs[i] for i in held]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    model = fit_model(train, cand.form, basis=cand.basis, ridge=cand.ridge,
                                      dt=dt)
                errors.append(multi_step_error(model, test, horizon))
            except (MPCKoopmanError, np.linalg.LinAlgError):
                errors.append(math.inf)
        rows.append(CVRow(cand, tuple(errors)))
    rows.sort(key=lambda r: r.mean)  # (stable: of equal errors, the first given)
    return CVResult(tuple(rows), k, horizon)
