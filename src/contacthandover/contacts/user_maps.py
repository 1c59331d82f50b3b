"""A user's own contact maps of their mesh (``--object PATH --contact-data DIR``).

The maps are named after the mesh file's stem, in the ContactDB formats
(`contacts.data`: ``full<P>_use/<stem>.ply`` per-vertex raw values, or
``full<P>_use_<stem>_solid.npy`` voxel rows, or a ``manifest.json`` listing object
``<stem>``), their points in the mesh file's own frame and units (``--object-scale`` applies
to them too); they are processed as ContactDB's (sigmoid, 0.4 threshold) onto the mesh's
64^3 surface voxels and labelled ``contact_source: user``. A map whose points do not lie on
the mesh (other units, another frame) is refused with one line, as is a folder without a map
of the mesh.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError

USER_MAPS_VERSION = "user-maps-v1"  # part of the cache key of a user's own maps
SOURCE_USER = "user"


def _user_map_files(stem: str, root: Path) -> tuple[dict[int, Path], dict[int, dict], dict]:
    """(participant -> file, participant -> provenance, participant -> colour map) of the
    maps named ``stem`` in ``root``: a manifest folder listing object ``stem``, or a folder
    of ``full<P>_use/<stem>.ply`` / ``full<P>_use_<stem>_solid.npy`` files."""
    import contacthandover.contacts.data as data

    if data.is_manifest_folder(root):
        entry = data.manifest_entry(root, stem, "the mesh file's name; ")
        key = -1 if entry.participant is None else entry.participant
        return (
            {key: entry.path},
            {key: entry.provenance()},
            {key: data.MANIFEST_FORMATS[entry.format]},
        )
    files: dict[int, Path] = {}
    ply = re.compile(r"^full(\d+)_use$")
    npy = re.compile(rf"^full(\d+)_use_{re.escape(stem)}_solid\.npy$")
    for path in sorted(root.rglob("*")):
        m_ply = ply.match(path.parent.name) if path.suffix.lower() == ".ply" else None
        if m_ply and path.stem.lower() == stem:
            files[int(m_ply.group(1))] = path
        elif (m := npy.match(path.name.lower())) and int(m.group(1)) not in files:
            files[int(m.group(1))] = path
    if not files:
        raise InputError(
            f"--contact-data {root}: no map of '{stem}' (the mesh file's name): expected "
            f"full<N>_use/{stem}.ply or full<N>_use_{stem}_solid.npy"
        )
    prov = {p: {"file": str(f), "participant": None if p < 0 else p} for p, f in files.items()}
    return files, prov, dict.fromkeys(files)


def _user_map_labels(path: Path, colour_map, scale: float, mesh, vox) -> np.ndarray:
    """(R, R, R) uint8 labels on ``vox`` of one map file (ContactDB's PLY or NPY format and
    processing), its points in the mesh file's frame and units times ``scale``; `InputError`
    (one line) when the file is unreadable or its points do not lie on the mesh."""
    from scipy.spatial import cKDTree

    import contacthandover.contacts.data as data
    from contacthandover.contacts.voxelize import surface_samples

    pitch = vox.frame.voxel_size_m
    radius = pitch
    tree = cKDTree(surface_samples(mesh, 0.5 * pitch))

    def check_fit(points_m: np.ndarray) -> None:  # before any sampling: a map in other units
        distance = float(np.median(tree.query(points_m)[0]))
        if distance > 1.5 * radius:
            raise InputError(
                f"{path.name}: the map's points lie {1000 * distance:.1f} mm from the mesh "
                "(median); give them in the mesh file's own frame and units"
            )

    if path.suffix.lower() == ".ply":
        vmap = data.read_contact_ply(path, colour_map)
        check_fit(vmap.vertices * scale)
        points, values = vmap.vertices, vmap.values
        if vmap.kind == "raw":
            extra, extra_values = data._face_samples(vmap, 0.5 * pitch / scale)
            points, values = np.concatenate([points, extra]), np.concatenate([values, extra_values])
            values = data.contactdb_sigmoid(values)
    else:
        rows = data.read_contact_npy(path)
        observed = rows.values > 0
        if not observed.any():
            raise InputError(f"{path.name}: no observed contact value (column c is all zero)")
        radius = max(pitch, abs(rows.pitch_m()) * scale)
        check_fit(rows.points[observed] * scale)
        points, values = rows.points[observed], data.contactdb_sigmoid(rows.values)[observed]
    points = np.asarray(points, float) * scale
    voxel_values = data.transfer_to_voxels(vox, points, values, radius_m=radius)
    return data._checked_grid(vox, data.labels_from_processed(voxel_values), path.name)


def load_user_maps(name: str, contact_data: Path | str, cache_dir: Path):
    """The `contacts.maps.ContactMaps` (``contact_source`` "user") of a registered mesh
    ``mesh:<key>`` from the user's maps in ``contact_data`` (module docstring), cached under
    ``<cache_dir>/contact_maps`` by the mesh's and the files' bytes; `InputError` (one line)
    for a folder without a map of the mesh, an unreadable file or one off the mesh."""
    import trimesh

    from contacthandover import user_mesh
    from contacthandover.contacts import data
    from contacthandover.contacts.maps import (
        MAPS_KEYS,
        VOXELIZER_VERSION,
        ContactMaps,
        _maps_from_arrays,
        resolve_contact_data,
    )
    from contacthandover.contacts.voxelize import voxelize_mesh
    from contacthandover.storage import load_npz_checked

    entry = user_mesh.resolve(name, cache_dir)
    root = resolve_contact_data(contact_data)
    if not root.is_dir():
        raise InputError(f"--contact-data {contact_data}: no such folder")
    stem = entry.source_path.stem.lower()
    files, provenance, colour_maps = _user_map_files(stem, root)
    h = hashlib.sha256(f"{USER_MAPS_VERSION}|{data.READER_VERSION}|{VOXELIZER_VERSION}".encode())
    h.update(entry.mesh_path.read_bytes())
    for p in sorted(files):
        h.update(f"|{p}|{colour_maps[p]}|{user_mesh._sha256(files[p])}".encode())
    key = name[len(user_mesh.PREFIX) :]
    cache = Path(cache_dir) / "contact_maps" / f"{key}-user-{h.hexdigest()[:16]}.npz"
    cached = load_npz_checked(cache, MAPS_KEYS, _maps_from_arrays)
    if cached is not None:
        return cached
    mesh = trimesh.load(str(entry.mesh_path), force="mesh")
    vox = voxelize_mesh(mesh, name=name)
    participants = sorted(files)
    labels = [
        _user_map_labels(files[p], colour_maps[p], entry.scale, mesh, vox) for p in participants
    ]
    prov = [
        {"source": "user map", "sha256": user_mesh._sha256(files[p]), **provenance[p]}
        for p in participants
    ]
    maps = ContactMaps(
        name,
        np.stack(labels),
        np.asarray(participants, np.int64),
        vox.frame,
        vox.solid,
        vox.surface,
        SOURCE_USER,
        json.dumps(prov),
    )
    maps.save_npz(cache)
    return maps
