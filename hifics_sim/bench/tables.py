"""summary.json -> table.md in the paper's layouts: Table 5 (SA/GA by category and level) and Table 3 (IoU)."""

from __future__ import annotations

import re
from typing import Any

from assets import CATEGORIES
from hifics_sim.bench.summary import COMPARISONS, MAX_ATTRIBUTE_BIN, grounder_sections
from hifics_sim.bench.text import printable

CATEGORY_HEADINGS = {
    "fruit": "Fruit",
    "soda can": "Soda",
    "food container": "Container",
    "spray bottle": "Spray",
    "hardware": "Hardware",
}
MISSING = "–"
NO_EPISODES = "No episode has finished yet: the tables below are empty."


def _percent(value: float | None, digits: int = 1) -> str:
    return MISSING if value is None else f"{value:.{digits}f}"


def _with_half_width(scores: dict[str, Any] | None, metric: str, scale: float = 1.0) -> str:
    """'mean ± half-width' of a figure (percent); the half-width is half the interval's length."""
    if scores is None or scores[metric] is None:
        return MISSING
    low, high = scores[f"{metric}_ci"]
    return f"{scale * scores[metric]:.1f} ± {scale * (high - low) / 2:.1f}"


def code(text: str, cell: bool = True) -> str:
    """``text`` (a grounder's name: a plug-in may put anything in it) as a markdown code span, in a table
    ``cell`` or not: a fence one backtick longer than the longest run of them inside, padded with a space
    (CommonMark's rule); in a cell ``|`` escaped as ``\\|`` besides (GFM splits a row at any other ``|``, in
    code too; outside a table the backslash would show)."""
    text = text.replace("|", "\\|") if cell else text
    longest = max((len(run) for run in re.findall(r"`+", text)), default=0)
    fence, pad = "`" * (longest + 1), " " if longest else ""
    return f"{fence}{pad}{text}{pad}{fence}"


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
            cells = [code(name), level_label]
            for category in categories:
                cell = per_category.get(category)
                if level_label == "Ov":
                    cells += [_with_half_width(cell, "sa"), _with_half_width(cell, "ga")]
                else:
                    cells += [_percent(cell and cell["sa"]), _percent(cell and cell["ga"])]
            cells += [_with_half_width(row_total, "sa"), _with_half_width(row_total, "ga")]
            lines.append(_row(cells))
    caption = (
        f"**Table 5 layout{_split_label(split)}.** SA / GA in percent, {config['episodes_per_cell']} episode(s) "
        "per (level, category) "
        f"cell, {config['views']} view(s), seed {config['seed']}. A cell is the mean over its episodes (plain, to keep "
        "the table readable: summary.json has its interval too); **Ov** (row and columns) is the mean over all "
        "episodes it spans, not a mean of cell means, ± half the width of its 95 % interval (SA: bootstrap over "
        "episodes; GA: Wilson)."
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
        cells = [code(name), _percent(None if miou is None else 100 * miou, 2)]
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
    """Rows grounder; per object split and over all of them Ov-SA, Ov-GA and mIoU (percent, ± half the
    interval): the open-vocabulary summary."""
    scopes = [*summary["meta"]["config"]["objects"], "all"]

    def part(section: dict[str, Any], scope: str) -> dict[str, Any] | None:
        return section["overall"] if scope == "all" else section["by_split"].get(scope, {}).get("overall")

    caption = (
        "**Object splits.** Ov-SA, Ov-GA and mIoU in percent per object split of the target: `seen` scenes hold "
        "only objects training data holds; `novel-instance` targets are unseen variants of seen names, "
        "`novel-class` targets have names no seen object has (both among distractors of every split); `all`: every "
        "episode of the grounder. ± is half the width of the 95 % interval (SA and mIoU: bootstrap over episodes; GA: Wilson score)."
    )
    return "\n".join([caption, "", *_overall_rows(summary, scopes, part), *_error_notes(grounder_sections(summary))])


def _overall_rows(summary: dict[str, Any], scopes: list[str], part) -> list[str]:
    """A table (header and rows) of each grounder's Ov-SA, Ov-GA and mIoU per scope, ``part(section, scope)``
    giving a scope's figures (None where it has none)."""
    header = ["Method"] + [f"{scope} {figure}" for scope in scopes for figure in ("Ov-SA", "Ov-GA", "mIoU")]
    lines = [_row(header), _row(["---"] * len(header))]
    for name, section in grounder_sections(summary).items():
        cells = [code(name)]
        for scope in scopes:
            figures = part(section, scope)
            cells += [
                _with_half_width(figures, "sa"),
                _with_half_width(figures, "ga"),
                _with_half_width(figures, "miou", 100),
            ]
        lines.append(_row(cells))
    return lines


def comparison_table(comparisons: list[dict[str, Any]]) -> str:
    """Rows (A, B, scope): the paired differences A - B in SA and GA with their intervals and p-values."""
    header = ["A", "B", "Objects", "Pairs", "ΔSA", "ΔSA 95 % CI", "p (SA)", "ΔGA", "ΔGA 95 % CI", "p (GA)"]
    lines = [_row(header), _row(["---"] * len(header))]
    for comparison in comparisons:
        scopes = [("all", comparison["overall"]), *comparison["by_split"].items()]
        for scope, figures in scopes:
            cells = [code(comparison["a"]), code(comparison["b"]), scope, str(figures["episodes"])]
            for metric in ("sa", "ga"):
                paired = figures[metric]
                cells += _paired_cells(paired)
            lines.append(_row(cells))
    caption = (
        "**Paired comparisons.** A − B in percentage points on the episodes both have (the same scenes), all "
        "object splits together and per split; the interval is a paired bootstrap over episodes, p the two-sided "
        "sign-flip permutation test of no difference."
    )
    return "\n".join([caption, "", *lines])


def robustness_table(summary: dict[str, Any]) -> str:
    """Rows grounder x condition set: Ov-SA and Ov-GA (± half the interval), and the paired difference
    from nominal on the same scenes with its interval and p-value."""
    header = [
        "Method",
        "Conditions",
        "Episodes",
        "Ov-SA",
        "Ov-GA",
        "ΔSA vs nominal",
        "p (SA)",
        "ΔGA vs nominal",
        "p (GA)",
    ]
    lines = [_row(header), _row(["---"] * len(header))]
    for name, section in grounder_sections(summary).items():
        for label, figures in section.get("by_conditions", {}).items():
            part = figures["overall"]
            cells = [
                code(name),
                label,
                str(part["episodes"]),
                _with_half_width(part, "sa"),
                _with_half_width(part, "ga"),
            ]
            for metric in ("sa", "ga"):
                paired = figures.get("vs_nominal", {}).get(metric)
                diff, interval, p = _paired_cells(paired)
                cells += [MISSING if paired is None else f"{diff} {interval}", p]
            lines.append(_row(cells))
    caption = (
        "**Robustness.** Per condition set, Ov-SA and Ov-GA in percent (± half the 95 % interval) and the paired "
        "difference from nominal on the same scenes in points, with its paired-bootstrap 95 % interval and "
        "sign-flip p-value. The other tables pool every condition set."
    )
    return "\n".join([caption, "", *lines])


def failure_table(summary: dict[str, Any], name: str) -> str | None:
    """One grounder's failures: rows (split, level, category) with a failure, a column per failure reason,
    and the episodes not grounded on the minimal query; None when it has none."""
    rows = grounder_sections(summary)[name].get("failure_breakdown", [])
    if not rows:
        return None
    reasons = sorted({reason for row in rows for reason in row["reasons"]})
    header = ["Objects", "Level", "Category", "Episodes", *reasons, "SA < 100"]
    lines = [_row(header), _row(["---"] * len(header))]
    for row in rows:
        counts = [str(row["reasons"].get(reason, 0)) for reason in reasons]
        cells = [row["split"], str(row["level"]), CATEGORY_HEADINGS[row["category"]], str(row["episodes"])]
        lines.append(_row([*cells, *counts, str(row["grounding_missed"])]))
    totals = [str(sum(row["reasons"].get(reason, 0) for row in rows)) for reason in reasons]
    missed = str(sum(row["grounding_missed"] for row in rows))
    episodes = grounder_sections(summary)[name]["overall"]["episodes"]
    lines.append(_row(["**all**", "", "", f"**{episodes}**", *(f"**{t}**" for t in totals), f"**{missed}**"]))
    caption = (
        f"**Failures of {code(name, cell=False)}.** Per (object split, level, category) with a failed episode: how "
        "many episodes ended with each grasp failure reason (`error`: the episode did not finish, see errors.log), and how many "
        "were not grounded on the minimal query (SA < 100); cells without failures are left out; **all**: every episode "
        "of the grounder."
    )
    return "\n".join([caption, "", *lines])


def table_markdown(summary: dict[str, Any]) -> str:
    """table.md: the split summary, the paired comparisons (two or more grounders), the paper's Table 5
    and Table 3 layouts per object split, then each grounder's failures."""
    planners = summary["meta"]["config"].get("grasp_planners", ["antipodal"])  # older runs had one planner
    parts = ["# hifics-bench results", f"Grasp planner{'s' if len(planners) > 1 else ''}: {', '.join(planners)}."]
    if not grounder_sections(summary):
        parts.append(NO_EPISODES)
    parts.append(split_table(summary))
    if any("by_conditions" in section for section in grounder_sections(summary).values()):
        parts.append(robustness_table(summary))
    if any("by_phrasing" in section for section in grounder_sections(summary).values()):
        parts.append(phrasing_table(summary))
    if any("no_target" in section for section in grounder_sections(summary).values()):
        parts.append(no_target_table(summary))
    if summary[COMPARISONS]:
        parts.append(comparison_table(summary[COMPARISONS]))
    for split in summary["meta"]["config"]["objects"]:
        parts += [f"## Objects: {split}", table5(summary, split), table3(summary, split)]
    failures = [table for name in grounder_sections(summary) if (table := failure_table(summary, name))]
    if failures:
        parts += ["## Failures", *failures]
    return printable("\n\n".join(parts) + "\n")  # names and messages from plug-ins: no control characters


def _paired_cells(paired: dict[str, Any] | None) -> list[str]:
    """A paired difference as [difference, its 95 % interval, p-value] cells (missing without pairs)."""
    if paired is None:
        return [MISSING] * 3
    low, high = paired["ci"]
    return [f"{paired['diff']:+.1f}", f"[{low:+.1f}, {high:+.1f}]", _p(paired["p"])]


def _p(value: float) -> str:
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def _split_label(split: str | None) -> str:
    return "" if split is None else f", {split} objects"


def _error_notes(sections: dict[str, dict[str, Any]]) -> list[str]:
    notes = [
        f"{code(name, cell=False)}: {section['overall']['errors']} episode(s) crashed or timed out "
        "(scored SA = GA = 0): "
        + ", ".join(f"{error_type} {count}" for error_type, count in section["errors_by_type"].items())
        + "; tracebacks in errors.log."
        for name, section in sections.items()
        if section["overall"]["errors"]
    ]
    return ["", *notes] if notes else []


def phrasing_table(summary: dict[str, Any]) -> str:
    """Rows grounder; per phrasing of the requests Ov-SA, Ov-GA and mIoU (percent, ± half the interval)."""

    def part(section: dict[str, Any], phrasing: str) -> dict[str, Any] | None:
        return section.get("by_phrasing", {}).get(phrasing, {}).get("overall")

    caption = (
        "**Phrasing.** Ov-SA, Ov-GA and mIoU in percent per phrasing of the requests, on the same scenes: `seen` "
        "frames and synonyms are those training exports are written in, `novel` ones occur in no exported "
        "training or validation query. ± is half the width of the 95 % interval."
    )
    return "\n".join([caption, "", *_overall_rows(summary, list(summary["meta"]["config"]["phrasings"]), part)])


def no_target_table(summary: dict[str, Any]) -> str:
    """Rows grounder (x phrasing): the absent-target episodes' no-target accuracy and false-grasp rate."""
    header = ["Method", "Phrasing", "Episodes", "No-target accuracy", "False-grasp rate"]
    lines = [_row(header), _row(["---"] * len(header))]
    for name, section in grounder_sections(summary).items():
        if "no_target" not in section:
            continue
        figures = section["no_target"]
        for phrasing, part in [("all", figures), *figures.get("by_phrasing", {}).items()]:
            cells = [code(name), phrasing, str(part["episodes"])]
            cells += [_with_half_width(part, "no_target_accuracy"), _with_half_width(part, "false_grasp_rate")]
            lines.append(_row(cells))
    caption = (
        "**Absent targets.** Requests for an object that is not in the scene (on the same scenes; left out of "
        "every other table): no-target accuracy, the percentage answered with an empty mask, and the false-grasp "
        "rate, the percentage in which a grasp was sent. ± is half the width of the Wilson 95 % interval."
    )
    return "\n".join([caption, "", *lines])
