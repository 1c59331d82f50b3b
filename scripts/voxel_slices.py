"""Slice PNGs of the solid voxelization of ContactDB `use` meshes, to check the fill by eye.

Usage: .venv/bin/python scripts/voxel_slices.py --out /tmp/vox [names...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import trimesh  # noqa: E402

from contacthandover import assets  # noqa: E402
from contacthandover.contacts.voxelize import voxelize_mesh  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("names", nargs="*")
    parser.add_argument("--out", type=Path, default=Path("voxel_slices"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.names or assets.benchmark_objects():
        mesh = trimesh.load(assets.resolve_object(name).mesh_path, force="mesh")
        vox = voxelize_mesh(mesh, name=name)
        fig, axes = plt.subplots(3, 5, figsize=(12, 7.5))
        for axis in range(3):
            occupied = vox.solid.any(axis=tuple(a for a in range(3) if a != axis)).nonzero()[0]
            picks = occupied[[int(f * (len(occupied) - 1)) for f in (0.15, 0.3, 0.5, 0.7, 0.85)]]
            for col, idx in enumerate(picks):
                sl = [slice(None)] * 3
                sl[axis] = idx
                img = vox.solid[tuple(sl)].astype(float) + vox.surface[tuple(sl)]
                ax = axes[axis, col]
                ax.imshow(img.T, origin="lower", cmap="viridis", vmin=0, vmax=2)
                ax.set_title(f"{'ijk'[axis]}={idx}", fontsize=8)
                ax.set_xticks([])
                ax.set_yticks([])
        fig.suptitle(f"{name}: solid (green) / surface (yellow), {vox.solid.sum()} solid voxels")
        fig.tight_layout()
        fig.savefig(args.out / f"{name}.png", dpi=70)
        plt.close(fig)


if __name__ == "__main__":
    main()
