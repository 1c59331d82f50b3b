"""Episode pictures: predicted vs ground-truth contacts, and the contacts as the receiver
sees them at handover (visible / hidden / inside the gripper)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contacthandover.transforms import apply

VISIBLE_RGB = (40, 200, 60)
HIDDEN_RGB = (220, 40, 40)
IN_GRIPPER_RGB = (40, 90, 230)


def ground_truth_frequency_world(maps, T_world_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Surface voxel centres (N, 3, world) of the ground-truth maps and the share (N,) of
    participant maps marking each as contact."""
    surface = np.argwhere(maps.surface)
    freq = (maps.labels[:, surface[:, 0], surface[:, 1], surface[:, 2]] == 1).mean(axis=0)
    points_obj = maps.frame.indices_to_points(surface)
    return apply(T_world_obj, points_obj), freq


def contacts_figure(prepared, path: Path) -> Path:
    """Predicted contact probability on the fused surface next to the ground-truth contact
    frequency (or, without maps, the chosen cluster), both at the object's resting pose."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = prepared.surface_contacts
    panels = [("predicted contact probability", sc.points_world, sc.prob_points)]
    if prepared.ground_truth is not None:
        pts, freq = ground_truth_frequency_world(prepared.ground_truth, prepared.T_world_obj_rest)
        panels.append(
            (f"ground truth ({prepared.ground_truth.contact_source}) frequency", pts, freq)
        )
    cl = prepared.cluster
    member = np.zeros(len(sc.points_world))
    member[cl.indices] = 1.0
    panels.append(("largest predicted cluster", sc.points_world, member))
    fig = plt.figure(figsize=(4.2 * len(panels), 4.4))
    allp = np.concatenate([p for _, p, _ in panels])
    centre, half = allp.mean(axis=0), 0.5 * np.ptp(allp, axis=0).max() + 1e-3
    for k, (title, p, c) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1, projection="3d")
        ax.scatter(
            p[:, 0], p[:, 1], p[:, 2], c=c, cmap="inferno", vmin=0, vmax=1, s=3, depthshade=False
        )
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.view_init(elev=30, azim=-150)
        ax.set_title(title, fontsize=9)
        ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])
    fig.suptitle(f"{prepared.object_name} (seed {prepared.seed})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def eye_contacts_image(
    view, points_world: np.ndarray, visible: np.ndarray, in_gripper: np.ndarray, radius_px: int = 1
) -> np.ndarray:
    """The eye view (H, W, 3) uint8 with each contact point drawn at its pixel: green seen,
    red hidden, blue inside the gripper's closing volume."""
    img = np.array(view.rgb[..., :3], dtype=np.uint8, copy=True)
    uv, z = view.camera.project(np.asarray(points_world, float))
    h, w = img.shape[:2]
    order = np.argsort(-z)  # far first, near drawn on top
    for i in order:
        if not (z[i] > 0 and np.all(np.isfinite(uv[i]))):
            continue
        u, v = int(uv[i, 0]), int(uv[i, 1])
        if not (0 <= u < w and 0 <= v < h):
            continue
        colour = IN_GRIPPER_RGB if in_gripper[i] else VISIBLE_RGB if visible[i] else HIDDEN_RGB
        img[
            max(v - radius_px, 0) : v + radius_px + 1, max(u - radius_px, 0) : u + radius_px + 1
        ] = colour
    return img
