"""The one oriented box: a pose ``T_frame_box`` (4x4, frame <- box, the box centred on its
origin) and ``half_extents_m`` (3,) along the box's own axes, with its point-in-box test.
The gripper's parts and closing volume (`robot.gripper`), the metric's "inside the gripper"
and the receiver-view prediction all use it; the frame is whatever the caller poses it in
(the gripper link for the gripper's own geometry, the world once posed)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from contacthandover.errors import InputError


@dataclass(frozen=True)
class OrientedBox:
    """A box ``T_frame_box`` (4x4, frame <- box) with ``half_extents_m`` (3,) metres along its
    own x, y, z axes. Unpacks as ``T_frame_box, half_extents_m``."""

    T_frame_box: np.ndarray
    half_extents_m: np.ndarray

    def contains(self, points_frame: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 3) points (same frame) lie inside (boundary inside)."""
        T = np.asarray(self.T_frame_box, float)
        local = (np.asarray(points_frame, float) - T[:3, 3]) @ T[:3, :3]
        return np.all(np.abs(local) <= np.asarray(self.half_extents_m, float), axis=1)

    def posed(self, T_new_frame: np.ndarray) -> OrientedBox:
        """The same box in another frame: ``T_new_frame @ T_frame_box``."""
        return OrientedBox(np.asarray(T_new_frame, float) @ self.T_frame_box, self.half_extents_m)

    def __iter__(self) -> Iterator[np.ndarray]:
        yield self.T_frame_box
        yield self.half_extents_m


def as_box(box) -> OrientedBox:
    """A checked `OrientedBox` from an `OrientedBox` or a ``(T_frame_box, half_extents_m)``
    pair; one-line `InputError` for anything else, a non-finite pose or negative extents."""
    try:
        T, half = box
    except (TypeError, ValueError) as exc:
        raise InputError(
            f"a box must be an OrientedBox or (T_frame_box, half_extents_m), "
            f"got {type(box).__name__}"
        ) from exc
    T = np.asarray(T, float)
    half = np.asarray(half, float).reshape(-1)
    if T.shape != (4, 4) or half.shape != (3,) or not np.all(np.isfinite(T)):
        raise InputError(
            f"a box needs a finite 4x4 pose and 3 half extents, got shapes "
            f"{T.shape} and {half.shape}"
        )
    if np.any(half < 0):
        raise InputError(f"box half extents must be >= 0, got {half.tolist()}")
    return OrientedBox(T, half)


@dataclass(frozen=True)
class BoxStack:
    """B boxes as arrays, for tests over many points at once: centres (B, 3) and rotations
    frame <- box (B, 3, 3), half extents (B, 3) and half diagonals (B,) metres. Built by
    `stack_boxes`; each box's arithmetic is `OrientedBox.contains`' own."""

    centre: np.ndarray
    R: np.ndarray
    half: np.ndarray
    diag: np.ndarray

    def __len__(self) -> int:
        return len(self.half)

    def contains_any(self, points_frame: np.ndarray) -> np.ndarray:
        """(N,) bool: which (N, 3) points lie inside at least one box (boundary inside), the
        same answer as `OrientedBox.contains` box by box."""
        points = np.asarray(points_frame, float)
        if len(self) == 0:
            return np.zeros(len(points), bool)
        local = (points[None] - self.centre[:, None, :]) @ self.R  # (B, N, 3)
        return np.all(np.abs(local) <= self.half[:, None, :], axis=2).any(axis=0)


def stack_boxes(boxes: Iterable) -> BoxStack:
    """The checked boxes (`as_box` each) as one `BoxStack`."""
    posed = [as_box(b) for b in boxes]
    if not posed:
        return BoxStack(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0))
    T = np.stack([b.T_frame_box for b in posed])
    half = np.stack([b.half_extents_m for b in posed])
    return BoxStack(
        np.ascontiguousarray(T[:, :3, 3]),
        np.ascontiguousarray(T[:, :3, :3]),
        half,
        np.linalg.norm(half, axis=1),
    )


def inside_any_box(points: np.ndarray, boxes: Iterable) -> np.ndarray:
    """(N,) bool: which (N, 3) points lie inside at least one of the boxes (same frame)."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"points must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise InputError("points contain NaN or inf")
    inside = np.zeros(len(points), bool)
    for box in boxes:
        inside |= as_box(box).contains(points)
    return inside
