"""summary.json -> table.md in the paper's layouts: Table 5 (SA/GA by category and level) and Table 3 (IoU)."""

from __future__ import annotations

from typing import Any

from assets import CATEGORIES
from hifics_sim.bench.summary import MAX_ATTRIBUTE_BIN, grounder_sections

CATEGORY_HEADINGS = {
    "fruit": "Fruit",
    "soda can": "Soda",
    "food container": "Container",
    "spray bottle": "Spray",
    "hardware": "Hardware",
}
MISSING = "–"


def _percent(value: float | None, digits: int = 1) -> str:
    return MISSING if value is None else f"{value:.{digits}f}"


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def table5(summary: dict[str, Any], split: str | None = None) -> str:
    """Rows grounder x level 1/2/3/Ov; per category SA and GA, then Ov-SA and Ov-GA (percent).

    ``split``: that object split's episodes only (default: all episodes)."""
    sections = grounder_sections(summary, split)
    config = summary["meta"]["config"]
    categories = [c for c in CATEGORIES if c in config["categories"]]
    header = ["Method", "Level"]
    for category in categories:
        header += [f"{CATEGORY_HEADINGS[category]} SA", f"{CATEGORY_HEADINGS[category]} GA"]
    header += ["Ov-SA", "Ov-GA"]
    lines = [_row(header), _row(["---"] * len(header))]
    for name, section in sections.items():
        rows = [
            (str(level), section["by_cell"].get(str(level), {}), section["by_level"].get(str(level)))
            for level in config["levels"]
        ]
        rows.append(("Ov", section["by_category"], section["overall"]))
        for level_label, per_category, row_total in rows:
            cells = [f"`{name}`", level_label]
            for category in categories:
                cell = per_category.get(category)
                cells += [_percent(cell and cell["sa"]), _percent(cell and cell["ga"])]
            cells += [_percent(row_total and row_total["sa"]), _percent(row_total and row_total["ga"])]
            lines.append(_row(cells))
    caption = (
        f"**Table 5 layout{_split_label(split)}.** SA / GA in percent, {config['episodes_per_cell']} episode(s) "
        "per (level, category) "
        f"cell, {config['views']} view(s), seed {config['seed']}. A cell is the mean over its episodes; **Ov** "
        "(row and columns) is the mean over all episodes it spans, not a mean of cell means."
    )
    return "\n".join([caption, "", *lines])


def table3(summary: dict[str, Any], split: str | None = None) -> str:
    """Rows grounder; mIoU, mIoU by attribute count A = 1..4 (n in parentheses), P@50..P@90 (percent).

    ``split``: that object split's episodes only (default: all episodes)."""
    sections = grounder_sections(summary, split)
    thresholds = sorted(
        {key for section in sections.values() for key in section["precision"]}, key=lambda k: int(k[2:])
    )
    counts = [str(a) for a in range(1, MAX_ATTRIBUTE_BIN + 1)]
    header = ["Method", "mIoU", *[f"A={a}" + ("+" if a == counts[-1] else "") for a in counts], *thresholds]
    lines = [_row(header), _row(["---"] * len(header))]
    for name, section in sections.items():
        miou = section["overall"]["miou"]
        cells = [f"`{name}`", _percent(None if miou is None else 100 * miou, 2)]
        for a in counts:
            group = section["by_attribute_count"].get(a)
            cells.append(MISSING if group is None else f"{100 * group['miou']:.2f} ({group['n']})")
        cells += [
            _percent(100 * section["precision"][key], 2) if key in section["precision"] else MISSING
            for key in thresholds
        ]
        lines.append(_row(cells))
    caption = (
        f"**Table 3 layout{_split_label(split)}.** IoU in percent over every query asked during grounding (each round is one "
        f"sample); A = attribute count of the query (the noun counts as one; A={counts[-1]}+ bins "
        f"{counts[-1]} or more), the number of queries in parentheses; P@X = share of IoUs >= X/100."
    )
    return "\n".join([caption, "", *lines])


def split_table(summary: dict[str, Any]) -> str:
    """Rows grounder; per object split Ov-SA, Ov-GA and mIoU (percent): the open-vocabulary summary."""
    splits = summary["meta"]["config"]["objects"]
    header = ["Method"] + [f"{split} {figure}" for split in splits for figure in ("Ov-SA", "Ov-GA", "mIoU")]
    lines = [_row(header), _row(["---"] * len(header))]
    for name, section in grounder_sections(summary).items():
        cells = [f"`{name}`"]
        for split in splits:
            part = section["by_split"].get(split, {}).get("overall")
            miou = part and part["miou"]
            cells += [_percent(part and part["sa"]), _percent(part and part["ga"]), _percent(miou and 100 * miou)]
        lines.append(_row(cells))
    caption = (
        "**Object splits.** Ov-SA, Ov-GA and mIoU in percent per object split of the target: `seen` scenes hold "
        "only objects training data holds; `novel-instance` targets are unseen variants of seen names, "
        "`novel-class` targets have names no seen object has (both among distractors of every split)."
    )
    return "\n".join([caption, "", *lines, *_error_notes(grounder_sections(summary))])


def table_markdown(summary: dict[str, Any]) -> str:
    """table.md: the split summary, then the paper's Table 5 and Table 3 layouts per object split."""
    parts = ["# hifics-bench results", split_table(summary)]
    for split in summary["meta"]["config"]["objects"]:
        parts += [f"## Objects: {split}", table5(summary, split), table3(summary, split)]
    return "\n\n".join(parts) + "\n"


def _split_label(split: str | None) -> str:
    return "" if split is None else f", {split} objects"


def _error_notes(sections: dict[str, dict[str, Any]]) -> list[str]:
    notes = [
        f"`{name}`: {section['overall']['errors']} episode(s) crashed or timed out (scored SA = GA = 0): "
        + ", ".join(f"{error_type} {count}" for error_type, count in section["errors_by_type"].items())
        + "; tracebacks in errors.log."
        for name, section in sections.items()
        if section["overall"]["errors"]
    ]
    return ["", *notes] if notes else []
