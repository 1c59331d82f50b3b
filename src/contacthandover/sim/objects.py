"""Objects as PyBullet bodies: ContactDB meshes with a cached convex decomposition, YCB
objects from their ``_compound.urdf``.

ContactDB STL meshes are concave (mugs, glasses); PyBullet would turn a single mesh into one
convex hull, so each mesh is decomposed with CoACD once and the hulls are cached in
``assets.cache_dir()/"convex"/<sha256 of the mesh file>.obj`` (one ``o`` group per hull) with
a ``.json`` holding the mass properties. Mass = volume x `DecompositionConfig.density_kg_m3`
(1000 kg/m^3, household plastic/ceramic average), clamped to [`min_mass_kg`, `max_mass_kg`];
the volume is the mesh's own when it is watertight, else the summed hull volume.
A mesh above `DecompositionConfig.max_faces` is decimated first; when the hulls of the
decimation leave more than ``max_outside_share`` of the surface ``outside_gap_m`` outside
(`hull_fidelity`: thin walls and rims cut away), larger decimations and then the mesh itself
are decomposed (`_faithful_hulls`); the JSON records each try.
Both files are written atomically, the JSON last with the OBJ's sha256 and hull count; an
entry that fails those checks when read (a cut or garbled file, a missing companion) is
recomputed and overwritten with one warning line naming the file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover import assets
from contacthandover.assets import file_sha256
from contacthandover.errors import AssetError
from contacthandover.sim import recorded
from contacthandover.sim._pb import get_T_world_base, load_urdf
from contacthandover.sim.config import DecompositionConfig
from contacthandover.storage import warn_damaged, write_text_atomic

log = logging.getLogger(__name__)
_DEFAULT_DECOMPOSITION = DecompositionConfig()  # the default of the functions below


@dataclass(frozen=True)
class ConvexDecomposition:
    """Hulls of one mesh, in the mesh file's frame, and its mass properties."""

    hulls: tuple[np.ndarray, ...]  # each (V, 3) float metres, mesh frame
    mass_kg: float
    volume_m3: float
    com_mesh: np.ndarray  # (3,) centre of mass, mesh frame
    inertia_diag_kg_m2: np.ndarray  # (3,) principal moments about the COM (mesh axes)
    seconds: float  # wall time the decomposition took when it was computed
    cache_path: Path
    cpu_seconds: float = float("nan")  # its CPU time (meaningful on a loaded machine)
    outside_share: float = float("nan")  # share of the surface beyond the hulls (`hull_fidelity`)


def _load_mesh(path: Path):
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for bad files
        raise AssetError(f"unreadable mesh {path} ({exc}); re-download the assets") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise AssetError(f"unreadable mesh {path}: no triangles; re-download the assets")
    return mesh


def _write_hulls_obj(path: Path, hulls: list[np.ndarray], faces: list[np.ndarray]) -> str:
    """Write the hulls (one ``o`` group each, mesh frame, metres) atomically as one OBJ;
    returns the sha256 of its bytes (recorded in the cache entry's JSON)."""
    lines, offset = [], 1
    for i, (v, f) in enumerate(zip(hulls, faces, strict=True)):
        lines.append(f"o hull_{i}")
        lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in v]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in f]
        offset += len(v)
    text = "\n".join(lines) + "\n"
    write_text_atomic(path, text)
    return hashlib.sha256(text.encode()).hexdigest()


def _read_hulls_obj(path: Path) -> list[np.ndarray]:
    """The hulls of an OBJ written by `_write_hulls_obj`, each (V, 3) metres; ValueError when
    the file is cut short or garbled (no final newline, a vertex before the first group, a
    bad number, a face index outside the file's vertices, a hull with < 4 finite vertices
    or no face)."""
    text = path.read_text()
    if not text.endswith("\n"):
        raise ValueError("cut short (no final newline)")
    hulls: list[list[list[float]]] = []
    n_faces: list[int] = []
    n_vertices = 0
    for line in text.splitlines():
        if line.startswith("o "):
            hulls.append([])
            n_faces.append(0)
        elif line.startswith(("v ", "f ")) and not hulls:
            raise ValueError("geometry before the first hull group")
        elif line.startswith("v "):
            hulls[-1].append([float(x) for x in line.split()[1:4]])
            n_vertices += 1
        elif line.startswith("f "):
            idx = [int(x.split("/")[0]) for x in line.split()[1:]]
            if len(idx) < 3 or min(idx) < 1 or max(idx) > n_vertices:
                raise ValueError(f"face {line!r} outside the {n_vertices} vertices")
            n_faces[-1] += 1
    out = [np.asarray(h, float).reshape(-1, 3) for h in hulls]
    for i, (h, nf) in enumerate(zip(out, n_faces, strict=True)):
        if len(h) < 4 or nf == 0 or not np.isfinite(h).all():
            raise ValueError(f"hull {i}: {len(h)} vertices, {nf} faces")
    return out


