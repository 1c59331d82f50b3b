"""Pictures of grasps on a point cloud: Panda gripper skeletons over the cloud, in a 3D view
and a top-down view (matplotlib, Agg)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contacthandover.grasping.grasps import Grasps
from contacthandover.transforms import apply

PANDA_FINGER_BASE_M = 0.0584  # grasp-frame z of the Panda finger roots (palm)
PANDA_FINGER_TIP_M = 0.1122  # grasp-frame z of the Panda fingertips


def panda_skeleton(T_world_grasp: np.ndarray, width_m: float) -> np.ndarray:
    """(4, 2, 3) line segments (world) of a Panda gripper opened to `width_m`: stem, palm bar,
    two fingers."""
    h = width_m / 2
    pts_grasp = np.array(
        [
            [[0, 0, 0], [0, 0, PANDA_FINGER_BASE_M]],
            [[-h, 0, PANDA_FINGER_BASE_M], [h, 0, PANDA_FINGER_BASE_M]],
            [[-h, 0, PANDA_FINGER_BASE_M], [-h, 0, PANDA_FINGER_TIP_M]],
            [[h, 0, PANDA_FINGER_BASE_M], [h, 0, PANDA_FINGER_TIP_M]],
        ]
    )
    return apply(T_world_grasp, pts_grasp)


@dataclass(frozen=True)
class _GraspPicture:
    """What the panels of one grasp picture share: the finite cloud ``pts`` (N, 3) world
    (m), the grasps, ``key`` (M,) the value each grasp is coloured by, ``order`` the indices
    of the drawn best grasps (best first), the colour map and its ``norm``, the value's name,
    the most points drawn per panel and the generator that subsamples them."""

    pts: np.ndarray
    grasps: Grasps
    key: np.ndarray
    order: np.ndarray
    cmap: Any
    norm: Any
    value_name: str
    max_points: int
    rng: np.random.Generator


def _draw_overview(ax, pic: _GraspPicture) -> None:
    """The whole cloud from above (grey by height, at most ``max_points`` drawn) with every
    grasp's contact point (world x-y, m) coloured by its key."""
    pts, rng, max_points = pic.pts, pic.rng, pic.max_points
    sub = pts if len(pts) <= max_points else pts[rng.choice(len(pts), max_points, replace=False)]
    ax.scatter(
        sub[:, 0],
        sub[:, 1],
        s=0.6,
        c=sub[:, 2],
        cmap="Greys",
        vmin=sub[:, 2].min() - 0.1,
        vmax=sub[:, 2].max(),
    )
    c_all = pic.grasps.contact_points_world
    ax.scatter(c_all[:, 0], c_all[:, 1], s=6, c=pic.key, cmap=pic.cmap, norm=pic.norm)
    ax.set_aspect("equal")
    ax.set_title(f"from above: cloud (grey by height), contacts (colour: {pic.value_name})")


def _zoom(pic: _GraspPicture) -> tuple[np.ndarray, float]:
    """Centre (3,) world and half edge (m) of the cube the zoomed views show: around the
    best grasps' contacts (at least 0.12 m, 0.1 m beyond them), else the whole cloud."""
    pts, grasps, order = pic.pts, pic.grasps, pic.order
    if len(order):
        centre = np.median(grasps.contact_points_world[order], axis=0)
        half = max(0.12, float(np.abs(grasps.contact_points_world[order] - centre).max()) + 0.1)
    else:
        centre, half = pts.mean(0), float((pts.max(0) - pts.min(0)).max()) / 2
    return centre, half


