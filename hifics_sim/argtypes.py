"""argparse ``type=`` functions and options shared by ``hifics-sim`` and ``hifics-bench``.

Each raises ``argparse.ArgumentTypeError`` with a sentence for every bad value, the unparseable ones
included: argparse turns a plain ``ValueError`` (``int("abc")``) into "invalid _positive_int value",
naming the Python function instead of what the option wants.
"""

from __future__ import annotations

import argparse
import math


def positive_int(text: str) -> int:
    """``text`` as an integer >= 1."""
    return _integer(text, 1, "a positive integer")


def non_negative_int(text: str) -> int:
    """``text`` as an integer >= 0."""
    return _integer(text, 0, "a non-negative integer")


def positive_float(text: str) -> float:
    """``text`` as a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return value


def scene_level(text: str) -> int:
    """``text`` as a scene level, 1, 2 or 3."""
    if text.strip() not in ("1", "2", "3"):
        raise argparse.ArgumentTypeError(f"level must be 1, 2 or 3, got {text}")
    return int(text)


def _integer(text: str, minimum: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
    return value


def add_object_pack_option(parser: argparse.ArgumentParser) -> None:
    """``--object-pack DIR`` (repeatable) as ``args.object_packs``: None means ``$HIFICS_OBJECT_PACKS``."""
    parser.add_argument(
        "--object-pack",
        dest="object_packs",
        action="append",
        default=None,
        metavar="DIR",
        help="an asset-pack folder (with pack.json) whose objects join the catalog's; repeatable "
        "(default: $HIFICS_OBJECT_PACKS)",
    )