def _refit_to(hull_points: np.ndarray, mesh, tol_m: float = 0.002) -> np.ndarray:
    """Tighten a hull computed on a decimated copy of a watertight `mesh`: keep the hull's
    own points that are inside the real mesh (or within `tol_m` of it; those on CoACD's cut
    planes are inside) and add the real mesh's vertices inside the hull, so the hull hugs
    the real surface instead of the decimation's, which can bulge out by millimetres."""
    import trimesh
    from scipy.spatial import ConvexHull, QhullError

    hull_points = np.asarray(hull_points, float)
    try:
        eq = ConvexHull(hull_points).equations  # n . x + d <= 0 inside
    except (QhullError, ValueError):
        return hull_points
    vertices = np.asarray(mesh.vertices)
    inside = np.all(vertices @ eq[:, :3].T + eq[:, 3] <= tol_m, axis=1)
    depth = trimesh.proximity.signed_distance(mesh, hull_points)  # > 0 inside the mesh
    points = np.vstack([hull_points[depth >= -tol_m], vertices[inside]])
    return points if len(points) >= 4 else hull_points


def convex_decomposition(
    mesh_path: Path, config: DecompositionConfig = _DEFAULT_DECOMPOSITION
) -> ConvexDecomposition:
    """Convex hulls and mass properties of a mesh, computed once and cached by its sha256."""
    mesh_path = Path(mesh_path)
    if not mesh_path.is_file():
        raise AssetError(f"asset missing: {mesh_path}; run `contacthandover assets --check`")
    folder = assets.cache_dir() / "convex"
    stem = f"{file_sha256(mesh_path)}_{config.key()}"
    obj_path, meta_path = folder / f"{stem}.obj", folder / f"{stem}.json"
    cached = _cached_decomposition(obj_path, meta_path)
    if cached is not None:
        return cached

    import coacd

    mesh = _load_mesh(mesh_path)
    coacd.set_log_level("error")
    t0, c0 = time.perf_counter(), time.process_time()
    hulls, work, fidelity = _faithful_hulls(mesh, config, mesh_path.name)
    seconds, cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    if not hulls:
        raise AssetError(
            f"convex decomposition of {mesh_path} produced no solid hull; "
            "the mesh may be degenerate"
        )
    mass, volume, com, inertia = _mass_properties(mesh, hulls, config)
    deco = ConvexDecomposition(
        tuple(np.asarray(h.vertices) for h in hulls),
        mass,
        volume,
        com,
        inertia,
        seconds,
        obj_path,
        cpu_seconds,
        fidelity["outside_share"],
    )
    _write_cache(
        deco, hulls, meta_path, mesh_path, len(mesh.faces), len(work.faces), config, fidelity
    )
    log.info(
        "convex decomposition of %s: %d hulls in %.1f s (%.1f s CPU; cached at %s)",
        mesh_path.name,
        len(hulls),
        seconds,
        cpu_seconds,
        obj_path,
    )
    return deco


# (OBJ path, its sha256) -> its hulls as parsed: the file is checked against its JSON's sha256
# on every read, but parsed in Python once per process (0.27 s for the mug's, every world)
_PARSED_HULLS: dict[tuple[str, str], tuple[np.ndarray, ...]] = {}


