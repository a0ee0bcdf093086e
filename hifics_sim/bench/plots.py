"""summary.json -> plots/*.png: SA and GA per category and level, IoU by attribute count (matplotlib, Agg).

SA and GA bars carry their 95 % intervals as error bars."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from assets import CATEGORIES  # noqa: E402
from hifics_sim.bench.summary import MAX_ATTRIBUTE_BIN, grounder_sections  # noqa: E402
from hifics_sim.bench.tables import CATEGORY_HEADINGS  # noqa: E402

LEVEL_COLORS = {"1": "#9ecae1", "2": "#4292c6", "3": "#08519c", "Ov": "#636363"}


def _bars(figures: list[dict[str, Any] | None], metric: str) -> tuple[list[float], np.ndarray]:
    """Heights and asymmetric error bars (2, n) from the 95 % intervals; NaN where a figure is missing."""
    values = [np.nan if f is None else f[metric] for f in figures]
    bounds = np.array([(np.nan, np.nan) if f is None else f[f"{metric}_ci"] for f in figures], dtype=float)
    heights = np.array(values, dtype=float)
    # clipped at 0: a percentile interval's ends can miss the mean by float rounding
    return values, np.clip(np.stack([heights - bounds[:, 0], bounds[:, 1] - heights]), 0, None)


ERROR_BAR = {"capsize": 2, "error_kw": {"elinewidth": 0.8, "ecolor": "#252525"}}


def plot_sa_ga(summary: dict[str, Any], path: Path, split: str | None = None) -> None:
    """One column per grounder, rows SA and GA; bars per category, one per level and overall.

    ``split``: that object split's episodes only (default: all episodes)."""
    sections = grounder_sections(summary, split)
    config = summary["meta"]["config"]
    categories = [c for c in CATEGORIES if c in config["categories"]]
    groups = [str(level) for level in config["levels"]] + ["Ov"]
    figure, axes = plt.subplots(2, len(sections), figsize=(1.0 + 4.2 * len(sections), 6.0), squeeze=False, sharey=True)
    x = np.arange(len(categories) + 1)
    width = 0.8 / len(groups)
    for column, (name, section) in enumerate(sections.items()):
        for row, metric in enumerate(("sa", "ga")):
            axis = axes[row, column]
            for offset, group in enumerate(groups):
                per_category = section["by_category"] if group == "Ov" else section["by_cell"].get(group, {})
                total = section["overall"] if group == "Ov" else section["by_level"].get(group)
                values, errors = _bars([per_category.get(c) for c in categories] + [total], metric)
                axis.bar(
                    x + (offset - (len(groups) - 1) / 2) * width,
                    values,
                    width,
                    yerr=errors,
                    **ERROR_BAR,
                    color=LEVEL_COLORS[group],
                    label="all levels" if group == "Ov" else f"level {group}",
                )
            axis.set_xticks(x, [CATEGORY_HEADINGS[c] for c in categories] + ["Ov"], fontsize=8)
            axis.set_ylim(0, 105)
            axis.grid(axis="y", alpha=0.3)
            axis.set_title(f"{name}: {metric.upper()}", fontsize=10)
            if column == 0:
                axis.set_ylabel(f"{metric.upper()} (%)")
    figure.legend(*axes[0, 0].get_legend_handles_labels(), loc="lower center", ncol=len(groups), fontsize=8)
    objects = "" if split is None else f"{split} objects, "
    figure.suptitle(
        f"SA and GA per category and level ({objects}{config['episodes_per_cell']} episode(s) per cell, 95 % intervals)",
        fontsize=11,
    )
    figure.tight_layout(rect=(0, 0.05, 1, 1))
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_iou_by_count(summary: dict[str, Any], path: Path) -> None:
    """mIoU of the asked queries by their attribute count A, one bar per grounder, n above each bar."""
    sections = grounder_sections(summary)
    counts = [str(a) for a in range(1, MAX_ATTRIBUTE_BIN + 1)]
    figure, axis = plt.subplots(figsize=(6.5, 3.8))
    x = np.arange(len(counts))
    width = 0.8 / max(1, len(sections))
    for offset, (name, section) in enumerate(sections.items()):
        groups = section["by_attribute_count"]
        values = [100 * groups[a]["miou"] if a in groups else np.nan for a in counts]
        bars = axis.bar(x + (offset - (len(sections) - 1) / 2) * width, values, width, label=name)
        for bar, a in zip(bars, counts, strict=True):
            # n above each bar; "n=0" on the axis where no asked query had that many attributes
            n, height = (groups[a]["n"], bar.get_height()) if a in groups else (0, 0.0)
            axis.annotate(f"n={n}", (bar.get_x() + bar.get_width() / 2, height), ha="center", va="bottom", fontsize=7)
    axis.set_xticks(x, [f"A={a}" + ("+" if a == counts[-1] else "") for a in counts])
    axis.set_ylim(0, 110)
    axis.set_ylabel("mIoU (%)")
    axis.set_title("IoU by the asked query's attribute count", fontsize=10)
    axis.grid(axis="y", alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_splits(summary: dict[str, Any], path: Path) -> None:
    """Ov-SA and Ov-GA per object split, one bar per grounder: what generalisation to novel objects costs."""
    sections = grounder_sections(summary)
    splits = summary["meta"]["config"]["objects"]
    figure, axes = plt.subplots(1, 2, figsize=(9.0, 3.8), sharey=True)
    x = np.arange(len(splits))
    width = 0.8 / max(1, len(sections))
    for axis, metric in zip(axes, ("sa", "ga"), strict=True):
        for offset, (name, section) in enumerate(sections.items()):
            values, errors = _bars(
                [section["by_split"][split]["overall"] if split in section["by_split"] else None for split in splits],
                metric,
            )
            axis.bar(
                x + (offset - (len(sections) - 1) / 2) * width, values, width, yerr=errors, **ERROR_BAR, label=name
            )
        axis.set_xticks(x, splits)
        axis.set_ylim(0, 105)
        axis.grid(axis="y", alpha=0.3)
        axis.set_title(f"Ov-{metric.upper()} per object split (95 % intervals)", fontsize=10)
    axes[0].set_ylabel("percent")
    # Below the axes: inside, it would hide the tallest bars.
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=min(len(sections), 6), fontsize=8)
    figure.tight_layout(rect=(0, 0.08, 1, 1))
    figure.savefig(path, dpi=110)
    plt.close(figure)


def write_plots(summary: dict[str, Any], folder: Path) -> list[Path]:
    """The figures into ``folder`` (created): ``splits.png``, ``sa_ga_<split>.png`` per object split and
    ``iou_by_count.png`` (all episodes); returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    plot_splits(summary, folder / "splits.png")
    paths = [folder / "splits.png"]
    for split in summary["meta"]["config"]["objects"]:
        paths.append(folder / f"sa_ga_{split}.png")
        plot_sa_ga(summary, paths[-1], split)
    paths.append(folder / "iou_by_count.png")
    plot_iou_by_count(summary, paths[-1])
    return paths
