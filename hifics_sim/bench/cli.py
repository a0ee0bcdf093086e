"""``hifics-bench``: the paper's protocol in simulation -> results.jsonl, summary.json, table.md, plots/.

With no arguments it runs every level and category with the default grounders into ./results.
``--resume`` alone continues the run in ``--out`` with the options its config.json pinned.

Exit codes: 0 the run finished and every grounder scored at least one episode; 1 it finished, but a
grounder failed every episode or was stopped (``--max-errors``); 2 the request is wrong (nothing
ran); 3 the run's files could not be written (a full disk, a read-only folder: what was written is
kept, ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from assets import CATEGORIES, SPLITS
from assets.packs import load_packs, pack_paths
from grasping.planners import DEFAULT_PLANNER, available_grasp_planners
from hifics_sim.argtypes import add_object_pack_option, non_negative_int, positive_float, positive_int, scene_level
from hifics_sim.bench.console import console_summary, failed_agents
from hifics_sim.bench.episode_files import SAVE_EPISODES
from hifics_sim.bench.errors import BenchError, OutputWriteError
from hifics_sim.bench.plan import (
    DEFAULT_GROUNDERS,
    DEFAULT_PROTOCOL,
    PAPER_IMAGE_SIZE,
    PROTOCOLS,
    SUITES,
    BenchConfig,
)
from hifics_sim.bench.report import REPORT_FILE
from hifics_sim.bench.resume import resume_arguments
from hifics_sim.bench.runner import (
    BACKENDS,
    CONFIG_FILE,
    DEFAULT_MAX_ERRORS,
    VIDEO_FAILURES,
    Execution,
    rebuild_reports,
    resolve_grasp_planners,
    resolve_grounders,
    run_benchmark,
)
from hifics_sim.bench.server import DEFAULT_BATCH_SIZE
from hifics_sim.bench.summary import grounder_sections
from hifics_sim.bench.text import printable
from hifics_sim.conditions import Conditions, parse_assignments
from scenes.attributes import POSITION_FRAMES
from scenes.language import PHRASINGS


def _video(text: str) -> int | str:
    if text == VIDEO_FAILURES:
        return text
    try:
        return non_negative_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a number of videos or {VIDEO_FAILURES!r}, got {text!r}") from None


def _share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return value


def _category(text: str) -> str:
    if text not in CATEGORIES:
        raise argparse.ArgumentTypeError(f"category must be one of {', '.join(map(repr, CATEGORIES))}, got {text!r}")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hifics-bench",
        description="Run the HiFi-CS referring-grasp protocol in simulation: every (level, category) cell, "
        "the same scenes for every grounder; writes results.jsonl, summary.json, table.md and plots/ to --out. "
        "'hifics-bench compare DIR_A DIR_B' compares two finished runs instead (see its --help).",
    )
    parser.add_argument(
        "--protocol",
        choices=tuple(PROTOCOLS),
        default=DEFAULT_PROTOCOL,
        help="preset of --views and --episodes-per-cell, which override it: "
        + "; ".join(f"{p.name}: {p.description}" for p in PROTOCOLS.values())
        + f" (default {DEFAULT_PROTOCOL})",
    )
    parser.add_argument(
        "--grounder",
        nargs="+",
        dest="grounders",
        metavar="NAME",
        help="registered grounder names or plug-ins 'package.module:ClassName' "
        f"(default: those of {', '.join(DEFAULT_GROUNDERS)} that are registered and load)",
    )
    parser.add_argument(
        "--grasp-planner",
        nargs="+",
        dest="grasp_planners",
        metavar="NAME",
        help="grasp planners: registered names (" + ", ".join(available_grasp_planners()) + ") or plug-ins "
        f"'package.module:ClassName' with a GraspPlanner's sample(); every grounder runs with each, on the same "
        f"scenes, reported as 'grounder + planner' when there are several (default: {DEFAULT_PLANNER})",
    )
    parser.add_argument(
        "--objects",
        nargs="+",
        choices=SPLITS,
        default=list(SPLITS),
        metavar="SPLIT",
        help="object splits, each its own set of cells: seen (objects training data holds), novel-instance "
        "(unseen variants of seen names), novel-class (names no seen object has); default: all three",
    )
    parser.add_argument(
        "--phrasing",
        nargs="+",
        choices=PHRASINGS,
        default=["seen"],
        dest="phrasings",
        metavar="PHRASING",
        help="request vocabularies, each its own set of cells on the same scenes: seen (the frames and synonyms "
        "training exports are written in), novel (frames and synonyms no exported query uses); default: seen",
    )
    parser.add_argument(
        "--position-frame",
        choices=POSITION_FRAMES,
        default="robot",
        help="the frame of position words: robot (left/right/front/back as the robot sees the table, the same in "
        "every view; default) or camera (as each view's image shows it: the query can differ by view)",
    )
    parser.add_argument(
        "--absent-share",
        type=_share,
        default=0.0,
        metavar="F",
        help="also run, on the first F x episodes-per-cell scenes of each cell (rounded up), a request for an "
        "object that is not there (the right answer: an empty mask), scored apart as no-target accuracy and "
        "false-grasp rate; F in [0, 1] (default 0: the paper's tables only)",
    )
    parser.add_argument(
        "--conditions",
        nargs="+",
        metavar="NAME=VALUE",
        default=None,
        help="one set of robustness conditions for every episode, e.g. lighting=dark depth_noise=d455 "
        "(names and values: hifics_sim.conditions; default: nominal)",
    )
    parser.add_argument(
        "--suite",
        choices=tuple(SUITES),
        default=None,
        help="robustness: the same scenes under nominal and each single perturbation "
        f"({', '.join(SUITES['robustness'][1:])}), with each one's paired difference from nominal",
    )
    parser.add_argument(
        "--grounder-arg",
        dest="grounder_args",
        action="extend",
        nargs="+",
        type=_grounder_arg,
        default=None,
        metavar="NAME:KEY=VALUE",
        help="keyword arguments for grounder NAME, repeatable: VALUE is read as JSON when it can be, else as a "
        "string (e.g. grounded-sam:detector=/path/or/hub-id, grounded-sam:box_threshold=0.3); config.json "
        "records them",
    )
    parser.add_argument(
        "--device",
        choices=("auto", "cpu", "cuda"),
        default="auto",
        help="where the grounders run, for those that take a device (oracle and proposals: always the CPU; auto: "
        "cuda when torch sees a GPU, else cpu; config.json records the device used)",
    )
    add_object_pack_option(parser)  # config.json pins each pack's content hash
    parser.add_argument("--levels", nargs="+", type=scene_level, default=[1, 2, 3], help="levels 1-3 (default: 1 2 3)")
    parser.add_argument(
        "--categories",
        nargs="+",
        type=_category,
        default=list(CATEGORIES),
        metavar="CATEGORY",
        help="target categories (default: all five; quote names with spaces, e.g. 'soda can')",
    )
    parser.add_argument(
        "--episodes-per-cell",
        type=positive_int,
        default=None,
        help="episodes per (level, category) cell and object split (default: the protocol's)",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="run seed; episode seeds derive from it (default 0)"
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="parallel workers (default: min(2, CPUs) locally; the cluster's CPUs with Ray)",
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default ./results)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out with the options its config.json pinned (options given again must match): "
        "run the missing episodes, and again those that timed out, lost their worker or were stopped",
    )
    parser.add_argument(
        "--keep-failed",
        action="store_true",
        help="with --resume: keep the episodes that timed out, lost their worker or were stopped, do not rerun them",
    )
    parser.add_argument(
        "--max-errors",
        type=non_negative_int,
        default=DEFAULT_MAX_ERRORS,
        metavar="N",
        help="stop a grounder after N episodes in a row failed; its other episodes are recorded as 'stopped' "
        f"(0: never stop; default {DEFAULT_MAX_ERRORS})",
    )
    parser.add_argument(
        "--views",
        type=int,
        choices=(1, 5),
        default=None,
        help="1 (top view) or the paper's 5 views (default: the protocol's)",
    )
    parser.add_argument(
        "--video",
        type=_video,
        default=0,
        metavar="K|failures",
        help="GIF clips into --out/videos: of the first K episodes of each grounder, or of every failed episode "
        "(each episode is then recorded, which slows it down; default 0: none)",
    )
    parser.add_argument(
        "--save-episodes",
        choices=SAVE_EPISODES,
        default="failures",
        help="whose pictures (each round's masks over the views, the grasp, the lift) the report's episode browser "
        "gets in --out/report/episodes: failed episodes and each cell's first one (default), all, or none",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local process pool, or Ray actors (RAY_ADDRESS selects a cluster)",
    )
    parser.add_argument(
        "--grounder-server",
        choices=("on", "off", "auto"),
        default="auto",
        help="one process per model grounds every worker's views in batches, instead of a copy of the model in "
        "each worker (the oracle always runs in the workers); auto: on when the device is cuda; local backend "
        "only, for now: off with --backend ray (default auto)",
    )
    parser.add_argument(
        "--batch-size",
        type=positive_int,
        default=DEFAULT_BATCH_SIZE,
        metavar="N",
        help=f"with the grounder server: most images in one batch (default {DEFAULT_BATCH_SIZE})",
    )
    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=300.0,
        metavar="SECONDS",
        help="per-episode limit; an episode past it is recorded as failed; also the limit on loading each "
        "grounder before the run (default 300)",
    )
    parser.add_argument(
        "--image-size",
        type=positive_int,
        nargs=2,
        default=list(PAPER_IMAGE_SIZE),
        metavar=("W", "H"),
        help="advanced: wrist image size (default 640 480, the paper's; smaller is faster)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["compare"]:  # a subcommand without subparsers, so 'hifics-bench --out DIR' parses as it always did
        from hifics_sim.bench.compare import main as compare_main

        return compare_main(argv[1:])
    if argv[:1] == ["report"]:
        return report_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.keep_failed and not args.resume:
            raise BenchError("--keep-failed goes with --resume")
        if args.resume and (args.out / CONFIG_FILE).is_file():
            args = resume_arguments(parser, argv, args.out)
        device = _resolve_device(args.device)
        grounder_args = _check_grounder_args(args.grounder_args or [], args.grounders)
        grounders = resolve_grounders(args.grounders, args.timeout, grounder_args, device)
        if not grounders:
            raise BenchError(
                f"none of the default grounders ({', '.join(DEFAULT_GROUNDERS)}) loads; name one with --grounder"
            )
        config = config_from_args(args, grounders, resolve_grasp_planners(args.grasp_planners), grounder_args, device)
        execution = Execution(
            workers=args.workers,
            backend=args.backend,
            timeout_s=args.timeout,
            video=args.video,
            save_episodes=args.save_episodes,
            max_errors=args.max_errors,
            grounder_server={"on": True, "off": False, "auto": None}[args.grounder_server],
            batch_size=args.batch_size,
        )
        summary = run_benchmark(
            config, args.out, execution, resume=args.resume, progress=not args.no_progress, keep_failed=args.keep_failed
        )
    except ValueError as error:  # BenchError, or a config value argparse could not check
        parser.exit(2, printable(f"hifics-bench: error: {error}\n"))
    except OutputWriteError as error:
        parser.exit(3, printable(f"hifics-bench: error: {error}\n"))
    for line in console_summary(summary):
        print(printable(line))
    print(f"wrote {os.path.join(args.out, 'table.md')}, summary.json, results.jsonl, errors.log, plots/")
    print(f"report: {(args.out / REPORT_FILE).resolve().as_uri()} (open it in a browser)")
    for name, section in grounder_sections(summary).items():
        if section.get("deterministic") is False:
            print(
                printable(
                    f"hifics-bench: warning: {name} gave different masks for the same input (its first episode's "
                    "first round, predicted twice): its scores may not reproduce"
                ),
                file=sys.stderr,
            )
    failed = failed_agents(summary)
    if failed:
        print(
            printable(
                "hifics-bench: FAILED: "
                + "; ".join(f"{name} {why}" for name, why in failed.items())
                + f" (see {os.path.join(args.out, 'errors.log')}); exit code 1"
            ),
            file=sys.stderr,
        )
        return 1
    return 0


def build_report_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hifics-bench report",
        description="Write a run's summary.json, table.md, plots/ and report/index.html again from its config.json and "
        "results.jsonl (e.g. after an interrupted run, or with a newer hifics-sim); runs nothing.",
    )
    parser.add_argument("run", type=Path, metavar="DIR", help="the run's folder (its --out)")
    return parser


def report_main(argv: Sequence[str]) -> int:
    parser = build_report_parser()
    args = parser.parse_args(argv)
    try:
        rebuild_reports(args.run)
    except ValueError as error:  # BenchError, or a config.json that does not parse
        parser.exit(2, printable(f"hifics-bench report: error: {error}\n"))
    except OutputWriteError as error:
        parser.exit(3, printable(f"hifics-bench report: error: {error}\n"))
    print(f"report: {(args.run / REPORT_FILE).resolve().as_uri()}")
    return 0


def _grounder_arg(text: str) -> tuple[str, str, str]:
    """argparse type of ``--grounder-arg NAME:KEY=VALUE``: (NAME, KEY, VALUE as JSON). NAME may hold ':'
    itself (a plug-in, a general hybrid), so KEY is what follows its last ':'."""
    left, equals, value = text.partition("=")
    name, colon, key = left.rpartition(":")
    if not (equals and colon and name and key.isidentifier()):
        raise argparse.ArgumentTypeError(f"expected NAME:KEY=VALUE (e.g. grounded-sam:box_threshold=0.3), got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value  # a bare string such as a path or a hub id
    return name, key, json.dumps(parsed, sort_keys=True)


def _check_grounder_args(grounder_args: list, grounders: list[str] | None) -> tuple[tuple[str, str, str], ...]:
    """The arguments, each of which must name a grounder of the run: one of ``--grounder``, or without it
    one of the defaults (which a default then must load with, see ``resolve_grounders``)."""
    strays = sorted({name for name, _, _ in grounder_args if name not in (grounders or DEFAULT_GROUNDERS)})
    if strays and grounders is not None:
        raise BenchError(f"--grounder-arg names {strays}, not among --grounder {list(grounders)}")
    if strays:
        raise BenchError(
            f"--grounder-arg names {strays}, not among the default grounders {list(DEFAULT_GROUNDERS)}; "
            "name the grounder with --grounder"
        )
    return tuple(grounder_args)


def _resolve_device(device: str) -> str:
    if device == "cpu":
        return device
    import torch

    if device == "cuda" and not torch.cuda.is_available():
        raise BenchError("--device cuda: torch sees no CUDA GPU here; use --device cpu")
    return "cuda" if torch.cuda.is_available() else "cpu"


def config_from_args(
    args: argparse.Namespace,
    grounders: tuple[str, ...],
    grasp_planners: tuple[str, ...] = (DEFAULT_PLANNER,),
    grounder_args: tuple[tuple[str, str, str], ...] = (),
    device: str = "cpu",
) -> BenchConfig:
    """The run's config: the protocol's views and episodes per cell unless given explicitly."""
    protocol = PROTOCOLS[args.protocol]
    if args.suite is not None and args.conditions is not None:
        raise BenchError("give either --conditions or --suite, not both")
    if args.suite is not None:
        conditions = SUITES[args.suite]
    else:
        conditions = (Conditions.from_mapping(parse_assignments(args.conditions or [])).label,)
    packs = tuple((str(pack.path), pack.content_hash) for pack in load_packs(pack_paths(args.object_packs)))
    return BenchConfig(
        grounders=grounders,
        objects=args.objects,
        phrasings=args.phrasings,
        absent_share=args.absent_share,
        position_frame=args.position_frame,
        levels=args.levels,
        categories=args.categories,
        episodes_per_cell=protocol.episodes_per_cell if args.episodes_per_cell is None else args.episodes_per_cell,
        seed=args.seed,
        views=protocol.views if args.views is None else args.views,
        protocol=protocol.name,
        image_size=tuple(args.image_size),
        conditions=conditions,
        object_packs=packs,
        grasp_planners=grasp_planners,
        grounder_args=tuple(arg for arg in grounder_args if arg[0] in grounders),
        device=device,
    )


if __name__ == "__main__":
    sys.exit(main())
