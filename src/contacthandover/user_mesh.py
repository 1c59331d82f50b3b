"""A user's own mesh file as an object: ``--object PATH`` (.obj, .stl, .ply, .glb/.gltf).

`register_mesh(path, scale)` checks the file (a mesh with triangles, finite, its bounding box
between `MIN_EXTENT_M` and `MAX_EXTENT_M` after `scale`), repairs it where trimesh can
(merged vertices, degenerate and duplicate faces dropped, holes filled, consistent outward
winding) and writes the result once, atomically, as ``mesh.stl`` with a ``meta.json`` under
``<cache_dir>/user_meshes/<key>`` (``cache_dir``: `assets.cache_dir()`, passed in), where
``<key> = <stem>-<sha256[:12]>[-x<scale>]`` of the file's bytes: never beside the user's
file. It returns the object name
``mesh:<key>``, which `assets.resolve_object` turns into an `ObjectAsset` (source "mesh")
in any process on this machine. From there the object is what a ContactDB mesh is: the
convex decomposition (CoACD) and mass (volume x density) of `sim.objects` are computed
from the cached STL and cached by its sha256; it has no participant maps, so its metrics
are against the predicted cluster (``contact_source: predicted``), as a YCB tool's are,
unless the user gives contact maps of their own (`contacts.user_maps`, ``--contact-data DIR``):
files named after the mesh file's stem in the ContactDB formats, in the mesh file's frame and
units (``--object-scale`` applies to them too); the metrics are then against those maps
(``contact_source: user``).
The mesh keeps the file's own frame (only scaled): poses of "obj" are poses of that frame.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError, UnknownObjectError

PREFIX = "mesh:"
SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
MAX_EXTENT_M = 1.0  # a table-top object: larger is almost always millimetres or centimetres
MIN_EXTENT_M = 0.02
CACHE_SUBDIR = "user_meshes"
MESH_FILE = "mesh.stl"
META_FILE = "meta.json"


@dataclass(frozen=True)
class UserMesh:
    """A registered mesh: its object name, cache folder and what was done to it."""

    name: str  # "mesh:<key>"
    folder: Path
    source_path: Path
    source_sha256: str
    scale: float
    extents_m: tuple[float, float, float]
    repairs: tuple[str, ...]

    @property
    def mesh_path(self) -> Path:
        return self.folder / MESH_FILE


def is_mesh_path(text: str) -> bool:
    """True when an ``--object`` value names a mesh file rather than a catalogue object (a
    known suffix, or a path separator in it)."""
    text = str(text)
    return Path(text).suffix.lower() in SUFFIXES or os.sep in text or text.startswith(".")


def cache_root(cache_dir: Path) -> Path:
    """Where the registered meshes live under the project's cache folder."""
    return Path(cache_dir) / CACHE_SUBDIR


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _key(path: Path, sha: str, scale: float) -> str:
    stem = re.sub(r"[^a-z0-9_]+", "_", path.stem.lower()).strip("_")[:32] or "mesh"
    key = f"{stem}-{sha[:12]}"
    return key if scale == 1.0 else f"{key}-x{scale:g}"


def check_scale(scale: float) -> float:
    """``scale`` if it is a finite factor > 0; `InputError` otherwise."""
    if isinstance(scale, bool) or not np.isfinite(scale) or scale <= 0:
        raise InputError(f"--object-scale must be a finite number > 0, got {scale}")
    return float(scale)


def read_mesh(path: Path):
    """The triangles of a mesh file (a scene's geometry concatenated), mesh-file frame and
    units; `InputError` (one line) for a missing path, an unknown suffix, a file trimesh
    cannot read, a point cloud without faces or an empty mesh."""
    import trimesh

    path = Path(path)
    if not path.exists():
        raise InputError(f"--object {path}: no such file")
    if not path.is_file():
        raise InputError(f"--object {path}: not a file")
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(
            f"--object {path}: unknown mesh format '{path.suffix}'; use one of "
            f"{', '.join(SUFFIXES)}"
        )
    try:
        loaded = trimesh.load(str(path))
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for bad files
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"--object {path}: not a readable mesh ({reason})") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not geoms and any(isinstance(g, trimesh.PointCloud) for g in loaded.geometry.values()):
            loaded = trimesh.PointCloud(np.zeros((1, 3)))
        else:
            loaded = trimesh.util.concatenate(geoms) if geoms else trimesh.Trimesh()
    if isinstance(loaded, trimesh.PointCloud):
        raise InputError(
            f"--object {path}: a point cloud without faces ({len(loaded.vertices)} points); "
            "give a mesh with triangles (reconstruct a surface first)"
        )
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"--object {path}: no triangles in the file (empty or not a mesh)")
    if not np.isfinite(loaded.vertices).all():
        raise InputError(f"--object {path}: vertices that are NaN or infinite")
    return loaded


