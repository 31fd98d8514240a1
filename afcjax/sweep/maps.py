"""Stability maps from a sweep folder: cells over two axes, heatmaps, summary tables.

A cell is one value of a discrete axis (grid values, controllers) or one bin
of a continuous axis (random draws, or more than ``MAX_DISCRETE`` distinct
values): ``bins`` equal bins, log-spaced where the axis is (manifest
``scale``, or values with a constant ratio). A boolean metric (``success``)
is aggregated as a probability with its 95 % Wilson interval, any numeric
column as mean and standard deviation over the cell's walks.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import textwrap

import numpy as np
import pandas as pd
from matplotlib.ticker import FixedFormatter, FixedLocator, NullFormatter, NullLocator

from afcjax.io.files import atomic_write
from afcjax.io.plotting import pyplot, save_atomic
from afcjax.sweep import store
from afcjax.sweep.generators import RANDOM_KINDS, value_scale
from afcjax.sweep.stats import wilson_interval
from afcjax.sweep.map_aliases import ALIASES
from afcjax.validation import ParameterError

MAX_DISCRETE = 12


@dataclasses.dataclass(frozen=True)
class Cells:
    """One map axis: ``codes`` (cell of each row), cell ``labels``, plotting ``edges``/``centres``, ``scale``."""

    column: str
    codes: np.ndarray
    labels: tuple[str, ...]
    edges: np.ndarray
    centres: np.ndarray
    scale: str  # "log", "linear" or "categorical"


@dataclasses.dataclass(frozen=True)
class Summary:
    """Aggregated cells: ``table`` has one row per (facet, y, x) cell with n and the metric's statistics."""

    table: pd.DataFrame
    x: Cells
    y: Cells
    facet: str | None
    metric: str
    probability: bool


def load(out_dir: str) -> tuple[pd.DataFrame, dict]:
    """A sweep folder's rows (one per walk) and its manifest."""
    try:
        table = store.read_results(out_dir)
    except FileNotFoundError as exc:
        raise ParameterError(str(exc)) from None
    return table.to_pandas(), store.read_manifest(out_dir)


def resolve(df: pd.DataFrame, name: str) -> str:
    """Column named ``name``: exact, an alias (``ALIASES``) or the unique column ending in ``.name``."""
    if name in df.columns:
        return name
    for column in ALIASES.get(name, ()):
        if column in df.columns:
            return column
    matches = [c for c in df.columns if c.endswith("." + name)]
    if len(matches) == 1:
        return matches[0]
    raise ParameterError(f"no column {name!r} in the sweep (aliases: {', '.join(ALIASES)}); columns: {', '.join(df.columns)}")


def _midpoint_edges(values: np.ndarray, log: bool) -> np.ndarray:
    v = np.log(values) if log else values.astype(np.float64)
    if v.size == 1:
        pad = 0.1 if log else (0.1 * abs(v[0]) or 0.5)
        edges = np.array([v[0] - pad, v[0] + pad])
    else:
        mid = (v[1:] + v[:-1]) / 2
        edges = np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])
    return np.exp(edges) if log else edges


def cells(df: pd.DataFrame, column: str, manifest: dict, bins: int) -> Cells:
    """Cells of ``column``: discrete values, categories, or ``bins`` bins of a continuous axis."""
    values = df[column].to_numpy()
    numeric = pd.api.types.is_numeric_dtype(df[column]) and not pd.api.types.is_bool_dtype(df[column])
    if not numeric:
        labels = tuple(str(v) for v in pd.unique(values))
        codes = np.array([labels.index(str(v)) for v in values])
        return Cells(column, codes, labels, np.arange(len(labels) + 1) - 0.5, np.arange(len(labels)), "categorical")
    axis = manifest.get("axes", {}).get(column, {})
    unique = np.unique(values.astype(np.float64))
    scale = axis.get("scale") or value_scale(unique.tolist())
    log = scale == "log" and unique[0] > 0
    scale = "log" if log else "linear"
    if axis.get("kind") in RANDOM_KINDS or unique.size > MAX_DISCRETE:
        lo, hi = unique[0], unique[-1]
        edges = np.geomspace(lo, hi, bins + 1) if log else np.linspace(lo, hi, bins + 1)
        codes = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
        centres = np.sqrt(edges[1:] * edges[:-1]) if log else (edges[1:] + edges[:-1]) / 2
        labels = tuple(f"[{a:.3g}, {b:.3g}{']' if i == bins - 1 else ')'}" for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])))
        return Cells(column, codes, labels, edges, centres, scale)
    codes = np.searchsorted(unique, values.astype(np.float64))
    return Cells(column, codes, tuple(f"{v:.4g}" for v in unique), _midpoint_edges(unique, log), unique, scale)


