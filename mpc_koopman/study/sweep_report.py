"""A sweep's tables, effect maps and ``sweep.md``: which deficits each gate rescues, and, with
several base-pilot families, whether that answer holds across them."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mpc_koopman.core.io import StrPath, save_figure, write_text_atomic
from mpc_koopman.study.sweep import SweepSpec, effects, sweep_rows, write_table

__all__ = ["plot_effects", "write_sweep_md", "write_sweep", "MAPPED", "across_families",
           "verdict", "family_similarity", "PAPER_SIMILARITY"]

#: The measures drawn as effect maps (success: higher is better; cost: lower is better).
MAPPED = ("success", "cost")


def write_sweep(spec: SweepSpec, todo: Sequence[Any], means: Sequence[Any], out: Path) -> str:
    """Write a sweep's outputs under ``out``: ``sweep.csv`` (a row per cell and paradigm),
    ``effects.csv``, the effect maps (:func:`plot_effects`) and ``sweep.md``.

    Parameters
    ----------
    spec : SweepSpec
    todo, means : list
        The cells and their participant means, as
        :func:`~mpc_koopman.study.sweep.run_sweep` returns them.
    out : path
        The sweep's folder.

    Returns
    -------
    str
        ``sweep.md`` up to its figures: the summary to show.
    """
    out = Path(out)
    write_table(sweep_rows(spec, todo, means), out / "sweep.csv")
    effect_rows = effects(spec, todo, means)
    write_table(effect_rows, out / "effects.csv")
    figures = plot_effects(spec, effect_rows, out)
    similarity = family_similarity(spec, todo, out) if len(spec.pilots) > 1 else None
    write_sweep_md(spec, effect_rows, figures, out / "sweep.md", similarity)
    return (out / "sweep.md").read_text(encoding="utf-8").split("## Figures")[0].rstrip()


def _shared(
    rows: Iterable[Mapping[str, Any]], measure: str, controller: str, pilot: str | None = None
) -> list[Mapping[str, Any]]:
    """The effects of shared control on ``measure`` with ``controller`` (and, in a sweep
    with a pilot axis, of family ``pilot``; None: every family)."""
    return [r for r in rows if r["paradigm"] == "shared" and r["measure"] == measure
            and r["controller"] == controller
            and (pilot is None or r.get("pilot", pilot) == pilot)]


def verdict(r: Mapping[str, Any]) -> str:
    """An effect's conclusion: ``"+"`` (its 95 % interval above 0), ``"-"`` (below) or
    ``"0"`` (not significant)."""
    return "+" if r["ci_low"] > 0 else "-" if r["ci_high"] < 0 else "0"


def across_families(
    spec: SweepSpec, effect_rows: Sequence[Mapping[str, Any]], controller: str,
    measure: str = "success",
) -> list[dict[str, Any]]:
    """Per gate and grid point, whether shared control's effect on ``measure`` reaches the
    same conclusion (:func:`verdict`: sign and significance) for every pilot family.

    Returns
    -------
    list of dict
        ``gate``, ``point`` (``{axis: value}``), ``effects`` (``{family: row}``), ``holds``
        (bool) and ``flip`` (``""``; ``"sign"`` when significant effects of both signs
        occur; ``"significance"`` when some families' effect is significant and others' not).
    """
    axes = list(spec.grid)
    rows = _shared(effect_rows, measure, controller)
    out = []
    for gate in spec.gates:
        points: dict[tuple[Any, ...], dict[str, Mapping[str, Any]]] = {}
        for r in rows:
            if r["gate"] == gate and r["effect"] is not None:
                points.setdefault(tuple(r[a] for a in axes), {})[r["pilot"]] = r
        for key, by_family in points.items():
            found = {verdict(r) for r in by_family.values()}
            holds = len(found) == 1 and len(by_family) == len(spec.families)
            flip = "" if holds else "sign" if {"+", "-"} <= found else "significance"
            out.append({"gate": gate, "point": dict(zip(axes, key)), "effects": by_family,
                        "holds": holds, "flip": flip})
    return out


def plot_effects(
    spec: SweepSpec, effect_rows: Sequence[Mapping[str, Any]], folder: Path
) -> list[Path]:
    """One PNG per mapped measure and controller, a panel per gate: the effect of shared
    control (the mean of the three shared paradigms) against User Control over the grid, a
    heat map for two axes, a line with its confidence band for one. Returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = list(spec.grid)
    paths: list[Path] = []
    families = spec.families
    for controller in spec.controllers:
        for measure in MAPPED:
            rows = _shared(effect_rows, measure, controller)
            fig, panels = plt.subplots(len(families), len(spec.gates),
                                       figsize=(4.2 * len(spec.gates), 3.6 * len(families)),
                                       squeeze=False, constrained_layout=True)
            values = [r["effect"] for r in rows if r["effect"] is not None]
            scale = max((abs(v) for v in values), default=1.0) or 1.0
            for row, pilot in zip(panels, families):
                for ax, gate in zip(row, spec.gates):
                    mine = [r for r in rows if r["gate"] == gate
                            and r.get("pilot", pilot) == pilot]
                    if len(axes) == 2:
                        _heat(ax, spec, axes, mine, scale, fig)
                    else:
                        _line(ax, spec, axes[0], mine)
                    ax.set_title(f"{gate}, pilot {pilot}" if spec.pilots else gate, fontsize=9)
            fig.suptitle(f"{measure}: shared control minus User Control ({controller}; "
                         "*: 95 % interval excludes 0)")
            path = folder / f"effect_{measure}_{controller}.png"
            paths.append(save_figure(fig, path))
            plt.close(fig)
    return paths


