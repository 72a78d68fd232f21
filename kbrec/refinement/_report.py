"""What a refinement changed and why, for the engineer who reviews it: a table (Markdown and JSON) and per class a
PNG of the data's histogram against the old and the new typical distributions."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)  # noqa: E402 - files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from kbrec._atomic import atomic_write  # noqa: E402
from kbrec._errors import KbrecError  # noqa: E402
from kbrec.domain import local_name  # noqa: E402
from kbrec.refinement._affinities import AFFINITY_WRITTEN  # noqa: E402
from kbrec.refinement._correlations import CORRELATION_WRITTEN  # noqa: E402
from kbrec.refinement._estimate import Refinement, ValueChange  # noqa: E402

__all__ = ["refinement_table", "write_report"]


def _deviation(std: float, gsd: float | None) -> str:
    return f"x/ {gsd:.3g}" if gsd is not None else f"± {std:.3g}"


def refinement_table(refinement: Refinement) -> dict[str, Any]:
    """Every change as plain data (the JSON report): typical values by how far they moved, relations, occurrences,
    value correlations by strength."""
    values = []
    for c in sorted(refinement.values, key=lambda c: -c.shift):
        old_gsd = math.exp(c.old.log_std) if c.old.log_std is not None else None
        values.append({"class": c.class_name, "property": c.property_name, "unit": c.unit, "samples": c.n,
                       "old": {"value": c.old.mean, "std": c.old.std, "geometric_std": old_gsd,
                               "variability": local_name(c.old.variability)},
                       "data": {"median": math.exp(c.location) if c.log_scale else c.location,
                                "spread": c.spread, "log_scale": c.log_scale},
                       "new": {"value": c.mean, "std": c.std, "variability": local_name(c.variability),
                               "exact_std": c.exact_std, "geometric_std": c.exact_gsd,
                               "quantiles": None if c.quantiles is None else dict(c.quantiles)},
                       "shift_in_old_deviations": round(c.shift, 3)})
    relations = [{"subject": local_name(r.subject_iri), "relation": local_name(r.property_iri), "object": local_name(r.object_iri),
                  "held": r.hits, "of": r.n, "old": {"frequency": local_name(r.old_frequency), "probability": r.old_probability},
                  "new": {"frequency": local_name(r.frequency), "probability": r.probability, "exact": r.exact}}
                 for r in refinement.relations]
    occurrences = [{"class": local_name(o.class_iri), "scenes": o.n, "present": o.present,
                    "old": {"occurrence": o.old_occurrence_probability, "max_instances": o.old_max_instances,
                            "repetition": o.old_repetition_probability},
                    "new": {"occurrence": o.occurrence_probability, "frequency": local_name(o.occurrence),
                            "max_instances": o.max_instances, "repetition": o.repetition_probability}}
                   for o in refinement.occurrences]
    correlations = [{"class": c.class_name, "first": local_name(c.first_iri), "second": local_name(c.second_iri),
                     "samples": c.n, "data": c.data, "old": c.old, "new": c.coefficient}
                    for c in sorted(refinement.correlations, key=lambda c: -abs(c.coefficient))]
    affinities = [{"first": a.first_name, "second": a.second_name, "observed_edges": a.observed,
                   "expected_edges": round(a.expected, 3), "old": a.old, "new": round(a.affinity, 6),
                   "ratio": round(a.ratio, 4)}
                  for a in sorted(refinement.affinities, key=lambda a: -abs(a.affinity))]
    return {"ontology": refinement.domain.ontology_iri, "version": refinement.domain.version_iri,
            "scenes": refinement.n_scenes, "labelled_objects": refinement.n_objects,
            "prior_weight": refinement.prior_weight, "typical_values": values, "relations": relations,
            "occurrences": occurrences, "correlations": correlations, "neighbour_affinities": affinities}


def _markdown(refinement: Refinement, table: dict[str, Any]) -> str:
    lines = [f"# Refinement of {refinement.domain.name}", "",
             f"From {refinement.n_objects} labelled objects in {refinement.n_scenes} scenes; a knowledge-elicited value "
             f"counts as {refinement.prior_weight:g} samples. Shift: how far a typical value moved, in its old "
             "deviations (on a log scale for log-scale properties).", "",
             "## Typical values (largest changes first)", "",
             "| class | property | samples | old | data (median, spread) | new | shift |", "|---|---|---:|---|---|---|---:|"]
    for c in sorted(refinement.values, key=lambda c: -c.shift):
        old_gsd = math.exp(c.old.log_std) if c.old.log_std is not None else None
        data = f"{math.exp(c.location):.4g} x/ {math.exp(c.spread):.3g}" if c.log_scale else f"{c.location:.4g} ± {c.spread:.3g}"
        exact = " (exact)" if c.exact_std is not None or c.exact_gsd is not None else ""
        lines.append(f"| {c.class_name} | {c.property_name} | {c.n} | {c.old.mean:.4g} {_deviation(c.old.std, old_gsd)} "
                     f"({local_name(c.old.variability)}) | {data} {c.unit} | {c.mean:.4g} {_deviation(c.std, c.exact_gsd)} "
                     f"({local_name(c.variability)}{exact}) | {c.shift:.1f} |")
    lines += ["", "## Relations", "", "| relation | held | old | new |", "|---|---:|---|---|"]
    for r in table["relations"]:
        new = r["new"]
        lines.append(f"| {r['subject']} {r['relation']} {r['object']} | {r['held']} of {r['of']} | {r['old']['frequency']} "
                     f"({r['old']['probability']:.2f}) | {new['frequency']} ({new['probability']:.2f}"
                     f"{', exact' if new['exact'] is not None else ''}) |")
    lines += ["", "## Occurrence", "", "| class | in scenes | old p (max) | new p (max) | repetition old → new |",
              "|---|---:|---|---|---|"]
    for o in table["occurrences"]:
        lines.append(f"| {o['class']} | {o['present']} of {o['scenes']} | {o['old']['occurrence']:.2f} ({o['old']['max_instances']}) "
                     f"| {o['new']['occurrence']:.2f} ({o['new']['max_instances']}) | {o['old']['repetition']:.2f} → "
                     f"{o['new']['repetition']:.2f} |")
    lines += ["", "## Values that vary together (strongest first)", "",
              "Copula coefficients from rank correlations (on the log scale for log-scale properties), shrunk toward "
              f"the ontology's (0: drawn independently) by the samples; written from |r| >= {CORRELATION_WRITTEN:g}.", "",
              "| class | values | samples | data | old → new |", "|---|---|---:|---:|---|"]
    for c in table["correlations"]:
        lines.append(f"| {c['class']} | {c['first']}, {c['second']} | {c['samples']} | {c['data']:.2f} | "
                     f"{c['old']:.2f} → {c['new']:.2f} |")
    lines += ["", "## Neighbour affinities (furthest from chance first)", "",
              "Which classes stand next to which (context edges), as the log ratio of observed to expected edges "
              "(0: chance; +0.69: twice as often; −0.69: half as often), pooled with the ontology's statement (none: "
              f"chance); written from |affinity| >= {AFFINITY_WRITTEN:g}. A CRF trained with `--cooccurrence stated` "
              "takes them as its co-occurrence bias; check the strong ones against what you know of the rooms.", "",
              "| classes | edges observed | expected | old → new | × chance |", "|---|---:|---:|---|---:|"]
    for a in table["neighbour_affinities"]:
        old = "none" if a["old"] is None else f"{a['old']:.2f}"
        lines.append(f"| {a['first']}, {a['second']} | {a['observed_edges']:g} | {a['expected_edges']:.1f} | "
                     f"{old} → {a['new']:.2f} | {a['ratio']:.2f} |")
    return "\n".join(lines) + "\n"


def _density(x: np.ndarray, mean: float, std: float, log_std: float | None) -> np.ndarray:
    """The generator's density of a typical value at ``x`` (normal, or log-normal with an exact geometric deviation)."""
    if log_std is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (np.log(np.maximum(x, 1e-300)) - math.log(mean)) / log_std
            return np.where(x > 0, np.exp(-0.5 * z * z) / (x * log_std * math.sqrt(2 * math.pi)), 0.0)
    std = max(std, 1e-12)
    return np.exp(-0.5 * ((x - mean) / std) ** 2) / (std * math.sqrt(2 * math.pi))


