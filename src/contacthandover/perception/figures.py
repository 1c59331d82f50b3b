"""Pictures of perception results: the fused grid's surface voxels next to a view of the
object, and the partial point cloud (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contacthandover.camera_model import RGBDView
from contacthandover.perception.grid import ObjectGrid
from contacthandover.perception.pointcloud import PartialCloud


def _viewpoint(eye_world: np.ndarray, centre_world: np.ndarray) -> tuple[float, float]:
    d = np.asarray(eye_world, float) - np.asarray(centre_world, float)
    elev = np.degrees(np.arctan2(d[2], np.hypot(d[0], d[1])))
    azim = np.degrees(np.arctan2(d[1], d[0]))
    return float(elev), float(azim)


def _equal_axes(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 1e-6
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))


def _crop(view: RGBDView, mask: np.ndarray, pad: int = 12) -> np.ndarray:
    v, u = np.nonzero(mask)
    if len(v) == 0:
        return view.rgb
    h, w = mask.shape
    return view.rgb[
        max(0, v.min() - pad) : min(h, v.max() + pad + 1),
        max(0, u.min() - pad) : min(w, u.max() + pad + 1),
    ]


def grid_figure(
    grid: ObjectGrid, view: RGBDView, object_id: int, path: Path, title: str = ""
) -> Path:
    """Save a PNG: the object in `view` (cropped), the surface voxels seen from the same
    direction (shaded by height), and the same voxels coloured by their outward normal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = grid.points_world
    elev, azim = _viewpoint(view.camera.T_world_camera[:3, 3], pts.mean(axis=0))
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1)
    ax.imshow(_crop(view, np.asarray(view.segmentation) == object_id))
    ax.set_title("rendered view")
    ax.axis("off")
    size = max(1.0, 4000.0 / max(len(pts), 1))
    for k, (label, colours) in enumerate(
        [
            (
                "surface voxels (height)",
                plt.cm.viridis((pts[:, 2] - pts[:, 2].min()) / max(np.ptp(pts[:, 2]), 1e-9)),
            ),
            ("outward normals (RGB = (n + 1) / 2)", 0.5 * (grid.normals_world + 1.0)),
        ]
    ):
        ax = fig.add_subplot(1, 3, k + 2, projection="3d")
        ax.scatter(
            pts[:, 0],
            pts[:, 1],
            pts[:, 2],
            c=colours,
            s=size,
            depthshade=False,
            marker="s",
            linewidths=0,
        )
        _equal_axes(ax, pts)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(label)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(
        title
        or f"fused grid: {int(grid.occupancy.sum())} solid voxels, "
        f"{len(pts)} surface, voxel {1000 * grid.voxel_size_m:.2f} mm"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def cloud_figure(cloud: PartialCloud, path: Path, title: str = "") -> Path:
    """Save a PNG of the partial cloud: a 3D view from the camera's side (object orange,
    table grey) and a top view, with a subset of the normals drawn on the object."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p, m = cloud.points_world, cloud.object_mask
    elev, azim = _viewpoint(cloud.camera.T_world_camera[:3, 3], p.mean(axis=0))
    fig = plt.figure(figsize=(18, 6))
    panels = [
        (elev, azim, "from the camera's side", False),
        (89.0, -90.0, "top view", False),
        (elev, azim, "object and its normals (zoom)", True),
    ]
    for k, (e, a, label, zoom) in enumerate(panels):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        if zoom and np.any(m):
            lo, hi = p[m].min(axis=0) - 0.02, p[m].max(axis=0) + 0.02
            near = ~m & np.all((p >= lo) & (p <= hi), axis=1)
            ax.scatter(*p[near].T, s=2, c="0.55", depthshade=False, linewidths=0)
            ax.scatter(*p[m].T, s=4, c="tab:orange", depthshade=False, linewidths=0)
            idx = np.flatnonzero(m)[:: max(1, int(m.sum()) // 300)]
            length = 0.08 * float(np.max(np.ptp(p[m], axis=0)) + 1e-3)
            ax.quiver(
                *p[idx].T, *(cloud.normals_world[idx] * length).T, color="tab:blue", linewidths=0.6
            )
            _equal_axes(ax, np.concatenate([p[m], p[near]]))
        else:
            ax.scatter(*p[~m].T, s=0.3, c="0.55", depthshade=False, linewidths=0)
            ax.scatter(*p[m].T, s=1.5, c="tab:orange", depthshade=False, linewidths=0)
            _equal_axes(ax, p)
        ax.view_init(elev=e, azim=a)
        ax.set_title(label)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(title or f"partial cloud: {len(p)} points, {int(m.sum())} on the object")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
