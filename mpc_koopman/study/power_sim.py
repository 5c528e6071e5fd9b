"""Simulation-based power: how often a study of N participants finds each effect.

The formula (:func:`~mpc_koopman.study.power.anova_power`, as ``statsmodels``'
``FTestAnovaPower``) holds for a one-way ANOVA of independent, normal groups of equal
variance. A study's measures are not all so: success is binary (a person's success rate
takes few values, bounded in [0, 1]), the ergodicity's unit is the trial (a person's
trials are not independent), and the time, path length and cost are means over a person's
successful trials only. So the power is also measured: many studies of N participants drawn
from a population, each analysed by the study's own analysis (the one-way ANOVA and Holm's
post-hoc tests of :func:`~mpc_koopman.study.stats.compare`, the finding judged as the report
judges it; and the repeated-measures ANOVA of the participants' means, the within-subject
analysis, where every paradigm has a value), the share that finds it being the empirical
power, with its Monte-Carlo standard error sqrt(p (1 - p) / studies).

The population is a pilot study's participants (:class:`Pool`: its rows of ``trials.csv``,
a simulated study drawing N of them with replacement) or any ``draw(n, rng)`` that returns a
simulated study's groups (:func:`normal_draw`: a normal toy population, where the formula's
assumptions hold and the two must agree).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import special

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.rollout import PARADIGMS
from mpc_koopman.study.analysis import MEASURES, SHARED, _judge
from mpc_koopman.study.power import TARGET_POWER, cohens_f
from mpc_koopman.study.stats import ALPHA, anova, compare

__all__ = ["Pool", "Study", "normal_draw", "empirical_power", "formula_power",
           "rm_anova_p", "simulate", "plot_power", "ASSUMPTIONS", "MAX_STUDIES"]

#: Simulated studies per N at most (each is analysed in full).
MAX_STUDIES = 100_000
#: Where the formula's assumptions do not hold, by measure.
ASSUMPTIONS = {
    "success": "does not hold: success is binary (a person's rate over few trials, in [0, 1])",
    "ergodicity": "does not hold: the unit is the trial, and a person's trials are not "
                  "independent",
    "time_s": "approximately: a person's mean over their successful trials (unequal counts)",
    "path_length": "approximately: a person's mean over their successful trials (unequal "
                   "counts)",
    "cost": "approximately: a person's mean over their successful trials (unequal counts)",
    "agreement": "approximately: a person's mean agreement, bounded in [0, 1]",
}


@dataclass
class Study:
    """One simulated study's data of one measure: ``groups`` (paradigm -> values, the unit
    of the paper's analysis) and ``table`` (participants, paradigms): each participant's
    mean per paradigm (NaN where none), for the within-subject analysis (None: not
    applicable)."""

    groups: dict[str, np.ndarray]
    table: np.ndarray | None


def normal_draw(means: Mapping[str, float], sd: float
                ) -> Callable[[int, np.random.Generator], Study]:
    """A normal toy population: ``n`` independent values per group, N(means[g], sd^2), no
    within-subject table (the groups are independent)."""
    names, mu = list(means), np.array([float(v) for v in means.values()])

    def draw(n: int, rng: np.random.Generator) -> Study:
        values = rng.normal(mu[:, None], sd, (len(names), n))
        return Study(dict(zip(names, values)), None)

    return draw


class Pool:
    """The participants of a pilot study, from its rows of ``trials.csv``
    (:func:`~mpc_koopman.study.analysis.trial_rows`; the paradigm trials are used), as the
    population a simulated study draws its participants from (with replacement).

    Per measure, each participant's mean per paradigm (time, path length and cost over the
    successful trials, as the analysis; agreement over the shared-control paradigms), and
    for the ergodicity, whose unit is the trial, each participant's trial values.
    """

    def __init__(self, rows: Iterable[Mapping[str, Any]]) -> None:
        trials = [r for r in rows if r["phase"] == "paradigm" and r["paradigm"] in PARADIGMS]
        self.people = sorted({r["participant"] for r in trials})
        if len(self.people) < 2:
            raise ArgumentError(f"a pool needs paradigm trials of >= 2 participants, got "
                                f"{len(self.people)}")
        index = {p: i for i, p in enumerate(self.people)}
        self.tables: dict[str, np.ndarray] = {}
        self.trials: dict[str, list[list[np.ndarray]]] = {}
        for m in MEASURES:
            paradigms = SHARED if m == "agreement" else PARADIGMS
            cells: list[list[list[float]]] = [[[] for _ in paradigms] for _ in self.people]
            for r in trials:
                if r["paradigm"] not in paradigms:
                    continue
                if r["success"] or m not in ("time_s", "path_length", "cost"):
                    value = float(r[m])
                    cells[index[r["participant"]]][paradigms.index(r["paradigm"])].append(value)
            with np.errstate(all="ignore"):
                self.tables[m] = np.array([[np.nanmean(c) if c and not np.isnan(c).all()
                                            else np.nan for c in person] for person in cells])
            if m == "ergodicity":
                self.trials[m] = [[np.array(c) for c in person] for person in cells]
        self.paradigms = {m: list(SHARED if m == "agreement" else PARADIGMS) for m in MEASURES}

    def draw(self, measure: str) -> Callable[[int, np.random.Generator], Study]:
        """``draw(n, rng)``: a simulated study of ``n`` participants drawn with replacement,
        its :class:`Study` of ``measure``."""
        names, table = self.paradigms[measure], self.tables[measure]
        per_trial = self.trials.get(measure)

        def draw(n: int, rng: np.random.Generator) -> Study:
            idx = rng.integers(0, len(self.people), n)
            rows = table[idx]
            if per_trial is None:
                groups = {p: rows[:, j] for j, p in enumerate(names)}
            else:
                groups = {p: np.concatenate([per_trial[i][j] for i in idx])
                          for j, p in enumerate(names)}
            return Study(groups, rows)

        return draw

    def effect(self, measure: str) -> tuple[float, int, float]:
        """(Cohen's f, groups, units) of ``measure`` over the whole pool: the population's
        effect the formula is given (from the ANOVA's eta^2 at the unit of the analysis),
        and the analysis's values per participant and group (1, or a person's trials for
        the ergodicity)."""
        names = self.paradigms[measure]
        if measure in self.trials:
            groups = {p: np.concatenate([t[j] for t in self.trials[measure]])
                      for j, p in enumerate(names)}
        else:
            groups = {p: self.tables[measure][:, j] for j, p in enumerate(names)}
        result = anova(groups)
        units = sum(np.isfinite(v).sum() for v in groups.values()) / (len(names) * len(self.people))
        return cohens_f(result.eta_squared), len(result.groups), float(units)


def rm_anova_p(table: np.ndarray) -> float:
    """p of the repeated-measures ANOVA of ``table`` (participants, conditions), over the
    participants with a value in every condition (as ``statsmodels``' ``AnovaRM`` on their
    means); NaN with fewer than 2 of them or no error variance."""
    Y = table[~np.isnan(table).any(axis=1)]
    n, k = Y.shape
    if n < 2 or k < 2:
        return math.nan
    grand = Y.mean()
    ss_cond = n * ((Y.mean(axis=0) - grand) ** 2).sum()
    error = Y - Y.mean(axis=1, keepdims=True) - Y.mean(axis=0, keepdims=True) + grand
    ss_err = (error**2).sum()
    if ss_err <= 1e-20 * max(((Y - grand) ** 2).sum(), 1e-300):
        return math.nan
    df1, df2 = k - 1, (k - 1) * (n - 1)
    return float(special.fdtrc(df1, df2, (ss_cond / df1) / (ss_err / df2)))


def empirical_power(draw: Callable[[int, np.random.Generator], Study], ns: Sequence[int],
                    studies: int, rng: np.random.Generator, measure: str = "",
                    alpha: float = ALPHA) -> dict[str, list[float | None]]:
    """Per N of ``ns``: the share of ``studies`` simulated studies (``draw(n, rng)``) whose
    one-way ANOVA is significant at ``alpha`` (``anova``), whose analysis reproduces the
    paper's finding on ``measure`` (``reproduced``, when ``measure`` is one of the study's;
    else None), and whose repeated-measures ANOVA is significant (``within``; None without
    a table); ``se``: the ANOVA share's Monte-Carlo standard error."""
    if not 1 <= studies <= MAX_STUDIES:
        raise ArgumentError(f"studies must be in [1, {MAX_STUDIES}], got {studies}")
    out: dict[str, list[float | None]] = {"anova": [], "se": [], "reproduced": [],
                                          "within": []}
    for n in ns:
        found = reproduced = within = tables = 0
        for _ in range(studies):
            study = draw(int(n), rng)
            if measure in MEASURES:
                comp = compare(study.groups, measure, alpha).to_dict()
                found += bool(comp["anova"]["significant"])
                reproduced += _judge(measure, comp)[0]
            else:
                found += anova(study.groups, alpha).significant
            if study.table is not None:
                tables += 1
                within += rm_anova_p(study.table) < alpha
        p = found / studies
        out["anova"].append(p)
        out["se"].append(math.sqrt(p * (1.0 - p) / studies))
        out["reproduced"].append(reproduced / studies if measure in MEASURES else None)
        out["within"].append(within / tables if tables else None)
    return out