def _heat(
    ax: Any,
    spec: SweepSpec,
    axes: list[str],
    rows: list[Mapping[str, Any]],
    scale: float,
    fig: Any,
) -> None:
    import numpy as np

    xs, ys = spec.grid[axes[0]], spec.grid[axes[1]]
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        if r["effect"] is not None:
            grid[ys.index(r[axes[1]]), xs.index(r[axes[0]])] = r["effect"]
    image = ax.imshow(grid, origin="lower", cmap="RdBu", vmin=-scale, vmax=scale, aspect="auto")
    for r in rows:
        if r["effect"] is not None:
            mark = "*" if r["ci_low"] > 0 or r["ci_high"] < 0 else ""
            colour = "white" if abs(r["effect"]) > 0.6 * scale else "black"  # on a dark cell
            ax.text(xs.index(r[axes[0]]), ys.index(r[axes[1]]), f"{r['effect']:.2g}{mark}",
                    ha="center", va="center", fontsize=7, color=colour)
    ax.set_xticks(range(len(xs)), [str(x) for x in xs], fontsize=7)
    ax.set_yticks(range(len(ys)), [str(y) for y in ys], fontsize=7)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    fig.colorbar(image, ax=ax, shrink=0.8)


def _line(ax: Any, spec: SweepSpec, axis: str, rows: list[Mapping[str, Any]]) -> None:
    xs = spec.grid[axis]
    by_x = {str(r[axis]): r for r in rows if r["effect"] is not None}
    pts = [(i, by_x[str(x)]) for i, x in enumerate(xs) if str(x) in by_x]
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.plot([i for i, _ in pts], [r["effect"] for _, r in pts], "o-")
    ax.fill_between([i for i, _ in pts], [r["ci_low"] for _, r in pts],
                    [r["ci_high"] for _, r in pts], alpha=0.25)
    ax.set_xticks(range(len(xs)), [str(x) for x in xs], fontsize=7, rotation=20)
    ax.set_xlabel(axis)


def _point(r: Mapping[str, Any], axes: Iterable[str]) -> str:
    return ", ".join(f"{a} = {r[a]}" for a in axes)


