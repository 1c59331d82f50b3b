"""Real ContactDB contact maps: file readers, the ContactDB label processing, frame handling and
the transfer of point values onto the 64^3 surface voxels of `voxelize.voxelize_mesh`.

Formats (``../shared/assets/README.md``):

- per-vertex PLY, ``full<participant>_<intent>/<object>.ply``: binary little-endian, vertex
  ``x y z nx ny nz`` (double) and ``red green blue`` (uchar), faces ``vertex_indices``; the
  contact value is ``red / 255``, 0 meaning "not observed"; coordinates in the original
  ContactDB frame (centred mesh + ``undo_translation["contactdb+<name>"]``).
- voxelized ``full<participant>_<intent>_<object>_solid.npy``: (N, 7) rows ``x, y, z, c, X, Y,
  Z`` (voxel indices of a 64^3 solid voxelization, contact value, metric coordinates).

Processing (`contactdb_sigmoid`, `labels_from_processed`): the observed values go through the
sigmoid that maps their min to 0.05 and their max to 0.95; a voxel is contact (1) when its
processed value is above 0.4, no contact (0) otherwise, and 2 ("ignore") when it is interior,
empty or unobserved. PLY values are processed per vertex, then each surface voxel takes the
mean of the processed values within one voxel pitch of its centre (vertices plus samples of the
faces interpolated from fully observed triangles, so sparse meshes leave no holes).

Frames: points are brought into the frame of the object's mesh file (the centred STL the
simulator uses) by subtracting the undo translation; the fit to the mesh is checked and an
already-centred file is accepted (logged). ``banana`` uses the YCB mesh as a stand-in, whose
frame differs from ContactDB's: its maps are registered to it by ICP (logged as approximate).
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from contacthandover.contacts.voxelize import VoxelizedMesh, surface_samples
from contacthandover.errors import InputError, UnknownObjectError

log = logging.getLogger(__name__)

SIGMOID_LOW = 0.05
SIGMOID_HIGH = 0.95
CONTACT_THRESHOLD = 0.4
LABEL_NO_CONTACT, LABEL_CONTACT, LABEL_IGNORE = 0, 1, 2

PLY_VERTEX_PROPERTIES = (
    ("x", "double"),
    ("y", "double"),
    ("z", "double"),
    ("nx", "double"),
    ("ny", "double"),
    ("nz", "double"),
    ("red", "uchar"),
    ("green", "uchar"),
    ("blue", "uchar"),
)
_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


# ---------------------------------------------------------------------------------------
# Processing


def contactdb_sigmoid(values: np.ndarray) -> np.ndarray:
    """ContactDB's processing of raw contact values (any shape, 0 = unobserved).

    Returns float values of the same shape: observed entries through the logistic curve that
    maps the observed minimum to 0.05 and maximum to 0.95, unobserved entries NaN.
    `InputError` when nothing is observed or all observed values are equal.
    """
    values = np.asarray(values, dtype=float)
    observed = values > 0
    if not observed.any():
        raise InputError("contact map has no observed value (all zero); the file is empty")
    lo, hi = float(values[observed].min()), float(values[observed].max())
    if hi <= lo:
        raise InputError(
            f"contact map has one constant observed value ({lo:g}); no contrast to threshold"
        )
    logit_lo = np.log(SIGMOID_LOW / (1 - SIGMOID_LOW))
    logit_hi = np.log(SIGMOID_HIGH / (1 - SIGMOID_HIGH))
    k = (logit_hi - logit_lo) / (hi - lo)
    mu = lo - logit_lo / k
    out = np.full(values.shape, np.nan)
    out[observed] = 1.0 / (1.0 + np.exp(-k * (values[observed] - mu)))
    return out


def labels_from_processed(processed: np.ndarray) -> np.ndarray:
    """uint8 labels of processed values: 1 above `CONTACT_THRESHOLD`, 0 at or below, 2 NaN."""
    processed = np.asarray(processed, dtype=float)
    labels = np.full(processed.shape, LABEL_IGNORE, dtype=np.uint8)
    ok = np.isfinite(processed)
    labels[ok] = np.where(processed[ok] > CONTACT_THRESHOLD, LABEL_CONTACT, LABEL_NO_CONTACT)
    return labels


def values_to_labels(values: np.ndarray) -> np.ndarray:
    """Raw values (0 = unobserved) -> labels 0/1/2 by the ContactDB processing."""
    return labels_from_processed(contactdb_sigmoid(values))


def surface_labels_to_grid(vox: VoxelizedMesh, surface_labels: np.ndarray) -> np.ndarray:
    """(S,) labels of ``argwhere(vox.surface)`` -> (R, R, R) uint8 grid, 2 off the surface."""
    grid = np.full(vox.solid.shape, LABEL_IGNORE, dtype=np.uint8)
    ijk = np.argwhere(vox.surface)
    grid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = surface_labels
    return grid


def transfer_to_voxels(
    vox: VoxelizedMesh, points_obj: np.ndarray, processed: np.ndarray, radius_m: float | None = None
) -> np.ndarray:
    """Mean of processed point values within ``radius_m`` (default one voxel pitch) of each
    surface voxel centre -> (S,) float, NaN where no observed point is that close.

    ``points_obj`` (N, 3) metres in the mesh frame; ``processed`` (N,) with NaN = unobserved.
    """
    radius_m = vox.frame.voxel_size_m if radius_m is None else radius_m
    ok = np.isfinite(processed)
    if not ok.any():
        raise InputError("no observed contact value to transfer onto the voxels")
    tree = cKDTree(points_obj[ok])
    centres = vox.frame.indices_to_points(np.argwhere(vox.surface))
    hits = tree.query_ball_point(centres, r=radius_m)
    vals = processed[ok]
    return np.array([vals[h].mean() if h else np.nan for h in hits])


# ---------------------------------------------------------------------------------------
# Readers


@dataclass(frozen=True)
class VertexMap:
    """A per-vertex map as read from a PLY: vertices (N, 3) m, values (N,) in [0, 1] (0 =
    unobserved), faces (F, 3) int, in the file's frame. ``kind`` "raw": raw thermal values
    (to be processed by `contactdb_sigmoid`); "inferno_approx": values decoded from an inferno
    colour-mapped render, already processed (approximate, nothing marked unobserved)."""

    vertices: np.ndarray
    values: np.ndarray
    faces: np.ndarray
    kind: str = "raw"


COLOUR_MAPS = ("inferno",)


def decode_inferno(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """APPROXIMATE inverse of matplotlib's inferno colour map: (N, 3) uint8 colours -> (N,)
    values in [0, 1] (nearest of the 256 map entries) and (N,) the RGB distance to that entry
    (0-255 units; large distances mean the colours are not inferno)."""
    from matplotlib import colormaps

    lut = colormaps["inferno"](np.linspace(0.0, 1.0, 256))[:, :3] * 255.0
    d, idx = cKDTree(lut).query(np.asarray(rgb, dtype=float))
    return idx / 255.0, d


def _split_ply(path: Path, raw: bytes) -> tuple[list[str], bytes]:
    """The header lines and the body bytes of a PLY file's contents ``raw``; `InputError`
    unless it is a PLY in binary little-endian format."""
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply") or end < 0:
        raise InputError(f"{path.name}: not a PLY file (no 'ply' magic / end_header)")
    header = raw[:end].decode("ascii", errors="replace").splitlines()
    body = raw[end + len(b"end_header\n") :]
    fmt = next((ln.split()[1] for ln in header if ln.startswith("format")), None)
    if fmt != "binary_little_endian":
        raise InputError(
            f"{path.name}: PLY format '{fmt}', expected binary_little_endian (as written by Open3D)"
        )
    return header, body


# a PLY element: (name, count, its properties, each the words after "property")
_PlyElement = tuple[str, int, list[list[str]]]


def _ply_elements(header: list[str]) -> list[_PlyElement]:
    """The elements a PLY header declares, in file order, with their properties."""
    elements: list[_PlyElement] = []
    for ln in header:
        parts = ln.split()
        if not parts:
            continue
        if parts[0] == "element":
            elements.append((parts[1], int(parts[2]), []))
        elif parts[0] == "property" and elements:
            elements[-1][2].append(parts[1:])
    return elements


def _vertex_properties(path: Path, elements: list[_PlyElement]) -> list[tuple[str, str]]:
    """(name, PLY type) of each vertex property; `InputError` unless there are vertices with
    x, y, z and uchar red, green, blue, all scalars of known types."""
    by_name = {e[0]: e for e in elements}
    if "vertex" not in by_name:
        raise InputError(f"{path.name}: PLY has no vertex element")
    props = [(p[-1], p[0]) for p in by_name["vertex"][2]]
    names = [n for n, _ in props]
    for needed in ("red", "green", "blue"):
        if needed not in names:
            raise InputError(
                f"{path.name}: PLY vertices have no '{needed}' colour; a ContactDB "
                "map stores contact in the colours (x y z nx ny nz red green blue)"
            )
    for needed in ("x", "y", "z"):
        if needed not in names:
            raise InputError(f"{path.name}: PLY vertices lack '{needed}'")
    if any(p[0] == "list" for p in by_name["vertex"][2]):
        raise InputError(f"{path.name}: unexpected list property in the vertex element")
    for n, t in props:
        if t not in _PLY_TYPES:
            raise InputError(f"{path.name}: unknown PLY type '{t}' of vertex property '{n}'")
    if dict(props)["red"] not in ("uchar", "uint8"):
        raise InputError(f"{path.name}: colour 'red' is {dict(props)['red']}, expected uchar")
    return props


def _read_ply_body(
    path: Path, body: bytes, elements: list[_PlyElement], props: list[tuple[str, str]]
) -> dict[str, np.ndarray]:
    """The elements' data from the ``body`` bytes: "vertex" a structured (N,) array of the
    vertex properties ``props``, "face" (F, 3) int64 vertex indices (when present);
    `InputError` for truncated data, non-triangle faces or other elements."""
    offset = 0
    vertex_dtype = np.dtype([(n, "<" + _PLY_TYPES[t]) for n, t in props])
    out: dict[str, np.ndarray] = {}
    for name, count, eprops in elements:
        if name == "vertex":
            size = vertex_dtype.itemsize * count
            if len(body) < offset + size:
                raise InputError(f"{path.name}: file truncated inside the vertex data")
            out["vertex"] = np.frombuffer(body, dtype=vertex_dtype, count=count, offset=offset)
            offset += size
        elif name == "face":
            if len(eprops) != 1 or eprops[0][0] != "list":
                raise InputError(f"{path.name}: face element must be one vertex_indices list")
            _, count_t, index_t, _ = eprops[0]
            row = np.dtype([("n", "<" + _PLY_TYPES[count_t]), ("i", "<" + _PLY_TYPES[index_t], 3)])
            size = row.itemsize * count
            if len(body) < offset + size:
                raise InputError(f"{path.name}: file truncated inside the face data")
            rows = np.frombuffer(body, dtype=row, count=count, offset=offset)
            if count and np.any(rows["n"] != 3):
                raise InputError(f"{path.name}: only triangle faces are supported")
            out["face"] = rows["i"].astype(np.int64)
            offset += size
        else:
            raise InputError(f"{path.name}: unexpected PLY element '{name}'")
    return out


def _vertex_map(path: Path, data: dict[str, np.ndarray], colour_map: str | None) -> VertexMap:
    """The `VertexMap` of the read elements ``data``: vertices (N, 3) m, faces (F, 3), and
    values red / 255 (raw thermal maps, red = green = blue) or, with ``colour_map``
    "inferno", decoded from the colours; `InputError` for empty or invalid geometry and for
    colours that are neither."""
    v = data["vertex"]
    if len(v) == 0:
        raise InputError(f"{path.name}: PLY has no vertices")
    vertices = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(float)
    if not np.all(np.isfinite(vertices)):
        raise InputError(f"{path.name}: non-finite vertex coordinates")
    faces = data.get("face", np.zeros((0, 3), np.int64))
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise InputError(f"{path.name}: face indices out of range")
    red, green, blue = v["red"], v["green"], v["blue"]
    differ = (red != green) | (red != blue)
    if colour_map == "inferno":
        values, dist = decode_inferno(np.stack([red, green, blue], axis=1))
        if np.median(dist) > 12.0:
            raise InputError(
                f"{path.name}: colours are not matplotlib's inferno map (median distance "
                f"{np.median(dist):.0f}/255); cannot decode them"
            )
        log.warning("%s: contact decoded from inferno colours (approximate)", path.name)
        return VertexMap(vertices, values, faces, "inferno_approx")
    if differ.any():
        raise InputError(
            f"{path.name}: red, green and blue differ on {100 * differ.mean():.0f}% of the "
            "vertices: a colour-mapped display export (e.g. ContactDB's inferno renders), not "
            "raw thermal values (red = green = blue); use the raw map, or decode it "
            "approximately (manifest format ply_inferno_approx)"
        )
    return VertexMap(vertices, red.astype(float) / 255.0, faces)


def read_contact_ply(path: Path, colour_map: str | None = None) -> VertexMap:
    """Read a ContactDB per-vertex PLY (binary little-endian, see module doc); `InputError`
    naming the problem for other layouts (no colours, ASCII, missing properties, colour-mapped
    renders). ``colour_map="inferno"`` instead decodes a colour-mapped render approximately
    (`decode_inferno`)."""
    path = Path(path)
    if colour_map is not None and colour_map not in COLOUR_MAPS:
        raise InputError(f"unknown colour map '{colour_map}'; use one of {', '.join(COLOUR_MAPS)}")
    header, body = _split_ply(path, path.read_bytes())
    elements = _ply_elements(header)
    props = _vertex_properties(path, elements)
    return _vertex_map(path, _read_ply_body(path, body, elements, props), colour_map)


@dataclass(frozen=True)
class VoxelRows:
    """A voxelized ``_solid.npy`` map: ijk (N, 3) int, values (N,), points (N, 3) metres."""

    ijk: np.ndarray
    values: np.ndarray
    points: np.ndarray

    def pitch_m(self) -> float:
        """Their voxel size from the index/metric relation (least squares), metres."""
        sizes = []
        for a in range(3):
            x = self.ijk[:, a].astype(float)
            if np.ptp(x) > 0:
                sizes.append(np.polyfit(x, self.points[:, a], 1)[0])
        return float(np.median(sizes)) if sizes else 0.0


def read_contact_npy(path: Path) -> VoxelRows:
    """Read a ContactDB voxelized map; `InputError` unless it is an (N, 7) finite array with
    integer voxel indices in [0, 64)."""
    path = Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise InputError(f"{path.name}: not a readable .npy array ({exc})") from exc
    if arr.ndim != 2 or arr.shape[1] != 7 or arr.shape[0] == 0:
        raise InputError(
            f"{path.name}: shape {arr.shape}, expected (N, 7) rows x, y, z, c, X, Y, Z"
        )
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{path.name}: non-finite entries")
    ijk = arr[:, :3]
    if np.any(ijk != np.round(ijk)) or ijk.min() < 0 or ijk.max() >= 64:
        raise InputError(f"{path.name}: columns x, y, z must be voxel indices in [0, 64)")
    return VoxelRows(ijk.astype(np.int64), arr[:, 3], arr[:, 4:7])


# ---------------------------------------------------------------------------------------
# Frames


def undo_translation(object_name: str) -> np.ndarray:
    """(3,) metres: centred mesh frame -> original ContactDB frame translation of an object."""
    from contacthandover import assets

    table = json.loads(assets.asset_path("contactdb/undo_translation.json").read_text())
    key = f"contactdb+{object_name}"
    if key not in table:
        raise UnknownObjectError(
            f"no undo translation for '{object_name}' in contactdb/undo_translation.json"
        )
    return np.asarray(table[key], dtype=float)


def _fit_distance(tree: cKDTree, points: np.ndarray) -> float:
    sample = points[:: max(1, len(points) // 3000)]
    return float(np.median(tree.query(sample)[0]))


def _icp_register(points: np.ndarray, mesh: trimesh.Trimesh) -> tuple[np.ndarray, float]:
    """Best rigid 4x4 mapping points onto the mesh: PCA alignments refined by ICP."""

    def frame(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - c, full_matrices=False)
        return c, vt

    sample = points[:: max(1, len(points) // 2000)]
    cp, vp = frame(sample)
    cm, vm = frame(mesh.sample(4000, seed=0) if hasattr(mesh, "sample") else mesh.vertices)
    best = (np.eye(4), np.inf)
    for sx in (1, -1):
        for sy in (1, -1):
            flip = np.diag([sx, sy, sx * sy])
            R = vm.T @ flip @ vp
            T0 = np.eye(4)
            T0[:3, :3] = R
            T0[:3, 3] = cm - R @ cp
            T, _, cost = trimesh.registration.icp(
                sample, mesh, initial=T0, max_iterations=40, scale=False
            )
            if cost < best[1]:
                best = (T, cost)
    return best


REGISTRATION_MAX_RESIDUAL_M = 0.002
# A map whose median distance to the mesh exceeds this (0.5 mm, though within a voxel) is
# refined by ICP too, and the refinement kept when it at least halves the distance: a map
# moved along a flat object's surfaces can stay within a voxel of it while misplaced.
REFINE_ABOVE_M = 0.0005


@dataclass(frozen=True)
class Registration:
    """A rigid fit of a map's points onto the mesh: ``T_mesh_file`` (4x4, mesh frame <- the
    file's frame after the undo translation) and the median point-to-mesh distance after it."""

    T_mesh_file: np.ndarray
    residual_m: float