def formula_power(f: float, k: int, ns: Sequence[int], units: float = 1.0,
                  alpha: float = ALPHA) -> list[float | None]:
    """``statsmodels``' ``FTestAnovaPower`` at effect ``f`` for ``k`` groups of ``units``
    values per participant (the analysis's unit: 1 for a person's mean), N participants
    each, per N of ``ns`` (None where f is not finite)."""
    from statsmodels.stats.power import FTestAnovaPower

    if not math.isfinite(f):
        return [None] * len(ns)
    solver = FTestAnovaPower()
    return [float(solver.power(effect_size=f, nobs=k * units * int(n), alpha=alpha,
                               k_groups=k)) for n in ns]


def _first_at(ns: Sequence[int], power: Sequence[float | None]) -> int | None:
    return next((int(n) for n, p in zip(ns, power) if p is not None and p >= TARGET_POWER),
                None)


def simulate(pool: Pool, ns: Sequence[int], studies: int, seed: int = 0,
             alpha: float = ALPHA, progress: Any = None) -> dict[str, Any]:
    """The empirical power curves of every measure of ``pool`` beside the formula's
    (JSON-ready): per measure ``effect_f``, ``groups``, ``formula``, ``anova``, ``se``,
    ``reproduced``, ``within`` (lists over ``ns``), ``n_80`` (the first N of ``ns`` whose
    empirical ANOVA power reaches 80 %, None if none), ``n_80_formula``, ``n_80_reproduced``,
    ``n_80_within`` and ``assumptions``. Each measure draws from its own generator
    (``[seed, i]``), so a measure's curve does not depend on the others'."""
    out: dict[str, Any] = {"n": [int(n) for n in ns], "studies": int(studies),
                           "alpha": alpha, "pool": len(pool.people), "measures": {}}
    for i, m in enumerate(MEASURES):
        f, k, units = pool.effect(m)
        curve = empirical_power(pool.draw(m), ns, studies, np.random.default_rng([seed, i]),
                                m, alpha)
        formula = formula_power(f, k, ns, units, alpha)
        out["measures"][m] = {
            "effect_f": f if math.isfinite(f) else None, "groups": k, "formula": formula,
            **curve,
            "n_80": _first_at(ns, curve["anova"]),
            "n_80_formula": _first_at(ns, formula),
            "n_80_reproduced": _first_at(ns, curve["reproduced"]),
            "n_80_within": _first_at(ns, curve["within"]),
            "assumptions": ASSUMPTIONS[m],
        }
        if progress is not None:
            progress.update(1)
    return out