def _draw_best(ax3, ax_side, pic: _GraspPicture) -> None:
    """The best grasps as Panda skeletons coloured by their key, with the cloud near them
    (at most ``max_points``), in a 3D view and a side view (world x-z), both zoomed."""
    pts, grasps, rng = pic.pts, pic.grasps, pic.rng
    centre, half = _zoom(pic)
    near = pts[np.all(np.abs(pts - centre) <= half, axis=1)]
    if len(near) > pic.max_points:
        near = near[rng.choice(len(near), pic.max_points, replace=False)]
    ax3.scatter(near[:, 0], near[:, 1], near[:, 2], s=0.8, color="0.45", alpha=0.6)
    ax_side.scatter(near[:, 0], near[:, 2], s=0.8, color="0.45", alpha=0.6)
    for i in pic.order[::-1]:  # best drawn last (on top)
        color = pic.cmap(float(pic.norm(pic.key[i])))
        for seg in panda_skeleton(grasps.T_world_grasp[i], float(grasps.widths_m[i])):
            ax3.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=color, lw=1.6)
            ax_side.plot(seg[:, 0], seg[:, 2], color=color, lw=1.2)
        c = grasps.contact_points_world[i]
        ax3.scatter([c[0]], [c[1]], [c[2]], color="red", s=8)
        ax_side.scatter([c[0]], [c[2]], color="red", s=6)
    ax3.set_xlim(centre[0] - half, centre[0] + half)
    ax3.set_ylim(centre[1] - half, centre[1] + half)
    ax3.set_zlim(centre[2] - half, centre[2] + half)
    ax3.set_box_aspect((1, 1, 1))
    ax3.view_init(elev=30, azim=-60)
    ax3.set_title(f"best {len(pic.order)} grasps by {pic.value_name} (Panda; red: contact)")
    ax_side.set_xlim(centre[0] - half, centre[0] + half)
    ax_side.set_ylim(centre[2] - half, centre[2] + half)
    ax_side.set_aspect("equal")
    ax_side.set_title("same, side view (x-z)")


def _label_axes(ax_all, ax3, ax_side) -> None:
    """Axis labels (m): x-y from above and in 3D (plus z), x-z from the side."""
    for ax in (ax_all, ax3):
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax_side.set_xlabel("x (m)")
    ax_side.set_ylabel("z (m)")


def draw_grasps_png(
    points_world: np.ndarray,
    grasps: Grasps,
    path: Path,
    top_k: int = 20,
    min_score: float = 0.23,
    title: str = "",
    max_points: int = 6000,
    rng: np.random.Generator | None = None,
    values: np.ndarray | None = None,
    value_name: str = "S",
) -> Path:
    """Write a PNG of `grasps` over the cloud (N, 3) (world, metres): the whole cloud from above
    with every grasp's contact point coloured by S, and the `top_k` best grasps with
    S >= `min_score` as Panda skeletons in a 3D and a side view zoomed on them. With `values`
    (M,) (e.g. the re-ranking score C) the grasps are ranked and coloured by those instead,
    on their own range, and `value_name` labels them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm

    rng = rng or np.random.default_rng(0)
    pts = np.asarray(points_world, float)
    pts = pts[np.isfinite(pts).all(1)]
    key = grasps.scores if values is None else np.asarray(values, float)
    lo, hi = (
        (0.0, 1.0) if values is None else (float(key.min(initial=0)), float(key.max(initial=1)))
    )
    hi = hi if hi > lo else lo + 1.0
    norm = matplotlib.colors.Normalize(lo, hi)
    order = np.argsort(-key, kind="stable")
    order = order[grasps.scores[order] >= min_score][:top_k]
    cmap = matplotlib.colormaps["viridis"]
    pic = _GraspPicture(pts, grasps, key, order, cmap, norm, value_name, max_points, rng)
    fig = plt.figure(figsize=(16, 5.6), dpi=100)
    ax_all = fig.add_subplot(1, 3, 1)
    ax3 = fig.add_subplot(1, 3, 2, projection="3d")
    ax_side = fig.add_subplot(1, 3, 3)
    _draw_overview(ax_all, pic)
    _draw_best(ax3, ax_side, pic)
    _label_axes(ax_all, ax3, ax_side)
    n_good = int((grasps.scores >= min_score).sum())
    fig.suptitle(f"{title}: {n_good} of {len(grasps)} grasps with S >= {min_score:.2f}")
    sm = cm.ScalarMappable(cmap=cmap, norm=norm)
    fig.colorbar(sm, ax=ax_side, shrink=0.7, label=value_name)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
