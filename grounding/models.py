"""``hifics-sim models``: every registered grounder, what it needs, and whether this machine has it.

For each grounder: the optional extra it needs and whether its packages import, its checkpoints (the
arguments that name them, their default hub ids or files) and whether each is here (a local file or
folder, or in the Hugging Face cache: no network is used), the parameter count, the weights' licence,
and the devices it runs on. The parameter counts and licences of hub checkpoints are their model
cards'; the GPU memory column is what fp32 weights take (4 bytes per parameter), a floor for inference.
"""

from __future__ import annotations

import argparse
import importlib.util
from dataclasses import dataclass

import numpy as np

from grounding.registry import available_grounders


@dataclass(frozen=True)
class Checkpoint:
    """One set of weights a grounder loads: the argument naming it, its default, its size and licence."""

    argument: str  # the keyword of load_grounder / --grounder-arg NAME:ARGUMENT=...
    default: str  # a hub id, or a file shipped with the package
    parameters_m: float  # millions of parameters, as its model card says (a shipped file's are counted)
    licence: str


@dataclass(frozen=True)
class GrounderInfo:
    """What ``hifics-sim models`` reports of one registered grounder."""

    name: str
    extra: str | None  # the pip extra its packages come from; None: the base install
    modules: tuple[str, ...]  # what must import for it to load
    checkpoints: tuple[Checkpoint, ...]
    devices: tuple[str, ...]
    note: str = ""


def _shipped(name: str) -> str:
    from pathlib import Path

    return str(Path(__file__).resolve().parent / "checkpoints" / name)


YOURS = "FILE"  # a checkpoint only the user has: no default
SAM_BASE = Checkpoint("segmenter", "facebook/sam-vit-base", 93.7, "Apache-2.0")
MODELS: dict[str, GrounderInfo] = {
    info.name: info
    for info in (
        GrounderInfo("oracle", None, (), (), ("cpu",), "the ground-truth mask (privileged)"),
        GrounderInfo("proposals", None, ("cv2",), (), ("cpu",), "RGB-D instance proposals, no language"),
        GrounderInfo(
            "hifics-sim",
            None,
            ("torch", "open_clip"),
            (Checkpoint("checkpoint", _shipped("hifics-sim.safetensors"), 9.6, "Apache-2.0 (this project)"),),
            ("cpu", "cuda"),
            "HiFi-CS on the project CLIP, trained here on seen objects",
        ),
        GrounderInfo(
            "hifics",
            None,
            ("torch", "open_clip"),
            (Checkpoint("checkpoint", YOURS, 150.0, "yours"),),
            ("cpu", "cuda"),
            "HiFi-CS from a checkpoint of your own (e.g. on OpenAI CLIP ViT-B/16: 150 M backbone)",
        ),
        GrounderInfo(
            "clip-zeroshot",
            None,
            ("torch", "open_clip", "cv2"),
            (Checkpoint("pretrained", _shipped("clip.safetensors"), 9.1, "Apache-2.0 (this project)"),),
            ("cpu", "cuda"),
            "proposals ranked by the project CLIP",
        ),
        GrounderInfo(
            "hybrid",
            None,
            ("torch", "open_clip", "cv2"),
            (),
            ("cpu", "cuda"),
            "the paper's detector + referring-grounder rule; its parts' checkpoints",
        ),
        GrounderInfo(
            "grounded-sam",
            "zoo",
            ("transformers",),
            (Checkpoint("detector", "IDEA-Research/grounding-dino-tiny", 172.2, "Apache-2.0"), SAM_BASE),
            ("cpu", "cuda"),
            "Grounding DINO boxes -> SAM",
        ),
        GrounderInfo(
            "owlv2-sam",
            "zoo",
            ("transformers",),
            (Checkpoint("detector", "google/owlv2-base-patch16-ensemble", 155.0, "Apache-2.0"), SAM_BASE),
            ("cpu", "cuda"),
            "OWLv2 boxes -> SAM",
        ),
        GrounderInfo(
            "clipseg",
            "zoo",
            ("transformers",),
            (Checkpoint("checkpoint", "CIDAS/clipseg-rd64-refined", 150.7, "Apache-2.0"),),
            ("cpu", "cuda"),
            "CLIPSeg logits -> threshold",
        ),
        GrounderInfo(
            "florence2",
            "zoo",
            ("transformers",),
            (Checkpoint("checkpoint", "florence-community/Florence-2-base", 231.0, "MIT"),),
            ("cpu", "cuda"),
            "Florence-2 referring-expression segmentation polygons",
        ),
    )
}