def _cached_decomposition(obj_path: Path, meta_path: Path) -> ConvexDecomposition | None:
    """The decomposition cached at `obj_path` (hulls, mesh frame, metres) and `meta_path`
    (mass properties, the OBJ's sha256 and hull count); None when neither file exists (a
    first build) or the entry is damaged: one file without its companion, a cut or garbled
    file, a checksum or hull count that does not match (one warning line naming the file;
    the caller recomputes the entry and overwrites both files)."""
    if not (obj_path.is_file() or meta_path.is_file()):
        return None
    bad = obj_path
    try:
        if not meta_path.is_file():
            raise FileNotFoundError(f"its companion {meta_path.name} is missing")
        bad = meta_path
        meta = json.loads(meta_path.read_text())
        bad = obj_path
        if not obj_path.is_file():
            raise FileNotFoundError(f"missing; its companion {meta_path.name} is there")
        digest = meta.get("obj_sha256")  # entries from before the checksum: the load test only
        if digest is not None and file_sha256(obj_path) != digest:
            raise ValueError("sha256 differs from the one recorded in its JSON")
        key = (str(obj_path), digest or file_sha256(obj_path))
        hulls = _PARSED_HULLS.get(key)
        if hulls is None:
            hulls = tuple(_read_hulls_obj(obj_path))
            for h in hulls:
                h.setflags(write=False)  # shared by every later read of the same file
            _PARSED_HULLS[key] = hulls
        if len(hulls) != int(meta["hulls"]):
            raise ValueError(f"{len(hulls)} hulls, its JSON records {meta['hulls']}")
        bad = meta_path
        return _decomposition_from_meta(hulls, meta, obj_path)
    except (OSError, json.JSONDecodeError, KeyError, IndexError, ValueError, TypeError) as exc:
        warn_damaged(bad, f"{type(exc).__name__}: {exc}", "recomputing the decomposition")
        return None


def _decomposition_from_meta(
    hulls: tuple[np.ndarray, ...], meta: dict, obj_path: Path
) -> ConvexDecomposition:
    """`ConvexDecomposition` from the hulls and the JSON record of a cache entry; ValueError
    when a mass property is not finite (or not positive) or has the wrong shape."""
    com = np.asarray(meta["com_mesh"], float)
    inertia = np.asarray(meta["inertia_diag_kg_m2"], float)
    mass, volume = float(meta["mass_kg"]), float(meta["volume_m3"])
    if com.shape != (3,) or inertia.shape != (3,):
        raise ValueError(f"com_mesh {com.shape} / inertia_diag_kg_m2 {inertia.shape}, not (3,)")
    if not (np.isfinite([mass, volume, *com, *inertia]).all() and mass > 0 and volume > 0):
        raise ValueError("mass properties not finite and positive")
    return ConvexDecomposition(
        hulls,
        mass,
        volume,
        com,
        inertia,
        float(meta["seconds"]),
        obj_path,
        float(meta.get("cpu_seconds", float("nan"))),
        float((meta.get("fidelity") or {}).get("outside_share", float("nan"))),
    )


def _decimated(mesh, max_faces: int, name: str):
    """`mesh` quadric-decimated to `max_faces` faces when it has more (the mesh itself when
    not, or when decimation is unavailable: a warning naming the file `name` then)."""
    if len(mesh.faces) <= max_faces:
        return mesh
    try:
        return mesh.simplify_quadric_decimation(face_count=max_faces)
    except Exception as exc:  # noqa: BLE001 - needs fast-simplification; fall back
        log.warning(
            "could not decimate %s (%s); decomposing all %d faces (slow)",
            name,
            exc,
            len(mesh.faces),
        )
        return mesh


def hull_fidelity(points: np.ndarray, hulls: list, gap_m: float) -> tuple[float, float]:
    """(share of the (N, 3) surface points more than ``gap_m`` outside every hull, the
    largest such distance, metres): a point's distance outside a hull read as its largest
    face-plane distance (exact inside, a lower bound outside, so a share is never
    overstated)."""
    points = np.asarray(points, float)
    if not hulls or len(points) == 0:
        return (1.0 if len(points) else 0.0), float("inf")
    out = np.full(len(points), np.inf)
    for h in hulls:
        n = np.asarray(h.face_normals, float)
        offset = np.einsum("ij,ij->i", n, np.asarray(h.triangles, float)[:, 0])
        out = np.minimum(out, (points @ n.T - offset).max(1))
    return float(np.mean(out > gap_m)), float(max(out.max(), 0.0))