@dataclass(frozen=True)
class _SurfaceTarget:
    """Dense samples of a mesh surface with their face normals and a KD-tree (for ICP)."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree


def _surface_target(mesh: trimesh.Trimesh, n: int = 80000) -> _SurfaceTarget:
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=0)
    return _SurfaceTarget(pts, mesh.face_normals[face], cKDTree(pts))


def _plane_distance(target: _SurfaceTarget, points: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the tangent plane of its nearest surface sample, metres
    (the surface distance, without the spacing error of the samples)."""
    _, idx = target.tree.query(points)
    return np.abs(((points - target.points[idx]) * target.normals[idx]).sum(axis=1))


def _median_mesh_distance(mesh, points: np.ndarray, target: _SurfaceTarget | None = None) -> float:
    target = _surface_target(mesh) if target is None else target
    return float(np.median(_plane_distance(target, points[:: max(1, len(points) // 5000)])))


def _icp(source: np.ndarray, target: _SurfaceTarget, T0: np.ndarray, iters: int = 100):
    """Rigid ICP of (N, 3) points onto the target: point-to-point (Kabsch) steps first, then
    point-to-plane (linearised) steps; pairs farther than 2.5x the median are left out.
    Returns the 4x4 transform."""
    from scipy.spatial.transform import Rotation

    T = np.array(T0, dtype=float)
    for k in range(iters):
        p = source @ T[:3, :3].T + T[:3, 3]
        d, idx = target.tree.query(p)
        keep = d <= max(2.5 * np.median(d), 2e-4)
        pk, q, n = p[keep], target.points[idx[keep]], target.normals[idx[keep]]
        dT = np.eye(4)
        if k < 15:
            cp, cq = pk.mean(axis=0), q.mean(axis=0)
            u, _, vt = np.linalg.svd((pk - cp).T @ (q - cq))
            D = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
            dT[:3, :3] = vt.T @ D @ u.T
            dT[:3, 3] = cq - dT[:3, :3] @ cp
            step = np.linalg.norm(dT[:3, 3])
        else:
            A = np.hstack([np.cross(pk, n), n])
            x, *_ = np.linalg.lstsq(A, ((q - pk) * n).sum(axis=1), rcond=None)
            dT[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
            dT[:3, 3] = x[3:]
            step = np.linalg.norm(x[3:]) + 0.05 * np.linalg.norm(x[:3])
        T = dT @ T
        if k >= 15 and step < 1e-8:
            break
    return T


def register_to_mesh(points: np.ndarray, mesh: trimesh.Trimesh) -> Registration:
    """ICP of (N, 3) points onto the mesh surface, started from the identity (the file's
    frame, kept when it converges under `REGISTRATION_MAX_RESIDUAL_M`: symmetric objects fit
    flipped too) and else from the four principal-axis alignments, lowest median residual
    (point-to-surface distance) winning."""
    target = _surface_target(mesh)
    sample = points[:: max(1, len(points) // 5000)]
    cp = sample.mean(axis=0)
    _, _, vp = np.linalg.svd(sample - cp, full_matrices=False)
    cm = target.points.mean(axis=0)
    _, _, vm = np.linalg.svd(target.points[::10] - cm, full_matrices=False)
    starts = [np.eye(4)]
    for sx in (1, -1):
        for sy in (1, -1):
            T0 = np.eye(4)
            T0[:3, :3] = vm.T @ np.diag([sx, sy, sx * sy]) @ vp
            T0[:3, 3] = cm - T0[:3, :3] @ cp
            starts.append(T0)
    best = None
    for k, T0 in enumerate(starts):
        T = _icp(sample, target, T0)
        res = _median_mesh_distance(mesh, sample @ T[:3, :3].T + T[:3, 3], target)
        if best is None or res < best.residual_m:
            best = Registration(T, res)
        if k == 0 and res <= REGISTRATION_MAX_RESIDUAL_M:
            break
    return best


@dataclass(frozen=True)
class MeshFramePoints:
    """Points in the mesh frame and how they got there: ``note`` ("undo_translation",
    "already_centred", "registered", "stand_in_icp"), ``T_mesh_file`` (the registration, None
    when none was needed) and the median fit distance (metres)."""

    points: np.ndarray
    note: str
    T_mesh_file: np.ndarray | None
    residual_m: float


def _accept_registration(
    centred: np.ndarray, reg: Registration, d_undo: float, object_name: str, label: str
) -> MeshFramePoints:
    """``centred`` (N, 3) m (the file's frame after the undo translation) moved by the ICP
    registration ``reg`` into the mesh frame, logged with its rotation (deg) and translation
    (mm); `InputError` when its residual exceeds `REGISTRATION_MAX_RESIDUAL_M`. ``d_undo``:
    the median fit distance before ICP (m, for the messages)."""
    angle = np.degrees(np.arccos(np.clip((np.trace(reg.T_mesh_file[:3, :3]) - 1) / 2, -1.0, 1.0)))
    if reg.residual_m > REGISTRATION_MAX_RESIDUAL_M:
        raise InputError(
            f"{label}: points do not fit the '{object_name}' mesh (median distance "
            f"{1000 * d_undo:.1f} mm; after ICP {1000 * reg.residual_m:.1f} mm "
            f"> {1000 * REGISTRATION_MAX_RESIDUAL_M:.0f} mm); is it another object's file?"
        )
    log.warning(
        "%s: registered onto the '%s' mesh by ICP: %.1f mm -> %.2f mm median residual, "
        "rotation %.1f deg, translation %s mm",
        label,
        object_name,
        1000 * d_undo,
        1000 * reg.residual_m,
        angle,
        np.round(1000 * reg.T_mesh_file[:3, 3], 1).tolist(),
    )
    moved = centred @ reg.T_mesh_file[:3, :3].T + reg.T_mesh_file[:3, 3]
    return MeshFramePoints(moved, "registered", reg.T_mesh_file, reg.residual_m)


def _contactdb_to_mesh_frame(
    points: np.ndarray,
    centred: np.ndarray,
    tree: cKDTree,
    object_name: str,
    mesh: trimesh.Trimesh,
    tolerance_m: float,
    label: str,
) -> MeshFramePoints:
    """A map of a ContactDB mesh into its frame. ``centred`` (N, 3) m (``points`` (N, 3) m
    minus the undo translation) when it fits within ``tolerance_m`` (m), unless its median
    surface distance exceeds `REFINE_ABOVE_M` and an ICP registration at least halves it
    (within `REGISTRATION_MAX_RESIDUAL_M`); else ``points`` as they are when those fit;
    else the ICP registration (`_accept_registration`). ``tree``: mesh surface samples."""
    d_undo = _fit_distance(tree, centred)
    if d_undo <= tolerance_m:
        d_exact = _median_mesh_distance(mesh, centred)
        if d_exact <= REFINE_ABOVE_M:
            return MeshFramePoints(centred, "undo_translation", None, d_exact)
        reg = register_to_mesh(centred, mesh)
        if reg.residual_m > 0.5 * d_exact or reg.residual_m > REGISTRATION_MAX_RESIDUAL_M:
            log.info(
                "%s: fits after the undo translation (median %.2f mm); ICP gives %.2f mm, not kept",
                label,
                1000 * d_exact,
                1000 * reg.residual_m,
            )
            return MeshFramePoints(centred, "undo_translation", None, d_exact)
        d_undo = d_exact
    else:
        d_raw = _fit_distance(tree, points)
        if d_raw <= tolerance_m:
            log.info("%s: points already fit the centred mesh; undo translation not applied", label)
            return MeshFramePoints(points, "already_centred", None, d_raw)
        reg = register_to_mesh(centred, mesh)
        d_undo = min(d_undo, d_raw)
    return _accept_registration(centred, reg, d_undo, object_name, label)


def _stand_in_to_mesh_frame(
    centred: np.ndarray,
    tree: cKDTree,
    object_name: str,
    mesh: trimesh.Trimesh,
    source: str,
    tolerance_m: float,
    label: str,
) -> MeshFramePoints:
    """A map onto a ``source`` stand-in mesh (another frame): ``centred`` (N, 3) m registered
    by PCA + ICP (`_icp_register`), logged as approximate; `InputError` when the median
    residual exceeds 3 ``tolerance_m``. ``tree``: samples of the mesh surface."""
    T, _ = _icp_register(centred, mesh)
    moved = centred @ T[:3, :3].T + T[:3, 3]
    d = _fit_distance(tree, moved)
    log.warning(
        "%s: '%s' mesh is a %s stand-in; map registered to it by ICP (approximate, "
        "median residual %.1f mm)",
        label,
        object_name,
        source,
        1000 * d,
    )
    if d > 3 * tolerance_m:
        raise InputError(
            f"{label}: could not register the map onto the {source} stand-in "
            f"mesh of '{object_name}' (residual {1000 * d:.1f} mm)"
        )
    return MeshFramePoints(moved, "stand_in_icp", np.asarray(T, float), d)


def to_mesh_frame_info(
    points: np.ndarray,
    object_name: str,
    mesh: trimesh.Trimesh,
    source: str,
    tolerance_m: float,
    label: str,
) -> MeshFramePoints:
    """(N, 3) points of a ContactDB file -> the mesh file's frame (see module doc).

    ``source`` is the asset source of ``mesh`` ("contactdb" or "ycb" stand-in). A ContactDB map
    that fits neither after the undo translation nor as-is is registered by ICP
    (`register_to_mesh`) and accepted when the median residual is under
    `REGISTRATION_MAX_RESIDUAL_M` (transform logged); `InputError` otherwise.
    """
    tree = cKDTree(surface_samples(mesh, tolerance_m / 3))
    shift = (
        undo_translation(object_name)
        if source == "contactdb" or object_name == "banana"
        else np.zeros(3)
    )
    centred = points - shift
    if source == "contactdb":
        return _contactdb_to_mesh_frame(
            points, centred, tree, object_name, mesh, tolerance_m, label
        )
    return _stand_in_to_mesh_frame(centred, tree, object_name, mesh, source, tolerance_m, label)


def to_mesh_frame(
    points: np.ndarray,
    object_name: str,
    mesh: trimesh.Trimesh,
    source: str,
    tolerance_m: float,
    label: str,
) -> np.ndarray:
    """The points of `to_mesh_frame_info` alone."""
    return to_mesh_frame_info(points, object_name, mesh, source, tolerance_m, label).points


def _face_samples(vmap: VertexMap, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on fully observed faces and their values interpolated from the vertices."""
    if len(vmap.faces) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    faces = vmap.faces[np.all(vmap.values[vmap.faces] > 0, axis=1)]
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    points_list, values_list = [], []
    tris = vmap.vertices[faces]
    vals = vmap.values[faces]
    edge = np.linalg.norm(tris[:, [1, 2, 0]] - tris, axis=2).max(axis=1)
    n_sub = np.clip(np.ceil(edge / spacing_m).astype(int), 1, 32)
    for n in np.unique(n_sub):
        if n == 1:
            continue
        sel = n_sub == n
        a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = a + b <= n
        bary = np.stack([1 - (a[keep] + b[keep]) / n, a[keep] / n, b[keep] / n], axis=1)
        points_list.append(np.einsum("kj,fjd->fkd", bary, tris[sel]).reshape(-1, 3))
        values_list.append(np.einsum("kj,fj->fk", bary, vals[sel]).reshape(-1))
    if not points_list:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(points_list), np.concatenate(values_list)


READER_VERSION = "real-v3"  # part of the cache key of real maps


@dataclass(frozen=True)
class RealMap:
    """A real map on the object's grid: (R, R, R) uint8 labels, how its points reached the mesh
    frame (``frame_note``), the registration (None if none was needed) and the fit residual."""

    labels: np.ndarray
    frame_note: str
    T_mesh_file: np.ndarray | None
    residual_m: float


def read_ply_map(
    path: Path,
    object_name: str,
    mesh: trimesh.Trimesh,
    source: str,
    vox: VoxelizedMesh,
    colour_map: str | None = None,
) -> RealMap:
    """A per-vertex PLY map -> labels on ``vox`` (mesh frame) and its frame handling
    (``colour_map``: see `read_contact_ply`)."""
    vmap = read_contact_ply(path, colour_map)
    pitch = vox.frame.voxel_size_m
    if vmap.kind == "raw":
        extra_points, extra_values = _face_samples(vmap, 0.5 * pitch)
        points = np.concatenate([vmap.vertices, extra_points])
        raw = np.concatenate([vmap.values, extra_values])
        try:
            processed = contactdb_sigmoid(raw)
        except InputError as exc:
            raise InputError(f"{path.name}: {exc}") from exc
    else:
        points, processed = vmap.vertices, vmap.values
    fit = to_mesh_frame_info(points, object_name, mesh, source, 1.5 * pitch, path.name)
    voxel_values = transfer_to_voxels(vox, fit.points, processed)
    labels = _checked_grid(vox, labels_from_processed(voxel_values), path.name)
    note = fit.note if vmap.kind == "raw" else f"{fit.note}; {vmap.kind}"
    return RealMap(labels, note, fit.T_mesh_file, fit.residual_m)


def ply_map_to_labels(
    path: Path, object_name: str, mesh: trimesh.Trimesh, source: str, vox: VoxelizedMesh
) -> np.ndarray:
    """A per-vertex PLY map -> (R, R, R) uint8 labels on ``vox`` (mesh frame)."""
    return read_ply_map(path, object_name, mesh, source, vox).labels


def npy_map_to_labels(
    path: Path, object_name: str, mesh: trimesh.Trimesh, source: str, vox: VoxelizedMesh
) -> np.ndarray:
    """A voxelized ``_solid.npy`` map -> (R, R, R) uint8 labels on ``vox`` (mesh frame)."""
    rows = read_contact_npy(path)
    observed = rows.values > 0
    if not observed.any():
        raise InputError(f"{path.name}: no observed contact value (column c is all zero)")
    their_pitch = abs(rows.pitch_m())
    radius = max(vox.frame.voxel_size_m, their_pitch)
    processed = contactdb_sigmoid(rows.values)
    pts = to_mesh_frame(rows.points[observed], object_name, mesh, source, 1.5 * radius, path.name)
    voxel_values = transfer_to_voxels(vox, pts, processed[observed], radius_m=radius)
    return _checked_grid(vox, labels_from_processed(voxel_values), path.name)


def _checked_grid(vox: VoxelizedMesh, surface_labels: np.ndarray, label: str) -> np.ndarray:
    observed = surface_labels != LABEL_IGNORE
    if observed.mean() < 0.2:
        raise InputError(
            f"{label}: only {100 * observed.mean():.0f}% of the surface voxels "
            "received a value; the map does not cover this mesh"
        )
    return surface_labels_to_grid(vox, surface_labels)


# ---------------------------------------------------------------------------------------
# Folder scan

_PLY_RE = re.compile(r"^full(\d+)_([a-z]+)$")
_NPY_RE = re.compile(r"^full(\d+)_([a-z]+)_(.+)_solid\.npy$")


def scan_contact_data(root: Path, intent: str = "use") -> dict[str, dict[int, Path]]:
    """Find ContactDB map files under ``root`` by their names: ``full<P>_<intent>/<obj>.ply``
    and ``full<P>_<intent>_<obj>_solid.npy``. Returns object -> participant -> path (a PLY is
    preferred over an NPY of the same map). `InputError` for a missing folder or one with no
    map; `UnknownObjectError` for a `use` file naming an object that is not a `use` object."""
    from contacthandover import assets

    root = Path(root)
    if not root.is_dir():
        raise InputError(f"--contact-data {root}: not a folder")
    known = set(assets.contactdb_use_objects())
    found: dict[str, dict[int, Path]] = {}
    for path in sorted(root.rglob("*")):
        if not path.is_file():
            continue
        m_ply = _PLY_RE.match(path.parent.name) if path.suffix.lower() == ".ply" else None
        m_npy = _NPY_RE.match(path.name)
        if m_ply:
            participant, file_intent, obj = int(m_ply.group(1)), m_ply.group(2), path.stem
        elif m_npy:
            participant, file_intent, obj = int(m_npy.group(1)), m_npy.group(2), m_npy.group(3)
        else:
            continue
        if file_intent != intent:
            continue
        obj = obj.lower()
        if obj not in known:
            raise UnknownObjectError(
                f"{path}: '{obj}' is not a ContactDB `{intent}` object "
                f"({', '.join(sorted(known)[:5])}, ...); rename or remove "
                "the file"
            )
        per = found.setdefault(obj, {})
        if participant in per and per[participant].suffix.lower() == ".ply":
            continue
        per[participant] = path
    if not found:
        raise InputError(
            f"--contact-data {root}: no ContactDB map found (expected "
            f"full<N>_{intent}/<object>.ply or full<N>_{intent}_<object>_solid.npy)"
        )
    return found


def map_file_to_labels(
    path: Path, object_name: str, mesh: trimesh.Trimesh, source: str, vox: VoxelizedMesh
) -> np.ndarray:
    """Either format -> (R, R, R) uint8 labels (by the file's suffix)."""
    return read_real_map(path, object_name, mesh, source, vox).labels


def read_real_map(
    path: Path,
    object_name: str,
    mesh: trimesh.Trimesh,
    source: str,
    vox: VoxelizedMesh,
    colour_map: str | None = None,
) -> RealMap:
    """Either format -> `RealMap` (by the file's suffix); `InputError` for a missing file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: contact map file is missing")
    if path.suffix.lower() == ".ply":
        return read_ply_map(path, object_name, mesh, source, vox, colour_map)
    return RealMap(npy_map_to_labels(path, object_name, mesh, source, vox), "npy", None, 0.0)


# ---------------------------------------------------------------------------------------
# Manifest folders (``../shared/contact_real/contactdb/manifest.json``)

MANIFEST_NAME = "manifest.json"
# format -> colour map to decode (None: raw values, red = green = blue)
MANIFEST_FORMATS = {"ply_raw_thermal": None, "ply_inferno_approx": "inferno"}


@dataclass(frozen=True)
class ManifestEntry:
    """One map listed by a ``manifest.json``: the file, its expected sha256, the participant
    (None when not recorded), where it comes from, and whether it is known to fit the asset mesh
    without registration."""

    object_name: str
    path: Path
    sha256: str
    participant: int | None
    source: str
    intent: str
    fits_asset_mesh: bool
    format: str = "ply_raw_thermal"

    def provenance(self) -> dict:
        """JSON-ready provenance: file, sha256, participant (or None), source, format."""
        return {
            "file": str(self.path),
            "sha256": self.sha256,
            "participant": self.participant,
            "source": self.source,
            "format": self.format,
        }


def is_manifest_folder(root: Path) -> bool:
    """Whether ``root`` is a folder holding a ``manifest.json``."""
    return (Path(root) / MANIFEST_NAME).is_file()


def read_manifest(root: Path, intent: str = "use") -> dict[str, ManifestEntry]:
    """Object -> entry of a manifest folder; `InputError` (one line) for an unreadable or
    malformed manifest, an unknown format, or a listed file that is missing. The sha256 is
    checked when a map is read (`verify_entry`)."""
    root = Path(root)
    path = root / MANIFEST_NAME
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: unreadable manifest ({exc})") from exc
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt not in MANIFEST_FORMATS:
        raise InputError(f"{path}: format {fmt!r}, expected one of {', '.join(MANIFEST_FORMATS)}")
    src = data.get("source") or {}
    source = str(data.get("dataset", "unknown dataset"))
    if isinstance(src, dict) and src.get("repository"):
        source += f"; {src['repository']}@{str(src.get('commit', '?'))[:12]}:{src.get('path', '')}"
    entries: dict[str, ManifestEntry] = {}
    for i, raw in enumerate(data.get("maps") or []):
        try:
            obj = str(raw["object"]).lower()
            file_path = root / str(raw["file"])
            digest = str(raw["sha256"]).lower()
            participant = raw.get("participant")
            participant = None if participant is None else int(participant)
            entry_intent = str(raw.get("intent", intent))
            fits = bool(raw.get("fits_asset_mesh", True))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: map #{i} lacks object/file/sha256 ({exc!r})") from exc
        if entry_intent != intent:
            continue
        if not re.fullmatch(r"[0-9a-f]{64}", digest):
            raise InputError(f"{path}: map '{obj}' has a malformed sha256 '{digest}'")
        if not file_path.is_file():
            raise InputError(f"{path}: map '{obj}' names {file_path.name}, which is missing")
        if obj in entries:
            raise InputError(f"{path}: object '{obj}' is listed twice")
        entries[obj] = ManifestEntry(
            obj, file_path, digest, participant, source, intent, fits, str(fmt)
        )
    if not entries:
        raise InputError(f"{path}: no `{intent}` map listed")
    return entries


def manifest_entry(root: Path, name: str, note: str = "") -> ManifestEntry:
    """The manifest folder ``root``'s entry for object ``name``, its sha256 checked; a
    one-line `InputError` naming the folder when it lists none (``note``: what the name is,
    put before the names it has)."""
    entries = read_manifest(root)
    if name not in entries:
        raise InputError(
            f"--contact-data {root}: no map of '{name}' in its manifest "
            f"({note}has {', '.join(sorted(entries))})"
        )
    verify_entry(entries[name])
    return entries[name]


def verify_entry(entry: ManifestEntry) -> None:
    """`InputError` unless the file's sha256 is the manifest's."""
    from contacthandover.assets import file_sha256

    actual = file_sha256(entry.path)
    if actual != entry.sha256:
        raise InputError(
            f"{entry.path.name}: sha256 {actual[:12]}... differs from the manifest's "
            f"{entry.sha256[:12]}...; the file was changed or replaced"
        )
