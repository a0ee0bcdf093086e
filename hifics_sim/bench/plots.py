"""summary.json -> plots/*.png: SA and GA per object split, category and level, IoU by attribute count,
and (with condition sets) what each condition costs (matplotlib, Agg).

Every bar carries its 95 % interval; a bar at 0 gets a visible "0" so that it does not read as
missing. Reference grounders (the oracle: ground truth for masks) are drawn as dashed lines, not as
panels or bars of their own, unless a run has nothing else to show.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from assets import CATEGORIES  # noqa: E402
from hifics_sim.bench.plan import NOMINAL_LABEL  # noqa: E402
from hifics_sim.bench.summary import MAX_ATTRIBUTE_BIN, grounder_sections  # noqa: E402
from hifics_sim.bench.tables import CATEGORY_HEADINGS  # noqa: E402

LEVEL_COLORS = {"1": "#9ecae1", "2": "#4292c6", "3": "#08519c", "Ov": "#636363"}
REFERENCE_COLOR = "#d62728"
ERROR_BAR = {"capsize": 2, "error_kw": {"elinewidth": 0.8, "ecolor": "#252525"}}
DPI = 110


def is_reference(name: str) -> bool:
    """Whether a grounder is a reference (the oracle and its variants, e.g. 'oracle + antipodal')."""
    return name.split(" + ")[0].startswith("oracle")


def split_references(sections: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(compared, references) among a summary's grounder sections; with only references, they are compared."""
    references = {name: section for name, section in sections.items() if is_reference(name)}
    compared = {name: section for name, section in sections.items() if name not in references}
    return (compared, references) if compared else (references, {})


