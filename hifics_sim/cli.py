"""The ``hifics-sim`` command line: pictures of the simulator, dataset export, grounder training."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from assets.object_asset import SPLITS
from hifics_sim.argtypes import add_object_pack_option, positive_int, scene_level


def cmd_render(args: argparse.Namespace) -> None:
    from hifics_sim.figures import hstack_images, label, save_png
    from hifics_sim.rendering import CameraRenderer
    from hifics_sim.robot import OVERVIEW_CAMERA
    from hifics_sim.world import TabletopWorld
    from scenes import sample_scene

    world = TabletopWorld()
    scene = sample_scene(args.level, args.seed, world=world)
    with CameraRenderer(world.model, 640, 480, quality=args.quality) as renderer:
        renderer.set_geom_objects(world.scene_index_of_geoms())
        wrist = renderer.render(world.data, "wrist", depth=False, segmentation=False).rgb
        overview = renderer.render(world.data, OVERVIEW_CAMERA, depth=False, segmentation=False).rgb
    image = hstack_images(
        [label(wrist, f"wrist camera (observe), level {scene.level}, seed {scene.seed}"), label(overview, "overview")]
    )
    save_png(args.out, image)
    world.close()
    print(f"wrote {args.out} ({image.shape[1]}x{image.shape[0]})")


def cmd_scene(args: argparse.Namespace) -> None:
    from hifics_sim.scene_figure import scene_figure

    scene_figure(
        args.level,
        args.seed,
        args.out,
        target_category=args.target_category,
        objects=args.objects,
        object_packs=args.object_packs,
    )
    print(f"wrote {args.out}")


def cmd_assets(args: argparse.Namespace) -> None:
    from assets.contact_sheet import render_contact_sheet, render_split_sheets

    packs = args.object_packs
    if args.split == "per-split":
        paths = render_split_sheets(args.out, args.tile_size, args.columns, object_packs=packs)
    else:
        split = None if args.split == "all" else args.split
        paths = [render_contact_sheet(args.out, args.tile_size, args.columns, split, object_packs=packs)]
    for path in paths:
        print(f"wrote {path}")


def cmd_fetch_pack(args: argparse.Namespace) -> None:
    from assets.packs import load_pack
    from assets.robosuite_pack import fetch_robosuite_pack

    folder = fetch_robosuite_pack(args.out)
    pack = load_pack(folder)  # prepares it once here, so later runs start from the cache
    print(f"{pack.name} pack ({pack.license}): {len(pack.objects)} objects in {folder}")
    for asset in pack.objects:
        print(f"  {asset.variant}: {asset.name} ({asset.category}, {asset.split})")


def cmd_conditions(args: argparse.Namespace) -> None:
    import cv2
    import numpy as np

    from hifics_sim.conditions import single_changes
    from hifics_sim.env import HiFiCSGraspEnv
    from hifics_sim.figures import label, save_png

    env = HiFiCSGraspEnv(level=args.level, image_size=(320, 240))
    tiles = []
    # calibrated camera jitter renders what uncalibrated does (only the reported pose differs)
    for conditions in (c for c in single_changes() if c.camera_jitter != "calibrated"):
        obs, _ = env.reset(seed=args.seed, options={"conditions": conditions})
        # One fixed depth range for every column, so that noise and holes (black) compare.
        near, far = 0.25, 0.55
        scaled = np.clip((far - obs["depth"]) / (far - near), 0.0, 1.0)
        depth = cv2.cvtColor(
            cv2.applyColorMap((255 * scaled).astype(np.uint8), cv2.COLORMAP_VIRIDIS), cv2.COLOR_BGR2RGB
        )
        depth[obs["depth"] == 0] = 0
        tiles.append(
            np.concatenate([label(obs["rgb"], conditions.label, scale=0.45), label(depth, "depth", scale=0.45)])
        )
    env.close()
    rows = [tiles[i : i + args.columns] for i in range(0, len(tiles), args.columns)]
    rows[-1] += [np.zeros_like(tiles[0])] * (args.columns - len(rows[-1]))
    image = np.concatenate([np.concatenate(row, axis=1) for row in rows])
    save_png(args.out, image)
    print(f"wrote {args.out} ({image.shape[1]}x{image.shape[0]}, {len(tiles)} conditions)")


def _add_render(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("render", help="render the wrist view and the overview of a scene side by side")
    parser.add_argument("--out", required=True, help="output PNG path")
    parser.add_argument("--level", type=scene_level, default=3, help="scene level 1-3 (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument("--quality", choices=("fast", "high"), default="high", help="render quality (default high)")
    parser.set_defaults(func=cmd_render)


def _add_scene(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scene", help="top view of a scene with the target outlined and its query ladder")
    parser.add_argument("--out", required=True, help="output PNG path")
    parser.add_argument("--level", type=scene_level, default=3, help="scene level 1-3 (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument("--target-category", default=None, help="force the target's category")
    parser.add_argument(
        "--objects",
        choices=SPLITS,
        default="seen",
        help="the target's object split: seen (default), novel-instance or novel-class",
    )
    add_object_pack_option(parser)
    parser.set_defaults(func=cmd_scene)


def _add_conditions(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "conditions", help="the same scene under every robustness condition: wrist RGB over depth, one column each"
    )
    parser.add_argument("--out", required=True, help="output PNG path")
    parser.add_argument("--level", type=scene_level, default=2, help="scene level 1-3 (default 2)")
    parser.add_argument("--seed", type=int, default=3, help="scene seed (default 3)")
    parser.add_argument("--columns", type=positive_int, default=6, help="conditions per row (default 6)")
    parser.set_defaults(func=cmd_conditions)


def _add_assets(sub: argparse._SubParsersAction) -> None:
    description = (
        "Contact sheets of the object catalog: one render per object, labelled with its colour, name, "
        "size, mass and split. By default one sheet per split: --out sheet.png writes "
        + ", ".join(f"sheet_{split}.png" for split in SPLITS)
        + ". --split SPLIT writes that split's sheet to --out; --split all puts every object on one sheet."
    )
    parser = sub.add_parser(
        "assets", help="contact sheets of the catalog objects, one per split", description=description
    )
    parser.add_argument("--out", required=True, help="output PNG path (per split: the stem gains _<split>)")
    parser.add_argument(
        "--split", choices=("per-split", "all", *SPLITS), default="per-split", help="which objects (default per-split)"
    )
    parser.add_argument(
        "--tile-size", type=positive_int, default=256, help="tile width and height in pixels (default 256)"
    )
    parser.add_argument("--columns", type=positive_int, default=6, help="tiles per row (default 6)")
    add_object_pack_option(parser)
    parser.set_defaults(func=cmd_assets)


def _add_fetch_pack(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "fetch-pack",
        help="download a peer project's objects as an asset pack (robosuite, MIT) and prepare them",
        description="Download the robosuite 1.5.2 wheel without installing it (sha256-checked), extract its "
        "objects that fit the paper's categories with their textures and licence, write pack.json, and prepare "
        "the objects once (convex hulls, mass, a drop test). Use the folder with --object-pack.",
    )
    parser.add_argument("name", choices=("robosuite",), help="which pack")
    parser.add_argument(
        "--out",
        default=None,
        help="pack folder: new, empty or an earlier fetch; a folder with other files is refused, never deleted "
        "(default: ~/.cache/hifics_sim/robosuite-pack)",
    )
    parser.set_defaults(func=cmd_fetch_pack)


def _add_module_command(
    sub: argparse._SubParsersAction, name: str, help_text: str, module: str, selected: bool
) -> None:
    """A subcommand whose options and body live in ``module`` (``add_arguments`` / ``run``).

    Only the selected subcommand's module is imported (some import torch), so ``hifics-sim --help``
    and the light subcommands start fast.
    """
    import importlib

    parser = sub.add_parser(name, help=help_text, description=help_text)
    if selected:
        target = importlib.import_module(module)
        target.add_arguments(parser)
        parser.set_defaults(func=target.run)


MODULE_COMMANDS: tuple[tuple[str, str, str], ...] = (
    (
        "export-dataset",
        "render referring-segmentation data (RGB, depth, masks, queries) in the HiFi-CS format",
        "hifics_sim.export",
    ),
    (
        "pretrain-clip",
        "contrastively pretrain the small CLIP backbone on exported renders (resumable)",
        "grounding.training.pretrain_clip",
    ),
    (
        "recolour-dataset",
        "add recoloured copies of an exported split's objects, queries rewritten to match",
        "grounding.training.recolour",
    ),
    (
        "train-grounder",
        "train the HiFi-CS decoder on an exported data set (frozen CLIP backbone)",
        "grounding.training.train_cli",
    ),
    (
        "eval-grounder",
        "evaluate any registered grounder on an exported split (mIoU, P@X, IoU by A)",
        "grounding.evaluate",
    ),
    (
        "models",
        "every registered grounder: the extra it needs, its checkpoints and whether they are here, size, "
        "licence, devices",
        "grounding.models",
    ),
)

BUILTIN_COMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_render,
    _add_scene,
    _add_assets,
    _add_fetch_pack,
    _add_conditions,
)


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hifics-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in BUILTIN_COMMANDS:
        add(sub)
    chosen = next((token for token in argv if not token.startswith("-")), None)
    for name, help_text, module in MODULE_COMMANDS:
        _add_module_command(sub, name, help_text, module, selected=name == chosen)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv).parse_args(argv)
    try:
        status = args.func(args)
    except (ValueError, OSError, RuntimeError) as error:
        print(f"hifics-sim {args.command}: error: {error}", file=sys.stderr)
        return 2
    return int(status or 0)


if __name__ == "__main__":
    raise SystemExit(main())
