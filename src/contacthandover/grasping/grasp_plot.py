"""Pictures of grasps on a point cloud: Panda gripper skeletons over the cloud, in a 3D view
and a top-down view (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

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
    fig = plt.figure(figsize=(16, 5.6), dpi=100)
    ax_all = fig.add_subplot(1, 3, 1)
    ax3 = fig.add_subplot(1, 3, 2, projection="3d")
    ax_side = fig.add_subplot(1, 3, 3)
    # whole cloud from above, every candidate contact coloured by S
    sub = pts if len(pts) <= max_points else pts[rng.choice(len(pts), max_points, replace=False)]
    ax_all.scatter(
        sub[:, 0],
        sub[:, 1],
        s=0.6,
        c=sub[:, 2],
        cmap="Greys",
        vmin=sub[:, 2].min() - 0.1,
        vmax=sub[:, 2].max(),
    )
    c_all = grasps.contact_points_world
    ax_all.scatter(c_all[:, 0], c_all[:, 1], s=6, c=key, cmap=cmap, norm=norm)
    ax_all.set_aspect("equal")
    ax_all.set_title(f"from above: cloud (grey by height), contacts (colour: {value_name})")
    # zoom on the best grasps: 3D view and side view (x-z)
    if len(order):
        centre = np.median(grasps.contact_points_world[order], axis=0)
        half = max(0.12, float(np.abs(grasps.contact_points_world[order] - centre).max()) + 0.1)
    else:
        centre, half = pts.mean(0), float((pts.max(0) - pts.min(0)).max()) / 2
    near = pts[np.all(np.abs(pts - centre) <= half, axis=1)]
    if len(near) > max_points:
        near = near[rng.choice(len(near), max_points, replace=False)]
    ax3.scatter(near[:, 0], near[:, 1], near[:, 2], s=0.8, color="0.45", alpha=0.6)
    ax_side.scatter(near[:, 0], near[:, 2], s=0.8, color="0.45", alpha=0.6)
    for i in order[::-1]:  # best drawn last (on top)
        color = cmap(float(norm(key[i])))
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
    ax3.set_title(f"best {len(order)} grasps by {value_name} (Panda; red: contact)")
    ax_side.set_xlim(centre[0] - half, centre[0] + half)
    ax_side.set_ylim(centre[2] - half, centre[2] + half)
    ax_side.set_aspect("equal")
    ax_side.set_title("same, side view (x-z)")
    for ax in (ax_all, ax3):
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax_side.set_xlabel("x (m)")
    ax_side.set_ylabel("z (m)")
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