def _log10_density(y: np.ndarray, mean: float, std: float, log_std: float | None) -> np.ndarray:
    """The same density per unit of ``log10(x)`` at ``y = log10(x)`` (what a histogram on a log axis shows)."""
    x = 10.0 ** y
    return _density(x, mean, std, log_std) * x * math.log(10.0)


def _quantile_density(grid: np.ndarray, quantiles: tuple[tuple[float, float], ...], log: bool) -> np.ndarray:
    """The density the generator draws from with ``quantiles`` (its quantile function is linear between them, on
    the log scale with ``log``), on ``grid`` (log10 values with ``log``), between the outermost quantiles: the rest
    of the probability sits at them."""
    ps = np.array([p for p, _ in quantiles])
    qs = np.array([q for _, q in quantiles])
    edges = np.log10(qs) if log else qs
    width = np.diff(edges)
    mass = np.diff(ps)
    inside = np.searchsorted(edges, grid, side="right") - 1
    ok = (inside >= 0) & (inside < len(width))
    out = np.zeros(len(grid))
    with np.errstate(divide="ignore", invalid="ignore"):
        out[ok] = np.where(width[inside[ok]] > 0, mass[inside[ok]] / width[inside[ok]], 0.0)
    return out


def _plot_class(name: str, changes: list[ValueChange], path: Path) -> None:
    cols = min(3, len(changes))
    rows = math.ceil(len(changes) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.flat[len(changes):]:
        ax.set_visible(False)
    for ax, c in zip(axes.flat, changes):
        data = c.values
        new_log = math.log(c.exact_gsd) if c.exact_gsd is not None else None
        if c.log_scale:  # histogram and densities per unit of log10 of the value
            y = np.log10(data)
            lo = math.log10(min(data.min(), c.old.mean, c.mean)) - 0.5
            hi = math.log10(max(data.max(), c.old.mean, c.mean)) + 0.5
            grid = np.linspace(lo, hi, 300)
            ax.hist(y, bins=25, range=(lo, hi), density=True, color="0.75", label=f"data (n={c.n})")
            old, new = _log10_density(grid, c.old.mean, c.old.std, c.old.log_std), _log10_density(grid, c.mean, c.std, new_log)
            ax.set_xlabel(f"log10 of the value ({c.unit})" if c.unit else "log10 of the value", fontsize=8)
        else:
            spread = max(c.old.std, c.std, 1e-6)
            lo = min(data.min(), c.old.mean - 3 * c.old.std, c.mean - 3 * spread)
            hi = max(data.max(), c.old.mean + 3 * c.old.std, c.mean + 3 * spread)
            grid = np.linspace(lo, hi, 300)
            ax.hist(data, bins=25, range=(lo, hi), density=True, color="0.75", label=f"data (n={c.n})")
            old, new = _density(grid, c.old.mean, c.old.std, c.old.log_std), _density(grid, c.mean, c.std, new_log)
            ax.set_xlabel(c.unit, fontsize=8)
        ax.plot(grid, old, color="tab:red", ls="--", label="old")
        if c.quantiles is not None:  # what synthetic scenes draw from; the typical value and deviation summarise it
            ax.plot(grid, _quantile_density(grid, c.quantiles, c.log_scale), color="tab:blue", label="refined (drawn)")
            ax.plot(grid, new, color="tab:blue", ls=":", lw=1, label="refined typical ± deviation")
        else:
            ax.plot(grid, new, color="tab:blue", label="refined")
        ax.set_title(c.property_name, fontsize=9)
        ax.set_yticks([])
        ax.legend(fontsize=7)
    fig.suptitle(f"{name}: labelled data against the old and the refined typical values", fontsize=10)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=80)
    plt.close(fig)


