"""Within-subject analysis: every participant flies every paradigm, so compare paradigms
within each person, beside the paper's one-way ANOVA (which treats the paradigms' trials as
independent groups).

* :func:`repeated_measures_anova`: the repeated-measures ANOVA of the per-participant means
  of a measure (``statsmodels``' ``AnovaRM``), over the participants with a value in every
  paradigm (time, path length and cost: on successful trials, as the paper).
* :func:`mixed_success`: a linear mixed-effects model of per-trial success (``MixedLM``):
  paradigm as a fixed effect against User Control, participant as a random intercept.

Both take the rows of ``trials.csv`` (dicts with ``participant``, ``phase``, ``paradigm`` and
the measures) and use only the paradigm trials; each returns a JSON-ready dict, with
``reason`` saying why a result is missing (too few participants, no variance).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["repeated_measures_anova", "mixed_success", "within_subject"]


#: Measured on successful trials only, as in the paper's analysis.
ON_SUCCESS = ("time_s", "path_length", "cost")


def _paradigm_rows(
    rows: Iterable[Mapping[str, Any]], measure: str
) -> list[tuple[str, str, float]]:
    return [(r["participant"], r["paradigm"], float(r[measure])) for r in rows
            if r["phase"] == "paradigm" and r.get(measure) is not None
            and math.isfinite(float(r[measure]))
            and (measure not in ON_SUCCESS or r.get("success"))]


def repeated_measures_anova(rows: Iterable[Mapping[str, Any]], measure: str) -> dict[str, Any]:
    """``{"F", "df_num", "df_den", "p", "participants", "reason"}`` of the repeated-measures
    ANOVA of ``measure``'s per-participant means over the paradigms it has values in (time,
    path length and cost on successful trials)."""
    import pandas as pd
    from statsmodels.stats.anova import AnovaRM

    data = pd.DataFrame(_paradigm_rows(rows, measure), columns=["participant", "paradigm", "y"])
    means = data.groupby(["participant", "paradigm"], as_index=False)["y"].mean()
    present = means["paradigm"].nunique()
    complete = means.groupby("participant")["paradigm"].transform("nunique") == present
    means = means[complete]
    n = means["participant"].nunique()
    out: dict[str, Any] = {"F": None, "df_num": None, "df_den": None, "p": None,
                           "participants": int(n),
           "reason": ""}
    if n < 2 or present < 2:
        out["reason"] = "fewer than 2 participants with a value in every paradigm"
        return out
    Y = means.pivot(index="participant", columns="paradigm", values="y").to_numpy()
    error = Y - Y.mean(axis=1, keepdims=True) - Y.mean(axis=0, keepdims=True) + Y.mean()
    if (error**2).sum() <= 1e-20 * max(((Y - Y.mean()) ** 2).sum(), 1e-300):
        out["reason"] = "no variance within participants beyond the paradigms' effects"
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        table = AnovaRM(means, "y", "participant", within=["paradigm"]).fit().anova_table
    row = table.iloc[0]
    F, p = float(row["F Value"]), float(row["Pr > F"])
    out.update(df_num=int(row["Num DF"]), df_den=int(row["Den DF"]))
    if not (math.isfinite(F) and math.isfinite(p)):
        out["reason"] = "no variance within participants beyond the paradigms' effects"
        return out
    out.update(F=F, p=p)
    return out


def mixed_success(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """``{"effects": {paradigm: {"coef", "p", "ci_low", "ci_high"}}, "participants",
    "trials", "reason"}``: the fixed effects of the Individual, General and Expert paradigms on
    per-trial success against User Control, with a random intercept per participant."""
    import pandas as pd
    import statsmodels.formula.api as smf

    data = pd.DataFrame(_paradigm_rows(rows, "success"),
                        columns=["participant", "paradigm", "success"])
    out: dict[str, Any] = {"effects": {}, "participants": int(data["participant"].nunique()),
           "trials": len(data), "reason": ""}
    if out["participants"] < 2 or data["paradigm"].nunique() < 2 or data["success"].std() == 0:
        out["reason"] = "too few participants or paradigms, or success never varies"
        return out
    formula = "success ~ C(paradigm, Treatment('user'))"
    with warnings.catch_warnings():  # convergence notes on small studies: reported as is
        warnings.simplefilter("ignore")
        fit = smf.mixedlm(formula, data, groups=data["participant"]).fit(reml=True)
    ci = fit.conf_int()
    for name in fit.params.index:
        if name.startswith("C(paradigm"):
            paradigm = name.split("[T.")[1].rstrip("]")
            out["effects"][paradigm] = {
                "coef": float(fit.params[name]), "p": float(fit.pvalues[name]),
                "ci_low": float(ci.loc[name, 0]), "ci_high": float(ci.loc[name, 1])}
    return out


def within_subject(
    rows: Sequence[Mapping[str, Any]], measures: Iterable[str]
) -> dict[str, Any]:
    """Both analyses: ``{"anova_rm": {measure: ...}, "mixed_success": ...}``."""
    return {"anova_rm": {m: repeated_measures_anova(rows, m) for m in measures},
            "mixed_success": mixed_success(rows)}