def _faithful_hulls(mesh, config: DecompositionConfig, name: str) -> tuple[list, object, dict]:
    """CoACD's hulls of `mesh` decimated to ``max_faces``, then to each of ``more_faces``, then
    the mesh itself, stopping at the first whose hulls leave at most ``max_outside_share`` of
    the surface ``outside_gap_m`` outside (decimation can cut thin walls and rims away: the
    cup lost its top 3.3 cm at 2,000 faces, docs/grasps.md); none passing, the most faithful.
    Returns (hulls, the mesh they were computed on, the fidelity record)."""
    import trimesh

    points = trimesh.sample.sample_surface(mesh, config.fidelity_samples, seed=0)[0]
    n = len(mesh.faces)
    sizes = sorted({min(int(f), n) for f in (config.max_faces, *config.more_faces, n)})
    rungs, best = [], None
    for size in sizes:
        work = _decimated(mesh, size, name)
        t = time.perf_counter()
        hulls = _solid_hulls(work, mesh, config)
        share, worst = hull_fidelity(points, hulls, config.outside_gap_m)
        rungs.append(
            dict(
                faces=len(work.faces),
                hulls=len(hulls),
                outside_share=share,
                max_outside_m=worst,
                seconds=time.perf_counter() - t,
            )
        )
        if hulls and (best is None or share < best[2]["outside_share"]):
            best = (hulls, work, rungs[-1])
        if hulls and share <= config.max_outside_share:
            break
    if best is None:
        return [], mesh, dict(outside_share=1.0, rungs=rungs)
    hulls, work, rung = best
    if rung["outside_share"] > config.max_outside_share:
        log.warning(
            "convex decomposition of %s: %.1f %% of its surface lies more than %.0f mm "
            "outside the best hulls found (%d faces); its physics shape is coarse",
            name,
            100 * rung["outside_share"],
            1000 * config.outside_gap_m,
            rung["faces"],
        )
    fidelity = dict(
        outside_share=rung["outside_share"],
        max_outside_m=rung["max_outside_m"],
        faces=rung["faces"],
        rungs=rungs,
    )
    return hulls, work, fidelity


def _solid_hulls(work, mesh, config: DecompositionConfig) -> list:
    """CoACD's convex parts of `work` (the mesh or its decimated copy, mesh frame, metres),
    refitted to the real `mesh` when `work` is a decimation of a watertight one, as trimesh
    hulls with positive volume (slivers and flat parts dropped)."""
    import coacd
    import trimesh

    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(work.vertices), np.asarray(work.faces)),
        threshold=config.threshold,
        max_convex_hull=config.max_convex_hull,
        preprocess_mode=config.preprocess_mode,
        resolution=config.resolution,
        mcts_iterations=config.mcts_iterations,
        mcts_max_depth=config.mcts_max_depth,
        mcts_nodes=config.mcts_nodes,
        seed=0,
    )
    if work is not mesh and mesh.is_watertight:
        parts = [(_refit_to(v, mesh, config.refit_tolerance_m), None) for v, _ in parts]
    hulls = []
    for v, _ in parts:
        # CoACD can return slivers (< 4 distinct points, or flat): drop them
        if len(np.unique(np.round(np.asarray(v), 7), axis=0)) < 4:
            continue
        try:
            hull = trimesh.PointCloud(np.asarray(v)).convex_hull
        except Exception:  # noqa: BLE001 - qhull errors on degenerate input
            continue
        if hull.volume > 1e-9:
            hulls.append(hull)
    return hulls