def plot_power(result: Mapping[str, Any], path: Any) -> None:
    """The curves of :func:`simulate` in one figure (PNG at ``path``): per measure the
    empirical power of the ANOVA (+- its standard error), of the within-subject ANOVA and of
    the finding, and the formula's, against N; 80 % dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns, measures = result["n"], result["measures"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 7), sharex=True, sharey=True)
    for ax, (m, curve) in zip(axes.ravel(), measures.items()):
        ax.errorbar(ns, curve["anova"], yerr=curve["se"], marker="o", capsize=3,
                    label="ANOVA (simulated)")
        if any(v is not None for v in curve["formula"]):
            ax.plot(ns, [np.nan if v is None else v for v in curve["formula"]], "k-",
                    label="formula (FTestAnovaPower)")
        if any(v is not None for v in curve["within"]):
            ax.plot(ns, [np.nan if v is None else v for v in curve["within"]], "s--",
                    label="repeated-measures ANOVA")
        ax.plot(ns, curve["reproduced"], "^:", label="finding reproduced")
        ax.axhline(TARGET_POWER, color="grey", ls="--", lw=0.8)
        ax.set_xscale("log", base=2)
        ax.set_title(m)
        ax.set_ylim(-0.02, 1.02)
    for ax in axes[-1]:
        ax.set_xlabel("participants N")
    for ax in axes[:, 0]:
        ax.set_ylabel("power")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"power per N: {result['studies']} simulated studies each, a pool of "
                 f"{result['pool']} participants")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