def check_size(extents_m: np.ndarray, path: Path, scale: float) -> None:
    """`InputError` with a hint for `--object-scale` when the largest side of the (scaled)
    bounding box is above `MAX_EXTENT_M` or below `MIN_EXTENT_M`."""
    size = float(np.max(extents_m))
    if MIN_EXTENT_M <= size <= MAX_EXTENT_M:
        return
    at = f" at --object-scale {scale:g}" if scale != 1.0 else ""
    if size > MAX_EXTENT_M:
        raise InputError(
            f"--object {path}: bounding box {size:.3g} m{at}, above {MAX_EXTENT_M:g} m; a mesh "
            "in millimetres needs --object-scale 0.001 (centimetres: 0.01)"
        )
    raise InputError(
        f"--object {path}: bounding box {size:.3g} m{at}, below {MIN_EXTENT_M * 100:g} cm; "
        f"pass --object-scale with a factor that makes it 2 cm-1 m (e.g. {0.1 / size:.3g} "
        "for 10 cm)"
    )


def repaired(mesh, path: Path) -> tuple[object, tuple[str, ...]]:
    """A watertight copy of `mesh` with outward normals and what was done; `InputError`
    naming the open edges when trimesh cannot close it."""
    import trimesh

    mesh = mesh.copy()
    done: list[str] = []
    n_v, n_f = len(mesh.vertices), len(mesh.faces)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)  # UV and normal seams too
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.vertices) != n_v or len(mesh.faces) != n_f:
        done.append(
            f"merged/cleaned {n_v}->{len(mesh.vertices)} vertices, {n_f}->{len(mesh.faces)} faces"
        )
    if len(mesh.faces) == 0:
        raise InputError(f"--object {path}: only degenerate triangles (no area)")
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        if mesh.is_watertight:
            done.append("filled holes")
    if not mesh.is_watertight:
        edges = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
        raise InputError(
            f"--object {path}: not watertight and trimesh cannot close it ({len(edges)} open "
            "edges); close the surface in a mesh editor and export it again"
        )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        done.append("fixed winding")
    if mesh.volume < 0:
        mesh.invert()
        done.append("turned normals outward")
    if not mesh.volume > 0:
        raise InputError(f"--object {path}: encloses no volume (flat or self-cancelling)")
    return mesh, tuple(done)


def register_mesh(path: Path | str, scale: float, cache_dir: Path) -> UserMesh:
    """Check, scale, repair and cache a mesh file under ``cache_dir`` (`assets.cache_dir()`);
    returns its `UserMesh` (``.name`` is the object name every command and
    `pipeline.prepare` take). A valid cache entry is reused as it is; a damaged one is
    rebuilt with one warning line."""
    path, scale = Path(path).expanduser(), check_scale(scale)
    mesh = read_mesh(path)
    sha = _sha256(path)
    key = _key(path, sha, scale)
    folder = cache_root(cache_dir) / key
    cached = _cached(folder)
    if cached is not None and cached.source_sha256 == sha:
        return cached
    mesh.apply_scale(scale)
    check_size(mesh.extents, path, scale)
    mesh, repairs = repaired(mesh, path)
    meta = {
        "name": PREFIX + key,
        "source_path": str(path.resolve()),
        "source_sha256": sha,
        "scale": scale,
        "extents_m": [float(x) for x in mesh.extents],
        "volume_m3": float(mesh.volume),
        "repairs": list(repairs),
    }
    _write_entry(folder, mesh, meta)
    entry = _cached(folder)
    if entry is None:  # pragma: no cover - the entry was just written
        raise InputError(f"could not cache {path} under {folder}")
    return entry


def _write_entry(folder: Path, mesh, meta: dict) -> None:
    """Write ``mesh.stl`` and ``meta.json`` (with the STL's sha256) into a temporary folder
    beside `folder`, then rename it into place: a reader sees all of the entry or none."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        mesh.export(str(tmp / MESH_FILE))
        meta = {**meta, "mesh_sha256": _sha256(tmp / MESH_FILE)}
        (tmp / META_FILE).write_text(json.dumps(meta, indent=1))
        if folder.exists():
            shutil.rmtree(folder, ignore_errors=True)
        try:
            os.replace(tmp, folder)
        except OSError:
            if not (folder / META_FILE).is_file():  # another process did not win the race
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _cached(folder: Path) -> UserMesh | None:
    """The cache entry in `folder`, or None when it is absent or damaged (a damaged one gets
    one warning line naming it and is rebuilt by `register_mesh`)."""
    from contacthandover.storage import warn_damaged

    key = folder.name
    meta_path = folder / META_FILE
    if not folder.exists():
        return None
    try:
        meta = json.loads(meta_path.read_text())
        if _sha256(folder / MESH_FILE) != meta["mesh_sha256"]:
            raise ValueError("mesh.stl differs from the sha256 its meta.json records")
        return UserMesh(
            PREFIX + key,
            folder,
            Path(meta["source_path"]),
            str(meta["source_sha256"]),
            float(meta["scale"]),
            tuple(float(x) for x in meta["extents_m"]),
            tuple(meta["repairs"]),
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warn_damaged(meta_path, f"{type(exc).__name__}: {exc}", "rebuilding the entry")
        return None


def resolve(name: str, cache_dir: Path) -> UserMesh:
    """The registered mesh of an object name ``mesh:<key>`` under ``cache_dir``;
    `UnknownObjectError` naming the fix when this machine's cache does not hold it."""
    key = name[len(PREFIX) :] if name.startswith(PREFIX) else name
    ok = key and "/" not in key and key not in (".", "..")
    entry = _cached(cache_root(cache_dir) / key) if ok else None
    if entry is None:
        raise UnknownObjectError(
            f"object '{name}' is not a registered mesh on this machine; pass the file itself "
            "with --object PATH (and --object-scale)"
        )
    return entry