def aggregate(df: pd.DataFrame, manifest: dict, x: str, y: str, facet: str | None, metric: str, bins: int) -> Summary:
    """Group rows into (facet, y, x) cells; probability + Wilson interval for a boolean metric, else mean/std."""
    x, y, metric = resolve(df, x), resolve(df, y), resolve(df, metric)
    facet = resolve(df, facet) if facet else None
    named = [("--x", x), ("--y", y)] + ([("--facet", facet)] if facet else [])
    for i, (opt_a, col_a) in enumerate(named):
        for opt_b, col_b in named[i + 1:]:
            if col_a == col_b:
                raise ParameterError(f"{opt_a} and {opt_b} name the same column {col_a!r}; give two different axes")
    cx, cy = cells(df, x, manifest, bins), cells(df, y, manifest, bins)
    probability = pd.api.types.is_bool_dtype(df[metric])
    if not probability and not pd.api.types.is_numeric_dtype(df[metric]):
        raise ParameterError(f"--metric {metric!r} is neither boolean nor numeric")
    frame = pd.DataFrame({
        "facet": df[facet].astype(str) if facet else "all",
        "x_cell": cx.codes, "y_cell": cy.codes, "value": df[metric].astype(np.float64),
    })
    grouped = frame.groupby(["facet", "y_cell", "x_cell"], sort=False)["value"]
    table = grouped.agg(n="count", total="sum", mean="mean", std="std").reset_index()
    table.insert(1, y, [cy.labels[i] for i in table["y_cell"]])
    table.insert(2, x, [cx.labels[i] for i in table["x_cell"]])
    if probability:
        table = table.rename(columns={"total": "successes", "mean": "p"}).drop(columns="std")
        table["successes"] = table["successes"].astype(int)
        table["ci_low"], table["ci_high"] = wilson_interval(table["successes"], table["n"])
    else:
        table = table.drop(columns="total")
    if not facet:
        table = table.drop(columns="facet")
    else:
        table = table.rename(columns={"facet": facet})
    if facet:  # facets in order of appearance in the sweep (e.g. the spec's strategy list), not sorted
        order = {v: i for i, v in enumerate(pd.unique(frame["facet"]))}
        table = table.sort_values(["y_cell", "x_cell"]).sort_values(facet, key=lambda c: c.map(order), kind="stable")
    else:
        table = table.sort_values(["y_cell", "x_cell"])
    return Summary(table.reset_index(drop=True), cx, cy, facet, metric, probability)


CELL_INCHES = (0.55, 0.42)  # (width, height) of a cell with value and n; a Wilson interval widens it
CI_CELL_WIDTH = 0.85  # in
MAX_ROW_WIDTH = 16.0  # in; facets wrap into rows of panels beyond this


def _label_axis(ax, cells_: Cells, which: str, show_labels: bool) -> None:
    axis = ax.xaxis if which == "x" else ax.yaxis
    if cells_.scale == "log":
        (ax.set_xscale if which == "x" else ax.set_yscale)("log")
        axis.set_minor_locator(NullLocator())  # the cells' own ticks only, no 2x10^5-style minor labels
    if cells_.scale == "categorical" or len(cells_.labels) <= MAX_DISCRETE:
        axis.set_major_locator(FixedLocator(cells_.centres))
        labels = cells_.labels if cells_.scale == "categorical" else [f"{v:.3g}" for v in cells_.centres]
        axis.set_major_formatter(FixedFormatter(labels if show_labels else [""] * len(labels)))
    elif not show_labels:
        axis.set_major_formatter(NullFormatter())
    axis.set_tick_params(labelsize=7)
    if show_labels:
        (ax.set_xlabel if which == "x" else ax.set_ylabel)(cells_.column)


