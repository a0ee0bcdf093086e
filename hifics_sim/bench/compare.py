"""``hifics-bench compare DIR_A DIR_B``: paired differences between the agents of two finished runs.

Both runs must share every setting but their grounders and grasp planners (same seed, splits, cells,
views, episodes, catalog, image size, protocol), so that their episodes are the same scenes; episodes
are matched by object split, level, category, seed, phrasing and conditions (``summary.pair_key``), and
only present-target episodes are paired, as in a run's own summary: absent-target ones have no SA or GA
(their no-target accuracy is in each run's summary), so runs that differ in ``absent_share`` alone are
compared on the present-target episodes they share. Every agent
(grounder, or grounder + planner) of A is compared with every agent of B, same-named ones included (a
grounder against its own earlier run, or the same grounder with another planner). Nothing is written
into either folder: a results.jsonl cut short by a kill is read up to its last complete line, untouched.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.language import present_records
from hifics_sim.bench.plan import BenchConfig, config_differences, record_agent
from hifics_sim.bench.results import CONFIG_FILE, RESULTS_FILE, planned_records, read_results
from hifics_sim.bench.summary import compare_records, sort_records
from hifics_sim.bench.tables import comparison_table
from hifics_sim.bench.text import printable


def load_run(folder: Path) -> tuple[BenchConfig, list[dict[str, Any]]]:
    """A run folder's config and its planned episodes' records, in the config's order; reads only."""
    path = Path(folder) / CONFIG_FILE
    try:
        config = BenchConfig.from_json(json.loads(path.read_text()))
    except FileNotFoundError as error:
        raise BenchError(f"{str(folder)!r} holds no benchmark run (no {CONFIG_FILE})") from error
    except (ValueError, TypeError) as error:
        raise BenchError(f"{path} is not a benchmark config: {error}") from error
    records = planned_records(read_results(Path(folder) / RESULTS_FILE, repair=False), config)
    return config, sort_records(records, config)


def compare_runs(folder_a: Path, folder_b: Path) -> dict[str, Any]:
    """Every agent of run A against every agent of run B, paired on the episodes both have.

    Args:
        folder_a: a finished (or partial) ``hifics-bench`` run folder.
        folder_b: another, of the same config but for its grounders, grasp planners and absent-target share.

    Returns:
        summary.json-style ``comparisons`` entries, labelled 'A:name' and 'B:name'.

    Raises:
        BenchError: a folder holds no run, or the configs differ in more than grounders, planners and
            absent-target share.
    """
    config_a, records_a = load_run(folder_a)
    config_b, records_b = load_run(folder_b)
    records_a, records_b = present_records(records_a), present_records(records_b)
    differences = [
        line
        for line in config_differences(config_a, config_b)
        if not line.startswith(("grounders:", "grasp_planners:", "absent_share:"))
    ]
    if differences:
        raise BenchError(
            f"the runs in {str(folder_a)!r} and {str(folder_b)!r} differ in more than their grounders, grasp "
            f"planners and absent-target share, so their episodes are not the same scenes: {'; '.join(differences)}"
        )
    comparisons = [
        compare_records(
            [r for r in records_a if record_agent(r, config_a) == a],
            [r for r in records_b if record_agent(r, config_b) == b],
            f"A:{a}",
            f"B:{b}",
            config_a.objects,
        )
        for a in config_a.agents
        for b in config_b.agents
    ]
    return {"a": str(folder_a), "b": str(folder_b), "config": config_a.to_json(), "comparisons": comparisons}


def comparison_markdown(result: dict[str, Any]) -> str:
    return f"A = {result['a']}, B = {result['b']}\n\n{comparison_table(result['comparisons'])}\n"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hifics-bench compare",
        description="Paired SA and GA differences between every agent (grounder, or grounder + grasp planner) of "
        "run A and every agent of run B, on the present-target episodes both finished (absent-target ones are scored "
        "apart, in each run's summary); the runs must differ in their grounders, grasp planners and --absent-share "
        "only. Prints a table; writes nothing into either folder.",
    )
    parser.add_argument("run_a", type=Path, metavar="DIR_A", help="a hifics-bench output folder")
    parser.add_argument(
        "run_b", type=Path, metavar="DIR_B", help="another one, on the same config but grounders and planners"
    )
    parser.add_argument(
        "--out", type=Path, metavar="FILE", help="also write the comparison: JSON if FILE ends in .json, else markdown"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = compare_runs(args.run_a, args.run_b)
    except BenchError as error:
        parser.exit(2, printable(f"hifics-bench compare: error: {error}\n"))
    markdown = comparison_markdown(result)
    print(printable(markdown), end="")
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n" if args.out.suffix == ".json" else markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
