"""Writers of ContactDB files in their real layouts, for the contact tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PLY_HEADER = """ply
format binary_little_endian 1.0
comment Created by Open3D
element vertex {n}
property double x
property double y
property double z
property double nx
property double ny
property double nz
property uchar red
property uchar green
property uchar blue
element face {f}
property list uchar int vertex_indices
end_header
"""


def write_contactdb_ply(
    path: Path,
    vertices: np.ndarray,
    normals: np.ndarray,
    red: np.ndarray,
    faces: np.ndarray,
    rgb: np.ndarray | None = None,
) -> Path:
    """A per-vertex contact map as Open3D writes it (binary little-endian, doubles, uchar
    colours, uchar-count int face lists); raw value in red = green = blue (or the colours
    ``rgb`` (N, 3) uint8, for renders)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    vdt = np.dtype(
        [
            ("x", "<f8"),
            ("y", "<f8"),
            ("z", "<f8"),
            ("nx", "<f8"),
            ("ny", "<f8"),
            ("nz", "<f8"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
        ]
    )
    v = np.zeros(len(vertices), dtype=vdt)
    v["x"], v["y"], v["z"] = vertices.T
    v["nx"], v["ny"], v["nz"] = normals.T
    v["red"] = v["green"] = v["blue"] = red
    if rgb is not None:
        v["red"], v["green"], v["blue"] = np.asarray(rgb, np.uint8).T
    fdt = np.dtype([("n", "u1"), ("i", "<i4", 3)])
    f = np.zeros(len(faces), dtype=fdt)
    f["n"] = 3
    f["i"] = faces
    header = PLY_HEADER.format(n=len(vertices), f=len(faces)).encode("ascii")
    path.write_bytes(header + v.tobytes() + f.tobytes())
    return path