def write_sweep_md(
    spec: SweepSpec,
    effect_rows: Sequence[Mapping[str, Any]],
    figures: Iterable[Path],
    path: StrPath,
    similarity: Mapping[str, Mapping[str, Any]] | None = None,
) -> None:
    """``sweep.md``: per controller (and pilot family) and gate, the grid points where
    shared control's success effect is significantly positive (rescued), negative (hurt) or
    neither, then the table of effects; with several families, whether each conclusion holds
    across them (:func:`across_families`) and, given ``similarity``
    (:func:`family_similarity`), the models' spread per family; then the figures."""
    axes = list(spec.grid)
    base = spec.base
    out = ["# Sweep report", "",
           f"Grid {', '.join(f'{a} in {spec.grid[a]}' for a in axes)}; gates "
           f"{', '.join(f'`{g}`' for g in spec.gates)}; controllers "
           f"{', '.join(spec.controllers)}; {spec.seeds} seed(s) from {base.seed}; population "
           f"`{base.population}`; pilot "
           f"{', '.join(f'`{_family(base, f)}`' for f in spec.families)}; "
           f"{base.participants} participants x {base.trials} trials per paradigm per study.",
           "",
           "An effect is shared control (the mean of the Individual, General and Expert "
           "paradigms) minus User Control, per participant, averaged over the participants "
           "of every seed; significant: its 95 % bootstrap interval excludes 0.", ""]
    for controller, pilot in ((c, p) for c in spec.controllers for p in spec.families):
        rows = _shared(effect_rows, "success", controller, pilot)
        label = f"{controller}, pilot `{_family(base, pilot)}`" if spec.pilots else controller
        out += [f"## Which deficits each gate rescues ({label})", ""]
        for gate in spec.gates:
            mine = [r for r in rows if r["gate"] == gate and r["effect"] is not None]
            up = [r for r in mine if r["ci_low"] > 0]
            down = [r for r in mine if r["ci_high"] < 0]
            best = max(mine, key=lambda r: r["effect"], default=None)
            line = (f"- `{gate}`: success raised significantly at {len(up)} of {len(mine)} "
                    f"grid points, lowered at {len(down)}.")
            if up and len(up) == len(mine):
                line += " Rescued: every grid point."
            elif up:
                line += " Rescued: " + "; ".join(_point(r, axes) for r in up) + "."
            if best is not None:
                line += (f" Largest effect {best['effect']:+.2f} "
                         f"[{best['ci_low']:+.2f}, {best['ci_high']:+.2f}] at "
                         f"{_point(best, axes)}.")
            out.append(line)
        out += ["", "| " + " | ".join(axes) + " | gate | success effect [95 % CI] | "
                "cost effect [95 % CI] |", "|" + "---|" * (len(axes) + 3)]
        costs = {(tuple(r[a] for a in axes), r["gate"]): r
                 for r in _shared(effect_rows, "cost", controller, pilot)}
        for r in rows:
            c = costs.get((tuple(r[a] for a in axes), r["gate"]))
            out.append("| " + " | ".join(str(r[a]) for a in axes) + f" | `{r['gate']}` | "
                       f"{_ci(r)} | {_ci(c)} |")
        out.append("")
    if len(spec.pilots) > 1:
        out += _across_md(spec, effect_rows)
    if similarity:
        out += _similarity_md(spec, similarity)
    out += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    write_text_atomic(path, "\n".join(out))


def _family(base: Any, pilot: str) -> str:
    """A family as the sweep names it: its spec as given, the empty one named by what a
    cell flies (the population's family, or the heuristic)."""
    from mpc_koopman.study.families import pilot_family

    return pilot or pilot_family(pilot, base.population).spec


