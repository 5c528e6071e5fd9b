"""The latency of a study flown online (``mpc-koopman serve``): per trial, per paradigm, and
the trials whose latency passes the study's threshold, flagged as a confound.

A trial flown through the server carries, per step, the input's age (the client's time stamp
to the tick that used it) and the last round-trip time, ms, in its record's
``extra["latency"]`` (``input_age_ms``, ``rtt_ms``: a number or None per step). A trial is
*flagged* when the 95th percentile of its input ages passes the threshold in the study
folder's ``online.json`` (``session.latency_ms``; :data:`DEFAULT_THRESHOLD_MS` without
one). Trials cut off by a reload or a dropped connection are kept under
``online/aborted/`` (flown again from their start); they are counted here, never analysed.
Trials without latency (flown in a window or synthetic) are left out of the section.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ModelFileError
from mpc_koopman.core.io import read_json_object
from mpc_koopman.rollout import TrialRecord

__all__ = ["DEFAULT_THRESHOLD_MS", "Latency", "latency_section", "trial_latency"]

#: The threshold of a folder whose online.json does not give one, ms.
DEFAULT_THRESHOLD_MS = 150.0


def _known(values: Any) -> np.ndarray:
    if not isinstance(values, list):
        return np.zeros(0)
    out = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    a = np.asarray(out, dtype=float)
    return a[np.isfinite(a)]


def trial_latency(rec: TrialRecord) -> dict[str, float | None] | None:
    """A trial's input age (p50, p95, max) and round-trip time (p50, max; None if never
    measured), ms, over the steps where they were known; None for a trial without latency."""
    lat = rec.extra.get("latency")
    if not isinstance(lat, dict):
        return None
    age, rtt = _known(lat.get("input_age_ms")), _known(lat.get("rtt_ms"))
    if not len(age):
        return None
    return {
        "input_age_p50_ms": float(np.percentile(age, 50)),
        "input_age_p95_ms": float(np.percentile(age, 95)),
        "input_age_max_ms": float(age.max()),
        "rtt_p50_ms": float(np.percentile(rtt, 50)) if len(rtt) else None,
        "rtt_max_ms": float(rtt.max()) if len(rtt) else None,
    }


class Latency:
    """The latency of a folder's trials, gathered one record at a time (:meth:`offer`)."""

    def __init__(self) -> None:
        self.trials: list[dict[str, Any]] = []

    def offer(self, rec: TrialRecord) -> None:
        """Keep ``rec``'s latency (nothing for a trial without)."""
        lat = trial_latency(rec)
        if lat is not None:
            self.trials.append({"participant": rec.participant, "phase": rec.phase,
                                "paradigm": rec.paradigm, "trial": rec.trial, **lat})

    def summary(self, folder: str | Path) -> dict[str, Any] | None:
        """The section's numbers: the threshold, per paradigm the trials, median input age,
        median of the trials' p95 and median RTT, the flagged trials, the aborted ones;
        None when no trial had latency and none was aborted."""
        folder = Path(folder)
        threshold = DEFAULT_THRESHOLD_MS
        try:
            settings = read_json_object(folder / "online.json", "online study settings")
            value = settings.get("session", {}).get("latency_ms")
            if isinstance(value, (int, float)) and value > 0:
                threshold = float(value)
        except (FileNotFoundError, ModelFileError):
            pass
        aborted: Counter[str] = Counter()
        for path in sorted((folder / "online" / "aborted").glob("*/*.npz")):
            phase, paradigm = path.name.split("-")[:2]
            aborted[paradigm if phase == "paradigm" else phase] += 1
        if not self.trials and not aborted:
            return None
        groups: dict[str, list[dict[str, Any]]] = {}
        for t in self.trials:
            groups.setdefault(t["paradigm"] if t["phase"] == "paradigm" else t["phase"],
                              []).append(t)
        by = {
            name: {
                "trials": len(ts),
                "input_age_p50_ms": float(np.median([t["input_age_p50_ms"] for t in ts])),
                "input_age_p95_ms": float(np.median([t["input_age_p95_ms"] for t in ts])),
                "rtt_p50_ms": float(np.median(rtts)) if (rtts := [
                    t["rtt_p50_ms"] for t in ts if t["rtt_p50_ms"] is not None]) else None,
            }
            for name, ts in groups.items()
        }
        flagged = [t for t in self.trials if t["input_age_p95_ms"] > threshold]
        return {"threshold_ms": threshold, "by": by, "flagged": flagged,
                "aborted": dict(aborted), "n_trials": len(self.trials)}


def latency_section(summary: dict[str, Any] | None) -> list[str]:
    """The report's lines of :meth:`Latency.summary` (none without)."""
    if not summary:
        return []
    out = ["", "## Latency (online study)", "",
           f"{summary['n_trials']} trials flown through the server. The input age is the "
           "time from the client's time stamp to the tick that used the input; a trial is "
           f"flagged when its 95th percentile passes {summary['threshold_ms']:g} ms (the "
           "study's threshold): flagged trials are a confound to look at, not silently "
           "mixed in.", "",
           "| trials of | n | input age p50 (ms) | input age p95 (ms) | RTT p50 (ms) |",
           "|---|---|---|---|---|"]
    for name, g in summary["by"].items():
        rtt = "-" if g["rtt_p50_ms"] is None else f"{g['rtt_p50_ms']:.1f}"
        out.append(f"| {name} | {g['trials']} | {g['input_age_p50_ms']:.1f} | "
                   f"{g['input_age_p95_ms']:.1f} | {rtt} |")
    flagged = summary["flagged"]
    out += ["", f"Flagged trials: {len(flagged)}."]
    if flagged:
        out += ["", "| participant | trial | input age p95 (ms) | max (ms) |", "|---|---|---|---|"]
        for t in flagged:
            out.append(f"| {t['participant']} | {t['phase']}-{t['paradigm']}-{t['trial']:03d} | "
                       f"{t['input_age_p95_ms']:.1f} | {t['input_age_max_ms']:.1f} |")
    aborted = summary["aborted"]
    out += ["", "Trials cut off by a reload or a dropped connection (kept under "
            "online/aborted/, flown again, not analysed): "
            + (", ".join(f"{k} {v}" for k, v in sorted(aborted.items())) or "none") + "."]
    return out