def _bars(figures: list[dict[str, Any] | None], metric: str, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Heights and asymmetric error bars (2, n) from the 95 % intervals; NaN where a figure is missing."""
    heights = np.array([np.nan if f is None or f[metric] is None else scale * f[metric] for f in figures], dtype=float)
    bounds = np.array(
        [(np.nan, np.nan) if f is None or f[metric] is None else f[f"{metric}_ci"] for f in figures], dtype=float
    ).reshape(-1, 2)
    # clipped at 0: a percentile interval's ends can miss the mean by float rounding
    return heights, np.clip(np.stack([heights - scale * bounds[:, 0], scale * bounds[:, 1] - heights]), 0, None)


def _draw_bars(axis, x: np.ndarray, heights: np.ndarray, errors: np.ndarray, width: float, **style) -> None:
    axis.bar(x, heights, width, yerr=errors, **ERROR_BAR, **style)
    for position, height in zip(x, heights, strict=True):
        if height == 0:  # a zero-height bar is invisible: say 0
            axis.annotate("0", (position, 0), xytext=(0, 2), textcoords="offset points", ha="center", fontsize=7)


def _reference_lines(axis, references: dict[str, float], span: tuple[float, float]) -> None:
    """A dashed line per reference grounder at its value across ``span`` of the x axis."""
    for offset, (name, value) in enumerate(references.items()):
        if value is not None and not np.isnan(value):
            style = ("--", ":", "-.")[offset % 3]
            axis.hlines(value, *span, colors=REFERENCE_COLOR, linestyles=style, linewidth=1.2, label=f"{name} (Ov)")


def _title(figure, text: str, width_in: float, fontsize: float = 11) -> None:
    # Wrapped to the figure: a single line longer than it is cut at both sides.
    characters = max(30, int(width_in * 72 / (0.55 * fontsize)))
    figure.suptitle(textwrap.fill(text, characters), fontsize=fontsize)


def _pooled_note(summary: dict[str, Any]) -> str:
    conditions = summary["meta"]["config"].get("conditions", [NOMINAL_LABEL])
    return "" if len(conditions) <= 1 else f"; the {len(conditions)} condition sets pooled"


def plot_sa_ga(summary: dict[str, Any], split: str | None = None) -> Figure:
    """One column per grounder, rows SA and GA; bars per category, one per level and overall; reference
    grounders as a dashed line at their overall figure.

    ``split``: that object split's episodes only (default: all episodes)."""
    compared, references = split_references(grounder_sections(summary, split))
    config = summary["meta"]["config"]
    categories = [c for c in CATEGORIES if c in config["categories"]]
    groups = [str(level) for level in config["levels"]] + ["Ov"]
    width_in = max(6.5, 1.0 + 4.2 * len(compared))
    figure, axes = plt.subplots(2, len(compared), figsize=(width_in, 6.4), squeeze=False, sharey=True)
    x = np.arange(len(categories) + 1)
    width = 0.8 / len(groups)
    for column, (name, section) in enumerate(compared.items()):
        for row, metric in enumerate(("sa", "ga")):
            axis = axes[row, column]
            for offset, group in enumerate(groups):
                per_category = section["by_category"] if group == "Ov" else section["by_cell"].get(group, {})
                total = section["overall"] if group == "Ov" else section["by_level"].get(group)
                heights, errors = _bars([per_category.get(c) for c in categories] + [total], metric)
                _draw_bars(
                    axis,
                    x + (offset - (len(groups) - 1) / 2) * width,
                    heights,
                    errors,
                    width,
                    color=LEVEL_COLORS[group],
                    label="all levels" if group == "Ov" else f"level {group}",
                )
            _reference_lines(axis, {n: s["overall"][metric] for n, s in references.items()}, (-0.5, x[-1] + 0.5))
            axis.set_xticks(x, [CATEGORY_HEADINGS[c] for c in categories] + ["Ov"], fontsize=8)
            axis.set_ylim(0, 108)
            axis.grid(axis="y", alpha=0.3)
            axis.set_title(f"{name}: {metric.upper()}", fontsize=10)
            if column == 0:
                axis.set_ylabel(f"{metric.upper()} (%)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8)
    objects = "all objects" if split is None else f"{split} objects"
    _title(
        figure,
        f"SA and GA per category and level: {objects}, {config['episodes_per_cell']} episode(s) per cell, "
        f"95 % intervals{_pooled_note(summary)}",
        width_in,
    )
    figure.tight_layout(rect=(0, 0.06, 1, 1))
    return figure


def plot_iou_by_count(summary: dict[str, Any]) -> Figure:
    """mIoU of the asked queries by their attribute count A, one panel per object split, one bar per grounder
    with its interval and n; a bin no query of a grounder fell in gets no bar (not a 0)."""
    splits = summary["meta"]["config"]["objects"]
    counts = [str(a) for a in range(1, MAX_ATTRIBUTE_BIN + 1)]
    figure, axes = plt.subplots(1, len(splits), figsize=(1.0 + 4.0 * len(splits), 4.0), squeeze=False, sharey=True)
    for axis, split in zip(axes[0], splits, strict=True):
        compared, references = split_references(grounder_sections(summary, split))
        present = [a for a in counts if any(a in s["by_attribute_count"] for s in compared.values())]
        x = np.arange(len(present))
        width = 0.8 / max(1, len(compared))
        for offset, (name, section) in enumerate(compared.items()):
            groups = section["by_attribute_count"]
            heights, errors = _bars([groups.get(a) for a in present], "miou", scale=100)
            positions = x + (offset - (len(compared) - 1) / 2) * width
            _draw_bars(axis, positions, heights, errors, width, label=name)
            for position, a in zip(positions, present, strict=True):
                if a in groups:
                    axis.annotate(
                        f"n={groups[a]['n']}", (position, 101), ha="center", va="bottom", fontsize=6, rotation=90
                    )
        references_miou = {
            n: None if s["overall"]["miou"] is None else 100 * s["overall"]["miou"] for n, s in references.items()
        }
        _reference_lines(axis, references_miou, (-0.5, len(present) - 0.5))
        axis.set_xticks(x, [f"A={a}" + ("+" if a == counts[-1] else "") for a in present])
        if not present:
            axis.text(0.5, 0.5, "no query was scored", ha="center", va="center", transform=axis.transAxes)
        axis.set_ylim(0, 118)
        axis.set_title(f"{split} objects", fontsize=10)
        axis.grid(axis="y", alpha=0.3)
    axes[0, 0].set_ylabel("mIoU (%)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=min(max(1, len(labels)), 6), fontsize=8)
    _title(
        figure,
        f"IoU by the asked query's attribute count, per object split (95 % intervals{_pooled_note(summary)})",
        1.0 + 4.0 * len(splits),
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.07, 1, 1))
    return figure


def plot_splits(summary: dict[str, Any]) -> Figure:
    """Ov-SA and Ov-GA per object split, one bar per grounder: what generalisation to novel objects costs."""
    compared, references = split_references(grounder_sections(summary))
    splits = summary["meta"]["config"]["objects"]
    figure, axes = plt.subplots(1, 2, figsize=(9.0, 4.0), sharey=True)
    x = np.arange(len(splits))
    width = 0.8 / max(1, len(compared))
    for axis, metric in zip(axes, ("sa", "ga"), strict=True):
        for offset, (name, section) in enumerate(compared.items()):
            heights, errors = _bars(
                [section["by_split"][split]["overall"] if split in section["by_split"] else None for split in splits],
                metric,
            )
            _draw_bars(axis, x + (offset - (len(compared) - 1) / 2) * width, heights, errors, width, label=name)
        for position, split in enumerate(splits):
            per_split = {
                n: s["by_split"][split]["overall"][metric] for n, s in references.items() if split in s["by_split"]
            }
            # The reference per split: a short dashed line over its group of bars.
            _reference_lines(axis, per_split, (position - 0.45, position + 0.45))
        axis.set_xticks(x, splits)
        axis.set_ylim(0, 108)
        axis.grid(axis="y", alpha=0.3)
        axis.set_title(f"Ov-{metric.upper()} per object split", fontsize=10)
    axes[0].set_ylabel("percent")
    # Below the axes: inside, it would hide the tallest bars. One entry per name (the lines repeat per split).
    handles, labels = axes[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    figure.legend(
        unique.values(), [label.replace(" (Ov)", "") for label in unique], loc="lower center", ncol=6, fontsize=8
    )
    _title(figure, f"Ov-SA and Ov-GA per object split (95 % intervals{_pooled_note(summary)})", 9.0, fontsize=10)
    figure.tight_layout(rect=(0, 0.08, 1, 1))
    return figure


def plot_robustness(summary: dict[str, Any]) -> Figure:
    """Per condition set (rows) the paired difference from nominal in SA and GA (panels), one marker per
    grounder with its 95 % interval: what each condition costs on the same scenes."""
    sections = {n: s for n, s in grounder_sections(summary).items() if "by_conditions" in s}
    labels = [label for label in summary["meta"]["config"]["conditions"] if label != NOMINAL_LABEL]
    height_in = 1.6 + 0.45 * len(labels) * max(1, len(sections)) ** 0.5
    figure, axes = plt.subplots(1, 2, figsize=(10.0, height_in), sharey=True)
    y = np.arange(len(labels))
    step = 0.7 / max(1, len(sections))
    for axis, metric in zip(axes, ("sa", "ga"), strict=True):
        for offset, (name, section) in enumerate(sections.items()):
            diffs, low, high = [], [], []
            for label in labels:
                paired = section["by_conditions"].get(label, {}).get("vs_nominal", {}).get(metric)
                diffs.append(np.nan if paired is None else paired["diff"])
                low.append(np.nan if paired is None else paired["diff"] - paired["ci"][0])
                high.append(np.nan if paired is None else paired["ci"][1] - paired["diff"])
            positions = y + (offset - (len(sections) - 1) / 2) * step
            axis.errorbar(diffs, positions, xerr=np.clip([low, high], 0, None), fmt="o", ms=4, capsize=2, label=name)
        axis.axvline(0, color="#555555", linewidth=0.8)
        axis.set_yticks(y, labels, fontsize=8)
        axis.invert_yaxis()
        axis.grid(axis="x", alpha=0.3)
        axis.set_xlabel(f"Δ{metric.upper()} vs nominal (points)")
    handles, names = axes[0].get_legend_handles_labels()
    figure.legend(handles, names, loc="lower center", ncol=min(max(1, len(names)), 6), fontsize=8)
    _title(
        figure,
        "What each condition costs: paired difference from nominal on the same scenes (95 % intervals)",
        10.0,
        10,
    )
    figure.tight_layout(rect=(0, 0.1, 1, 1))
    return figure


def write_plots(summary: dict[str, Any], folder: Path) -> list[Path]:
    """The figures into ``folder`` (created): ``splits.png``, ``robustness.png`` when the run has condition
    sets, ``sa_ga_<split>.png`` per object split and ``iou_by_count.png``; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    if not grounder_sections(summary):  # no episode has finished yet: there is nothing to draw
        return []
    figures = {"splits.png": lambda: plot_splits(summary)}
    if any("by_conditions" in section for section in grounder_sections(summary).values()):
        figures["robustness.png"] = lambda: plot_robustness(summary)
    for split in summary["meta"]["config"]["objects"]:
        figures[f"sa_ga_{split}.png"] = lambda split=split: plot_sa_ga(summary, split)
    figures["iou_by_count.png"] = lambda: plot_iou_by_count(summary)
    for name, draw in figures.items():
        figure = draw()
        figure.savefig(folder / name, dpi=DPI)
        plt.close(figure)
    return [folder / name for name in figures]