def _across_md(spec: SweepSpec, effect_rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """``sweep.md``'s section on whether each gate's conclusion holds across the families."""
    axes = list(spec.grid)
    names = [_family(spec.base, p) for p in spec.families]
    out = ["## Does the answer survive a change of pilot?", "",
           "Per gate and grid point, the success effect of shared control for each base-pilot "
           "family, marked + (significantly positive), - (negative) or 0 (not significant). "
           "It holds when every family reaches the same conclusion; it flips in sign when "
           "significant effects of both signs occur, in significance when some families' "
           "effect is significant and others' not.", ""]
    for controller in spec.controllers:
        found = across_families(spec, effect_rows, controller)
        flips = [f for f in found if not f["holds"]]
        out += [f"### {controller}", "",
                f"The conclusion holds across families at {len(found) - len(flips)} of "
                f"{len(found)} (gate, grid point) pairs and flips at {len(flips)} "
                f"({sum(f['flip'] == 'sign' for f in flips)} in sign).", "",
                "| gate | " + " | ".join(axes) + " | " + " | ".join(f"`{n}`" for n in names)
                + " | across families |", "|" + "---|" * (len(axes) + len(names) + 2)]
        for f in found:
            cells = [(f"{_ci(f['effects'][p])} {verdict(f['effects'][p])}"
                      if p in f["effects"] else "-") for p in spec.families]
            mark = "holds" if f["holds"] else f"**FLIPS** ({f['flip']})"
            out.append(f"| `{f['gate']}` | " + " | ".join(str(f["point"][a]) for a in axes)
                       + " | " + " | ".join(cells) + f" | {mark} |")
        out.append("")
    return out


#: The paper's across-participant spread of the learned A and B (percent of the mean).
PAPER_SIMILARITY = {"A": 2.5, "B": 1.6}


def family_similarity(spec: SweepSpec, todo: Sequence[Mapping[str, Any]], out: StrPath
                      ) -> dict[str, dict[str, Any]]:
    """Per pilot family, the spread of its studies' Individual models (the paper's check that
    they agree): :func:`~mpc_koopman.study.measures.model_similarity` of each cell's
    ``models/P*.npz``, averaged over the family's cells.

    Returns
    -------
    dict
        ``{family: {"A": pct, "B": pct, "A_norm": pct, "B_norm": pct, "cells": n}}`` (the
        means of ``pct`` and ``norm_pct``; a family without two joint-form models in any cell
        is left out).
    """
    from mpc_koopman.core.errors import ModelFileError
    from mpc_koopman.models.linear import LinearModel
    from mpc_koopman.study.measures import model_similarity

    found: dict[str, list[dict[str, Any]]] = {}
    for i, cell in enumerate(todo):
        paths = sorted((Path(out) / "cells" / f"{i:03d}" / "models").glob("P*.npz"))
        try:
            models = [LinearModel.load(p) for p in paths]
        except ModelFileError:  # another form's model: no A and B to compare
            continue
        if len(models) >= 2:
            found.setdefault(cell.get("pilot", ""), []).append(model_similarity(models))
    return {family: {**{m: sum(s[m]["pct"] for s in sims) / len(sims) for m in "AB"},
                     **{f"{m}_norm": sum(s[m]["norm_pct"] for s in sims) / len(sims)
                        for m in "AB"}, "cells": len(sims)}
            for family, sims in found.items()}


def _similarity_md(spec: SweepSpec, similarity: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """``sweep.md``'s table of model similarity per family, and the closest to the paper."""
    def distance(s: Mapping[str, Any]) -> float:
        return sum(abs(s[m] - PAPER_SIMILARITY[m]) for m in "AB")

    out = ["## Model similarity per pilot family", "",
           "The spread of the Individual models across participants (standard deviation over "
           "mean, percent, of A and of B: element-wise as the paper, and ||std|| / ||mean||), "
           "the mean over each family's cells; the paper: "
           f"{PAPER_SIMILARITY['A']} % and {PAPER_SIMILARITY['B']} %.", "",
           "| family | A | B | A (norm) | B (norm) | cells |", "|---|---|---|---|---|---|"]
    for family in spec.families:
        if family in similarity:
            s = similarity[family]
            out.append(f"| `{_family(spec.base, family)}` | {s['A']:.3g} % | {s['B']:.3g} % | "
                       f"{s['A_norm']:.3g} % | {s['B_norm']:.3g} % | {s['cells']} |")
    closest = min(similarity, key=lambda f: distance(similarity[f]))
    out += ["", f"Closest to the paper's: `{_family(spec.base, closest)}` (docs/pilots.md "
            "says why the spread depends on the family's excitation, the deficits and the "
            "data's length).", ""]
    return out


def _ci(r: Mapping[str, Any] | None) -> str:
    if r is None or r["effect"] is None:
        return "-"
    return f"{r['effect']:+.3g} [{r['ci_low']:+.3g}, {r['ci_high']:+.3g}]"
