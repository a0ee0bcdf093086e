"""Relation twins: a training query and the one its size or position word, swapped, names on the same image.

A decoder trained on randomly drawn batches reads "the smaller X" and "the larger X" and, in most level-3 scenes,
masks the same X for both: it learns which instance stands out, not what the word says. The training split holds
both queries of such a pair, but a batch drawn at random almost never holds both, so the loss seldom asks for the
difference itself. A twin is the query with its relative word swapped ("smaller" / "larger", "left" / "right",
"front" / "back"), kept only when the swapped attributes describe exactly one other object of the image, whose
mask is then the twin's target. ``train-grounder --relation-pairs K`` puts K such pairs in every batch.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from grounding.dataset import GroundingRecord

OPPOSITES: dict[str, dict[str, str]] = {
    "size": {"smaller": "larger", "larger": "smaller"},
    "position": {"left": "right", "right": "left", "front": "back", "back": "front"},
}


@dataclass(frozen=True)
class RelationTwins:
    """Per training record: a record of its twin's object on the same image (-1: no twin) and the twin's text."""

    record: np.ndarray  # (N_records,) int64 index into the records, -1 where there is no twin
    text: tuple[str | None, ...]  # (N_records,) the swapped query, None where there is no twin

    @property
    def twinned(self) -> np.ndarray:
        """Indices of the records that have a twin."""
        return np.flatnonzero(self.record >= 0)


def relation_twins(records: Sequence[GroundingRecord]) -> RelationTwins:
    """The twin of each record (module docstring); size is tried before position."""
    # What is known of each object of each image: the union of the attribute values its queries state.
    known: dict[tuple[str, str], dict[str, str]] = {}
    a_record_of: dict[tuple[str, str], int] = {}
    masks_of_image: dict[str, list[str]] = {}
    for index, record in enumerate(records):
        key = (record.rgb_path, record.mask_path)
        if key not in known:
            known[key] = {}
            a_record_of[key] = index
            masks_of_image.setdefault(record.rgb_path, []).append(record.mask_path)
        known[key].update(record.attributes)
    twin_record = np.full(len(records), -1, dtype=np.int64)
    twin_text: list[str | None] = [None] * len(records)
    for index, record in enumerate(records):
        for attribute, opposites in OPPOSITES.items():
            value = record.attributes.get(attribute)
            word = re.compile(rf"\b{value}\b") if value in opposites else None
            if word is None or len(word.findall(record.text)) != 1:
                continue
            wanted = {**record.attributes, attribute: opposites[value]}
            matches = [
                mask
                for mask in masks_of_image[record.rgb_path]
                if mask != record.mask_path
                and all(known[(record.rgb_path, mask)].get(k) == v for k, v in wanted.items())
            ]
            if len(matches) == 1:
                twin_record[index] = a_record_of[(record.rgb_path, matches[0])]
                twin_text[index] = word.sub(opposites[value], record.text)
                break
    return RelationTwins(twin_record, tuple(twin_text))