def _plot_affinities(refinement: Refinement, path: Path) -> None:
    """The refined neighbour affinities as a class-by-class map (red: more often neighbours than chance, blue:
    less; blank: near chance, not written), each cell with its observed edges."""
    names = refinement.domain.class_names
    k = len(names)
    grid = np.full((k, k), np.nan)
    edges = np.zeros((k, k))
    for a in refinement.affinities:
        i, j = names.index(a.first_name), names.index(a.second_name)
        grid[i, j] = grid[j, i] = a.affinity
        edges[i, j] = edges[j, i] = a.observed
    limit = max(1.0, float(np.nanmax(np.abs(grid)))) if np.isfinite(grid).any() else 1.0
    fig, ax = plt.subplots(figsize=(0.42 * k + 2.5, 0.42 * k + 1.5))
    image = ax.imshow(grid, cmap="RdBu_r", vmin=-limit, vmax=limit)
    for i in range(k):
        for j in range(k):
            if np.isfinite(grid[i, j]) and edges[i, j]:
                ax.text(j, i, f"{edges[i, j]:g}", ha="center", va="center", fontsize=6)
    ax.set_xticks(range(k), names, rotation=90, fontsize=7)
    ax.set_yticks(range(k), names, fontsize=7)
    fig.colorbar(image, ax=ax, fraction=0.046, label="log(observed / expected neighbours)")
    ax.set_title("neighbour affinities (numbers: edges observed)", fontsize=9)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=80)
    plt.close(fig)


def write_report(refinement: Refinement, folder: str | Path, *, plots: bool = True) -> list[Path]:
    """Write ``refinement.md``, ``refinement.json`` and, with ``plots``, ``<Class>.png`` per refined class and
    ``affinities.png`` (the neighbour affinities, where there are any) into ``folder``; the paths written."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise KbrecError(f"{folder}: exists and is not a folder; give --report a folder to write the report into")
    folder.mkdir(parents=True, exist_ok=True)
    table = refinement_table(refinement)
    written = []
    for name, text in (("refinement.json", json.dumps(table, indent=2) + "\n"), ("refinement.md", _markdown(refinement, table))):
        with atomic_write(folder / name, "w", encoding="utf-8") as fh:
            fh.write(text)
        written.append(folder / name)
    if plots:
        by_class: dict[str, list[ValueChange]] = {}
        for c in refinement.values:
            by_class.setdefault(c.class_name, []).append(c)
        for name, changes in sorted(by_class.items()):
            written.append(folder / f"{name}.png")
            _plot_class(name, changes, written[-1])
        if refinement.affinities:
            written.append(folder / "affinities.png")
            _plot_affinities(refinement, written[-1])
    return written
