"""What ``hifics-bench`` prints when a run ends: each grounder's figures on a few lines, and which
grounders make the run fail (exit code 1)."""

from __future__ import annotations

from hifics_sim.bench.plan import GA_HALF_WIDTH_TARGET, SA_HALF_WIDTH_TARGET
from hifics_sim.bench.summary import grounder_sections
from hifics_sim.bench.worker import STOPPED_ERROR


def failed_agents(summary: dict) -> dict[str, str]:
    """The grounders (agents) of a finished run that make it fail, each with why."""
    failed = {}
    for name, section in grounder_sections(summary).items():
        overall, by_type = section["overall"], section["errors_by_type"]
        if STOPPED_ERROR in by_type:
            failed[name] = f"was stopped after errors in a row ({by_type[STOPPED_ERROR]} episodes not run)"
        elif overall["episodes"] and overall["errors"] == overall["episodes"]:
            failed[name] = f"failed all {overall['episodes']} of its episodes"
    return failed


def console_summary(summary: dict) -> list[str]:
    """Per grounder: Ov-SA and Ov-GA with their intervals, per split, errors, and the episodes per cell
    that the targets ask for at the measured spread."""
    lines = []
    conditions = summary["meta"]["config"].get("conditions", [])
    if len(conditions) > 1:
        lines.append(
            f"(each line pools the {len(conditions)} condition sets; per set: the Robustness table in table.md)"
        )
    for name, section in grounder_sections(summary).items():
        overall = section["overall"]
        by_type = ", ".join(f"{error_type} {count}" for error_type, count in section["errors_by_type"].items())
        per_split = "  ".join(
            f"{split} SA {part['overall']['sa']:.1f} GA {part['overall']['ga']:.1f}"
            for split, part in section["by_split"].items()
        )
        lines.append(
            f"{name}: SA {_with_interval(overall, 'sa')}  GA {_with_interval(overall, 'ga')}"
            f"  episodes {overall['episodes']}  errors {overall['errors']}"
            + (f" ({by_type})" if by_type else "")
            + f"  [{per_split}]"
        )
        needed = section["sample_size"]["episodes_per_cell"]
        if needed["sa"] is not None:
            lines.append(
                f"  episodes per cell for SA +-{SA_HALF_WIDTH_TARGET:g}: {needed['sa']}, "
                f"for GA +-{GA_HALF_WIDTH_TARGET:g}: {needed['ga']}"
                f" (at SA std {section['sample_size']['sa_std']:.1f}, GA std {section['sample_size']['ga_std']:.1f})"
            )
        if "no_target" in section:
            no_target = section["no_target"]
            lines.append(
                f"  absent targets: no-target accuracy {no_target['no_target_accuracy']:.1f}  false-grasp rate "
                f"{no_target['false_grasp_rate']:.1f}  episodes {no_target['episodes']}"
            )
    return lines


def _with_interval(scores: dict, metric: str) -> str:
    low, high = scores[f"{metric}_ci"]
    return f"{scores[metric]:.1f} [{low:.1f}, {high:.1f}]"