@dataclass(frozen=True)
class ModelRow:
    """One line of the table: a grounder's state on this machine."""

    name: str
    extra: str
    installed: bool
    checkpoints: str  # "argument=default (here | missing)", one per checkpoint
    parameters_m: float | None
    gpu_memory_gb: float | None
    licence: str
    devices: str


def model_rows() -> list[ModelRow]:
    """The table's rows, one per registered grounder (a grounder registered without ``MODELS`` info
    gets a row of unknowns)."""
    from grounding.zoo.hf import is_cached

    rows = []
    for name in available_grounders():
        info = MODELS.get(name, GrounderInfo(name, None, (), (), ("?",), "no model information"))
        installed = all(importlib.util.find_spec(module) is not None for module in info.modules)
        checkpoints = "; ".join(
            f"{c.argument}={_shown(c.default)} ({_state(c.default, is_cached)})" for c in info.checkpoints
        )
        total = sum(_parameters_m(c) for c in info.checkpoints) if info.checkpoints else None
        rows.append(
            ModelRow(
                name=name,
                extra=f"[{info.extra}]" if info.extra else "base",
                installed=installed,
                checkpoints=checkpoints or "-",
                parameters_m=total,
                gpu_memory_gb=None if total is None else total * 4e6 / 1e9,
                licence=", ".join(dict.fromkeys(c.licence for c in info.checkpoints)) or "-",
                devices=", ".join(info.devices),
            )
        )
    return rows


def uncached_checkpoints(name: str) -> tuple[str, ...]:
    """The default hub checkpoints of grounder ``name`` that are not in the Hugging Face cache, as
    "ARGUMENT HUB_ID"; empty for a grounder with none (shipped files, a checkpoint of the user's own, no
    ``MODELS`` entry). No network is used: a caller can skip the grounder instead of failing its load."""
    from grounding.zoo.hf import is_cached, looks_local

    info = MODELS.get(name)
    if info is None:
        return ()
    return tuple(
        f"{c.argument} {c.default}"
        for c in info.checkpoints
        if c.default != YOURS and not looks_local(c.default) and not is_cached(c.default)
    )


def _parameters_m(checkpoint: Checkpoint) -> float:
    """Millions of parameters: counted from the file's tensor shapes for a shipped safetensors file (its
    header alone is read), else the model card's figure."""
    from pathlib import Path

    if checkpoint.default.endswith(".safetensors") and Path(checkpoint.default).is_file():
        from safetensors import safe_open

        with safe_open(checkpoint.default, "np") as handle:
            return sum(int(np.prod(handle.get_slice(k).get_shape())) for k in handle.keys()) / 1e6
    return checkpoint.parameters_m


def _shown(default: str) -> str:
    """A shipped file by its name, a hub id as it is."""
    from pathlib import Path

    return Path(default).name if Path(default).is_absolute() else default


def _state(default: str, is_cached) -> str:
    from pathlib import Path

    if default == YOURS:
        return "yours to give"
    return "here" if Path(default).exists() or is_cached(default) else "missing"


def models_table(rows: list[ModelRow]) -> str:
    """``rows`` as a markdown table."""
    lines = [
        "| grounder | extra | installed | checkpoints | parameters | GPU memory (fp32 weights) | licence | devices |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        parameters = "-" if row.parameters_m is None else f"{row.parameters_m:.3g} M"
        memory = "-" if row.gpu_memory_gb is None else f"{row.gpu_memory_gb:.2f} GB"
        lines.append(
            f"| {row.name} | {row.extra} | {'yes' if row.installed else 'no'} | {row.checkpoints} | {parameters} "
            f"| {memory} | {row.licence} | {row.devices} |"
        )
    return "\n".join(lines) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # the command takes no options


def run(args: argparse.Namespace) -> int:
    print(models_table(model_rows()), end="")
    return 0
