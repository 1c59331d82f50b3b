"""Render every ContactDB `use` mesh from three axis-aligned views with its mesh-frame axes and a
centimetre grid, to place the grasp regions of ``contacts/use_grasps.yaml`` by looking.

Each panel is an orthographic projection of surface samples shaded by depth (near = dark), with
the origin and the +x (red), +y (green), +z (blue) axes drawn. Optionally overlays the grasp
regions of the yaml file (``--regions``) as magenta points.

Usage: .venv/bin/python scripts/draw_object_axes.py --out renders [--regions] [names...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from contacthandover import assets  # noqa: E402

VIEWS = (
    ("top (x right, y up), looking down -z", 0, 1, 2),
    ("front (x right, z up), looking along +y", 0, 2, 1),
    ("side (y right, z up), looking along -x", 1, 2, 0),
)
AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")


def draw(name: str, out: Path, regions: bool) -> Path:
    mesh = trimesh.load(assets.resolve_object(name).mesh_path, force="mesh")
    points, _ = trimesh.sample.sample_surface_even(mesh, 20000, seed=0)
    overlay = None
    if regions:
        from contacthandover.contacts.synthetic import load_grasp_modes, region_points

        modes = load_grasp_modes()[name]
        overlay = [region_points(m) for m in modes]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2))
    axis_len = 0.35 * float(np.max(mesh.extents))
    for ax, (title, a, b, depth) in zip(axes, VIEWS, strict=True):
        sign = -1.0 if depth == 1 else 1.0  # front view: nearer = smaller y
        d = sign * points[:, depth]
        order = np.argsort(d)  # far first, near drawn last (on top)
        ax.scatter(
            points[order, a] * 100,
            points[order, b] * 100,
            c=d[order],
            s=1.5,
            cmap="Greys",
            vmin=d.min(),
            vmax=d.max() + 0.3 * np.ptp(d),
        )
        for k, colour in enumerate(AXIS_COLOURS):
            tip = np.zeros(3)
            tip[k] = axis_len
            if tip[a] or tip[b]:
                ax.annotate(
                    "",
                    xy=(tip[a] * 100, tip[b] * 100),
                    xytext=(0, 0),
                    arrowprops=dict(arrowstyle="->", color=colour, lw=2),
                )
                ax.text(tip[a] * 100, tip[b] * 100, "xyz"[k], color=colour, fontsize=12)
        if overlay is not None:
            for i, pts in enumerate(overlay):
                ax.scatter(
                    pts[:, a] * 100,
                    pts[:, b] * 100,
                    s=4,
                    alpha=0.5,
                    color=plt.cm.spring(i / max(1, len(overlay) - 1)),
                )
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.4)
        ax.set_xlabel(f"{'xyz'[a]} (cm)")
        ax.set_ylabel(f"{'xyz'[b]} (cm)")
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"{name} (mesh frame, {assets.resolve_object(name).mesh_path.name})")
    fig.tight_layout()
    path = out / f"{name}{'_regions' if regions else ''}.png"
    fig.savefig(path, dpi=60)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("names", nargs="*")
    parser.add_argument("--out", type=Path, default=Path("object_axes"))
    parser.add_argument("--regions", action="store_true", help="overlay use_grasps.yaml regions")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.names or assets.benchmark_objects():
        print(draw(name, args.out, args.regions))


if __name__ == "__main__":
    main()
