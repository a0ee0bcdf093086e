"""Proposal quality of the ``proposals`` grounder on held-out scenes.

    python -m benchmarks.diagnostics.proposal_recall [--scenes 50] [--level 3] [--seed-base 3000000] [--no-camera]

Scenes are the export's test seeds (``SPLIT_SEED_BASE["test"] + i``), rendered from the observe pose.
For the target of each scene and, separately, for every visible object: the best IoU of any
proposal with the ground-truth visible mask. Printed: recall@0.5 (share with best IoU >= 0.5),
mean best IoU, proposals per scene, and ``propose`` wall time per 640x480 frame. ``--no-camera``
passes no camera (table plane by RANSAC, default intrinsics), as for exported data.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import hifics_sim  # noqa: F401  (selects headless EGL before mujoco loads)

# isort: split
import numpy as np

from grounding.metrics import mask_iou
from grounding.proposals import ObjectProposer
from hifics_sim.export import SPLIT_SEED_BASE
from hifics_sim.world import TabletopWorld
from scenes import sample_scene


def best_iou(proposals: list[np.ndarray], mask: np.ndarray) -> float:
    return max((mask_iou(p, mask) for p in proposals), default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=50, help="number of scenes (default 50)")
    parser.add_argument("--level", type=int, default=3, choices=(1, 2, 3), help="scene level (default 3)")
    parser.add_argument("--seed-base", type=int, default=SPLIT_SEED_BASE["test"], help="first seed (export test base)")
    parser.add_argument("--no-camera", action="store_true", help="propose without the camera (RANSAC table plane)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = parser.parse_args()
    if args.scenes < 1:
        parser.error("--scenes must be >= 1")

    world = TabletopWorld()
    proposer = ObjectProposer()
    target_ious, object_ious, counts, seconds = [], [], [], []
    for index in range(args.scenes):
        scene = sample_scene(args.level, args.seed_base + index, world=world)
        frame = world.render_wrist()
        camera = None if args.no_camera else {"intrinsics": frame.intrinsics, "pose": frame.camera_pose}
        start = time.perf_counter()
        proposals = proposer.propose(frame.rgb, frame.depth, camera)
        seconds.append(time.perf_counter() - start)
        counts.append(len(proposals))
        for obj in np.unique(frame.segmentation):
            if obj < 0:
                continue
            iou = best_iou(proposals, frame.segmentation == obj)
            object_ious.append(iou)
            if obj == scene.target:
                target_ious.append(iou)

    figures = {
        "scenes": args.scenes,
        "level": args.level,
        "camera": not args.no_camera,
        "target_recall_at_0.5": float(np.mean(np.array(target_ious) >= 0.5)),
        "target_mean_best_iou": float(np.mean(target_ious)),
        "objects": len(object_ious),
        "object_recall_at_0.5": float(np.mean(np.array(object_ious) >= 0.5)),
        "object_mean_best_iou": float(np.mean(object_ious)),
        "proposals_per_scene": float(np.mean(counts)),
        "propose_ms_median": 1000 * statistics.median(seconds),
        "propose_ms_max": 1000 * max(seconds),
    }
    if args.json:
        print(json.dumps(figures, indent=1))
        return
    print(f"level {args.level}, {args.scenes} scenes from seed {args.seed_base}, camera: {figures['camera']}")
    print(
        f"target:      recall@0.5 = {100 * figures['target_recall_at_0.5']:.1f} %   "
        f"mean best IoU = {figures['target_mean_best_iou']:.3f}"
    )
    print(
        f"all objects: recall@0.5 = {100 * figures['object_recall_at_0.5']:.1f} %   "
        f"mean best IoU = {figures['object_mean_best_iou']:.3f}   (n = {figures['objects']})"
    )
    print(
        f"proposals per scene = {figures['proposals_per_scene']:.2f}   propose: median "
        f"{figures['propose_ms_median']:.0f} ms, max {figures['propose_ms_max']:.0f} ms per frame"
    )


if __name__ == "__main__":
    main()