def plot(summary: Summary, path: str, annotate_ci: bool = False, title: str = "") -> None:
    """Heatmap per facet (in order of appearance), cells annotated with the value, the 95 % Wilson
    interval (``annotate_ci``) and n (or n once in the title when every cell has the same n);
    log axes where log-spaced; panels share the y axis. ``title``: the sweep's settings."""
    plt = pyplot()
    t, cx, cy = summary.table, summary.x, summary.y
    facets = list(pd.unique(t[summary.facet])) if summary.facet else [None]
    value = "p" if summary.probability else "mean"
    vmin, vmax = (0.0, 1.0) if summary.probability else (np.nanmin(t[value]), np.nanmax(t[value]))
    show_n = t["n"].nunique() > 1
    ci = annotate_ci and summary.probability
    cell_w, cell_h = CI_CELL_WIDTH if ci else CELL_INCHES[0], CELL_INCHES[1] * (1 + ci + show_n) / 2
    panel = (max(3.0, cell_w * len(cx.labels)), max(2.6, cell_h * len(cy.labels)))
    nrows = -(-len(facets) // max(1, int(MAX_ROW_WIDTH // panel[0])))
    ncols = -(-len(facets) // nrows)
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel[0] * ncols + 2.0, (panel[1] + 1.0) * nrows + 0.2),
                             squeeze=False, layout="constrained")
    for ax in axes.flat[len(facets):]:
        ax.set_visible(False)
    for k, (ax, facet) in enumerate(zip(axes.flat, facets)):
        rows = t if facet is None else t[t[summary.facet] == facet]
        grid = np.full((len(cy.labels), len(cx.labels)), np.nan)
        grid[rows["y_cell"], rows["x_cell"]] = rows[value]
        mesh = ax.pcolormesh(cx.edges, cy.edges, grid, vmin=vmin, vmax=vmax,
                             cmap="RdYlGn" if summary.probability else "viridis", shading="flat")
        for _, r in rows.iterrows():
            lines = [f"{r[value]:.2f}"]
            if ci:
                lines.append(f"{r['ci_low']:.2f}-{r['ci_high']:.2f}")
            if show_n:
                lines.append(f"n={int(r['n'])}")
            ax.text(cx.centres[r["x_cell"]], cy.centres[r["y_cell"]], "\n".join(lines), ha="center", va="center",
                    fontsize=6.5, linespacing=1.1)
        _label_axis(ax, cx, "x", True)
        _label_axis(ax, cy, "y", k % ncols == 0)
        ax.set_title(f"{summary.facet} = {facet}" if facet is not None else summary.metric, fontsize=9)
    label = f"P({summary.metric})" + (", 95 % Wilson interval" if ci else "") if summary.probability else summary.metric
    fig.colorbar(mesh, ax=axes.ravel().tolist(), label=label, shrink=0.9)
    same_n = "" if show_n else f"{int(t['n'].iloc[0])} walk(s) per cell"
    heading = "; ".join(part for part in (title, same_n) if part)
    if heading:
        fig.suptitle(textwrap.fill(heading, 110), fontsize=9)
    save_atomic(fig, path)
    plt.close(fig)


def stability_map(out_dir: str, *, x: str, y: str, facet: str | None = None, metric: str = "success",
                  bins: int = 6, out: str, annotate_ci: bool = False) -> Summary:
    """Load ``out_dir``, aggregate, write the heatmap PNG to ``out``; returns the summary."""
    df, manifest = load(out_dir)
    if not manifest.get("complete"):
        total = manifest.get("metadata", {}).get("n_walks", "?")
        print(f"warning: the sweep in {out_dir!r} is not complete ({len(df)} of {total} walks); the map shows "
              "those only (`afcjax sweep SPEC --out DIR --resume` finishes it)", file=sys.stderr)
    summary = aggregate(df, manifest, x, y, facet, metric, bins)
    plot(summary, out, annotate_ci, title=_sweep_title(manifest, len(df)))
    return summary


def _sweep_title(manifest: dict, n_rows: int) -> str:
    """"NAME: DESCRIPTION (N walks)" from a sweep's manifest, for its maps."""
    sweep = manifest.get("spec", {}).get("sweep", {})
    name, description = sweep.get("name", "sweep"), sweep.get("description", "")
    return f"{name}: {description} ({n_rows} walks)" if description else f"{name} ({n_rows} walks)"


def _public(summary: Summary) -> pd.DataFrame:
    return summary.table.drop(columns=["x_cell", "y_cell"])


def markdown(summary: Summary) -> str:
    """The summary as a Markdown table."""
    t = _public(summary)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, (float, np.floating)) else str(v)
    lines = ["| " + " | ".join(t.columns) + " |", "|" + "---|" * len(t.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in t.itertuples(index=False)]
    return "\n".join(lines)


def write_table(summary: Summary, path: str) -> None:
    """Save the summary as CSV or Markdown (by extension), atomically."""
    text = markdown(summary) + "\n" if path.lower().endswith(".md") else _public(summary).to_csv(index=False)

    def write(tmp: str) -> None:
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(os.path.abspath(path), write)