def object_name(value: str, scale: float, cache_dir: Path) -> str:
    """The object name for an ``--object`` value: a mesh path is registered (`register_mesh`)
    and its ``mesh:<key>`` returned; any other value is returned unchanged (a scale other
    than 1 is refused for it: the shipped objects have their own size)."""
    if is_mesh_path(value):
        return register_mesh(value, scale, cache_dir).name
    if check_scale(scale) != 1.0:
        raise InputError(f"--object-scale applies to a mesh file only, not to '{value}'")
    return value


def mug_like_mesh(
    radius_m: float = 0.04, height_m: float = 0.095, wall_m: float = 0.006, sections: int = 48
):
    """A watertight mug-like mesh (mesh frame: base centre at the origin, z up, handle on
    +x): an open-topped cylindrical cup (outer wall, inner wall, rim, solid base) and a
    handle that is a half torus whose end caps stand against the wall. For examples and tests."""
    import trimesh

    ring = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    c, s = np.cos(ring), np.sin(ring)
    r_in, base = radius_m - wall_m, wall_m
    loops = [  # (radius, z) from the outside bottom, up, over the rim, down the inside
        (radius_m, 0.0),
        (radius_m, height_m),
        (r_in, height_m),
        (r_in, base),
    ]
    vertices = [np.column_stack([r * c, r * s, np.full(sections, z)]) for r, z in loops]
    verts = np.vstack(vertices + [[[0, 0, 0]], [[0, 0, base]]])
    bottom, inner = len(verts) - 2, len(verts) - 1
    faces = []
    for k in range(len(loops) - 1):
        for i in range(sections):
            j = (i + 1) % sections
            a, b = k * sections + i, k * sections + j
            faces += [[a, b, b + sections], [a, b + sections, a + sections]]
    last = (len(loops) - 1) * sections
    for i in range(sections):
        j = (i + 1) % sections
        faces.append([bottom, j, i])  # outer bottom, facing -z
        faces.append([inner, last + i, last + j])  # inner floor, facing +z
    cup = trimesh.Trimesh(verts, np.asarray(faces), process=True)
    cup.fix_normals()
    # The handle's end caps stand 0.5 mm off the outer wall: one rigid body of two disjoint
    # closed surfaces (CoACD takes ~20x longer on surfaces that cut through each other).
    handle = _half_torus(
        major_m=0.028, minor_m=0.0065, centre=(radius_m + 0.0005, 0.0, height_m * 0.5)
    )
    mug = trimesh.util.concatenate([cup, handle])
    return mug


def _half_torus(major_m: float, minor_m: float, centre, n_u: int = 24, n_v: int = 16):
    """A capped half torus in the x-z plane (the +x half), tube radius `minor_m`."""
    import trimesh

    u = np.linspace(-np.pi / 2, np.pi / 2, n_u)
    v = np.linspace(0, 2 * np.pi, n_v, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rr = major_m + minor_m * np.cos(vv)
    pts = np.stack([rr * np.cos(uu), minor_m * np.sin(vv), rr * np.sin(uu)], -1).reshape(-1, 3)
    faces = []
    for i in range(n_u - 1):
        for j in range(n_v):
            k = (j + 1) % n_v
            a, b, cc, d = i * n_v + j, i * n_v + k, (i + 1) * n_v + k, (i + 1) * n_v + j
            faces += [[a, b, cc], [a, cc, d]]
    ends = np.array([[0.0, 0.0, -major_m], [0.0, 0.0, major_m]])
    start, stop = len(pts), len(pts) + 1
    for j in range(n_v):
        k = (j + 1) % n_v
        faces.append([start, k, j])
        faces.append([stop, (n_u - 1) * n_v + j, (n_u - 1) * n_v + k])
    mesh = trimesh.Trimesh(np.vstack([pts, ends]), np.asarray(faces), process=True)
    mesh.fix_normals()
    mesh.apply_translation(centre)
    return mesh
