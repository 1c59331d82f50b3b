"""Per-object training data of the contact model (`ObjectExample`): the solid grid in the
mesh frame, the surface voxels and every participant's labels on them; the object splits and
a hash naming the exact data."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError
from contacthandover.voxelgrid import GridFrame, surface_of

log = logging.getLogger(__name__)

HELDOUT_OBJECTS = ("mug", "pan", "wine_glass")  # ContactDB's test objects
IGNORE = 2


@dataclass(frozen=True)
class ObjectExample:
    """One object's training data, mesh frame.

    ``solid`` (R, R, R) bool; ``frame`` `GridFrame` (mesh frame <- grid, metres);
    ``surface_ijk`` (S, 3) int surface voxel indices; ``labels`` (P, S) uint8 per participant
    (0/1/2); ``participants`` (P,) ids.
    """

    name: str
    solid: np.ndarray
    frame: GridFrame
    surface_ijk: np.ndarray
    labels: np.ndarray
    participants: np.ndarray
    contact_source: str = "synthetic"

    def label_grid(self, p: int) -> np.ndarray:
        """(R, R, R) uint8 labels of participant index ``p`` (2 off the surface)."""
        grid = np.full(self.solid.shape, IGNORE, np.uint8)
        i, j, k = self.surface_ijk.T
        grid[i, j, k] = self.labels[p]
        return grid


def example_from_maps(maps) -> ObjectExample:
    """`ObjectExample` from a `contacts.maps.ContactMaps` (labels kept on surface voxels)."""
    solid = np.asarray(maps.solid, bool)
    surface = surface_of(solid)
    ijk = np.argwhere(surface)
    labels = np.asarray(maps.labels)[:, ijk[:, 0], ijk[:, 1], ijk[:, 2]].astype(np.uint8)
    off = int(((np.asarray(maps.labels) != IGNORE) & ~surface).sum())
    if off:
        log.info("%s: %d labelled voxels off the surface ignored", maps.object_name, off)
    return ObjectExample(
        maps.object_name,
        solid,
        maps.frame,
        ijk.astype(np.int16),
        labels,
        np.asarray(maps.participants),
        str(maps.contact_source),
    )


def split_objects(split: str, available: Sequence[str]) -> tuple[list[str], list[str]]:
    """(training objects, held-out objects) of a split ("all" or "heldout")."""
    if split == "all":
        return list(available), []
    if split == "heldout":
        return [o for o in available if o not in HELDOUT_OBJECTS], [
            o for o in HELDOUT_OBJECTS if o in available
        ]
    raise InputError(f"unknown split {split!r}; choose 'all' or 'heldout'")


def contact_objects() -> list[str]:
    """Every object with `use` maps here: the benchmark objects (26; banana from YCB)."""
    from contacthandover import assets

    return list(assets.benchmark_objects())


def load_examples(
    objects: Sequence[str], contact_data: Path | None = None, progress: bool = True
) -> list[ObjectExample]:
    """`ObjectExample` of each object via `contacts.maps.load_object_maps` (cached there)."""
    from tqdm import tqdm

    from contacthandover.contacts.maps import load_object_maps

    out = []
    for name in tqdm(objects, desc="contact maps", disable=not progress, leave=False):
        out.append(example_from_maps(load_object_maps(name, contact_data=contact_data)))
    return out


def data_version(examples: Sequence[ObjectExample]) -> str:
    """sha256 (16 hex) over the objects' solids and labels: names the exact training data."""
    h = hashlib.sha256()
    for ex in sorted(examples, key=lambda e: e.name):
        h.update(ex.name.encode())
        h.update(np.packbits(ex.solid).tobytes())
        h.update(ex.labels.tobytes())
    return h.hexdigest()[:16]


def majority_labels(labels: np.ndarray) -> np.ndarray:
    """(S,) uint8 majority vote over (P, S) participant labels: 1 where more participants
    who observed the voxel marked contact than not, 2 where nobody observed it."""
    labels = np.asarray(labels)
    n1 = (labels == 1).sum(axis=0)
    n0 = (labels == 0).sum(axis=0)
    out = (n1 > n0).astype(np.uint8)
    out[(n0 + n1) == 0] = IGNORE
    return out