def _mass_properties(
    mesh, hulls: list, config: DecompositionConfig
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(mass kg, volume m^3, centre of mass (3,) mesh frame, principal moments (3,) kg m^2
    about it in mesh axes). Volume and centre are the mesh's own when it is watertight, else
    the hulls'; mass = volume x density, clamped; inertia that of the mesh's bounding box."""
    hull_volume = float(sum(h.volume for h in hulls))
    if mesh.is_watertight and mesh.volume > 0:
        volume, com = float(mesh.volume), np.asarray(mesh.center_mass)
    else:
        volume = hull_volume
        com = sum(h.volume * h.center_mass for h in hulls) / max(hull_volume, 1e-12)
    mass = float(np.clip(volume * config.density_kg_m3, config.min_mass_kg, config.max_mass_kg))
    # Inertia of the hull union at the chosen mass (diagonal in mesh axes; good enough for
    # a body that only rests and is grasped).
    ext = mesh.extents
    inertia = (
        mass
        / 12.0
        * np.array(
            [ext[1] ** 2 + ext[2] ** 2, ext[0] ** 2 + ext[2] ** 2, ext[0] ** 2 + ext[1] ** 2]
        )
    )
    return mass, volume, com, inertia


def _write_cache(
    deco: ConvexDecomposition,
    hulls: list,
    meta_path: Path,
    mesh_path: Path,
    faces_in: int,
    faces_decomposed: int,
    config: DecompositionConfig,
    fidelity: dict | None = None,
) -> None:
    """Write the cache entry of `deco`, each file atomically: its trimesh `hulls` as one OBJ
    (``deco.cache_path``, one ``o`` group per hull), then the OBJ's sha256, the mass
    properties, timings and settings as JSON at `meta_path`."""
    digest = _write_hulls_obj(
        deco.cache_path,
        [np.asarray(h.vertices) for h in hulls],
        [np.asarray(h.faces) for h in hulls],
    )
    meta = {
        "mesh": str(mesh_path),
        "hulls": len(hulls),
        "obj_sha256": digest,
        "mass_kg": deco.mass_kg,
        "volume_m3": deco.volume_m3,
        "com_mesh": deco.com_mesh.tolist(),
        "inertia_diag_kg_m2": deco.inertia_diag_kg_m2.tolist(),
        "seconds": deco.seconds,
        "cpu_seconds": deco.cpu_seconds,
        "faces_in": faces_in,
        "faces_decomposed": faces_decomposed,
        "fidelity": fidelity,
        "config": asdict(config),
    }
    write_text_atomic(meta_path, json.dumps(meta, indent=1))  # after the OBJ: the entry's seal


@dataclass(frozen=True)
class LoadedObject:
    """An object body in a PyBullet client. ``T_link_mesh`` maps mesh-file coordinates into
    the body's base link frame."""

    body: int
    asset: assets.ObjectAsset
    T_link_mesh: np.ndarray
    mass_kg: float

    def T_world_obj(self, client: int) -> np.ndarray:
        """Pose of the mesh file's frame in the world (4x4)."""
        return get_T_world_base(self.body, client) @ self.T_link_mesh


OBJECT_RGBA = (0.85, 0.45, 0.15, 1.0)
# Contact parameters of every object: rolling/spinning resistance lets round objects (a
# lying bulb, a flute) come to rest instead of rolling on for seconds.
OBJECT_FRICTION = {"lateralFriction": 0.8, "rollingFriction": 1e-3, "spinningFriction": 1e-3}


def load_object(
    asset: assets.ObjectAsset, client: int, config: DecompositionConfig = _DEFAULT_DECOMPOSITION
) -> LoadedObject:
    """Create the object body at the origin (mesh frame = link frame for ContactDB)."""
    if asset.source == "ycb":
        body = load_urdf(asset.urdf_path, client, useFixedBase=False)
        T_link_mesh = np.asarray(asset.T_link_mesh, float)
        mass = float(pb.getDynamicsInfo(body, -1, physicsClientId=client)[0])
        recorded.changeDynamics(body, -1, physicsClientId=client, **OBJECT_FRICTION)
        return LoadedObject(body, asset, T_link_mesh, mass)
    deco = convex_decomposition(asset.mesh_path, config)
    try:
        # An OBJ with several groups becomes a compound of one convex hull per group.
        collision = pb.createCollisionShape(
            pb.GEOM_MESH, fileName=str(deco.cache_path), physicsClientId=client
        )
        visual = pb.createVisualShape(
            pb.GEOM_MESH,
            fileName=str(asset.mesh_path),
            rgbaColor=OBJECT_RGBA,
            physicsClientId=client,
        )
    except pb.error as exc:
        raise AssetError(f"unreadable mesh {asset.mesh_path} ({exc}); re-download it") from exc
    if visual < 0 or collision < 0:
        raise AssetError(f"unreadable mesh {asset.mesh_path}: PyBullet could not load it")
    body = pb.createMultiBody(
        baseMass=deco.mass_kg,
        baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual,
        basePosition=[0, 0, 0],
        baseInertialFramePosition=deco.com_mesh.tolist(),
        physicsClientId=client,
    )
    recorded.changeDynamics(
        body,
        -1,
        localInertiaDiagonal=deco.inertia_diag_kg_m2.tolist(),
        physicsClientId=client,
        **OBJECT_FRICTION,
    )
    return LoadedObject(body, asset, np.eye(4), deco.mass_kg)
