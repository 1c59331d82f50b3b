"""Per-object contact-map datasets: build (synthetic or real), cache on disk, save, draw.

`load_object_maps` is the entry point used by training and evaluation; results are cached
under ``assets.cache_dir() / "contact_maps"`` keyed by the mesh file's hash, the generator
version, the grasp table and (for real data) the files used, so nothing is regenerated twice.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from contacthandover.contacts.voxelize import VoxelizedMesh, voxelize_mesh
from contacthandover.errors import InputError, UnknownObjectError
from contacthandover.storage import CACHE_READ_ERRORS, load_npz_checked, one_line, save_npz_atomic
from contacthandover.voxelgrid import GridFrame

log = logging.getLogger(__name__)

VOXELIZER_VERSION = "wn-v1"
SOURCE_SYNTHETIC = "synthetic"
SOURCE_CONTACTDB = "contactdb"


@dataclass(frozen=True)
class ContactMaps:
    """All `use` maps of one object on its 64^3 grid.

    labels: (P, R, R, R) uint8, 0 no contact / 1 contact / 2 ignore (off-surface, unobserved);
    participants: (P,) int ContactDB participant ids; frame: `GridFrame` whose
    ``T_frame_grid`` is ``T_obj_grid`` (mesh-file frame <- grid, metres); solid, surface:
    (R, R, R) bool; contact_source: "synthetic" or "contactdb"; provenance_json: a JSON list
    with one entry per map (real maps: file, sha256, participant or null, source, and the
    registration transform when one was needed; synthetic maps: the generator version), so
    ``maps.npz`` says where every map came from. Participant ids are -1 where not recorded.
    """

    object_name: str
    labels: np.ndarray
    participants: np.ndarray
    frame: GridFrame
    solid: np.ndarray
    surface: np.ndarray
    contact_source: str
    provenance_json: str = "[]"

    @property
    def provenance(self) -> list[dict]:
        """One dict per map (see the class doc)."""
        return json.loads(self.provenance_json)

    def ground_truth_record(self) -> dict:
        """What an episode result records about its ground truth: source, number of maps,
        a one-line description, and (real maps) each file's provenance."""
        prov = self.provenance
        record = {
            "source": self.contact_source,
            "maps": int(len(self.labels)),
            "text": describe_maps(self.contact_source, {int(len(self.labels))}),
        }
        if self.contact_source == SOURCE_SYNTHETIC:
            record["generator"] = prov[0]["source"] if prov else None
        else:
            record["provenance"] = prov
        return record

    @property
    def T_obj_grid(self) -> np.ndarray:
        return self.frame.T_frame_grid

    def contact_points_obj(self, index: int) -> np.ndarray:
        """(K, 3) contact voxel centres of map ``index``, metres, mesh frame."""
        return self.frame.indices_to_points(np.argwhere(self.labels[index] == 1))

    def save_npz(self, path: Path) -> Path:
        """Write ``maps.npz`` (labels, participants, T_obj_grid, voxel_size_m, contact_source,
        solid, surface, object_name)."""
        return save_npz_atomic(
            path,
            labels=self.labels,
            participants=self.participants,
            T_obj_grid=self.T_obj_grid,
            voxel_size_m=self.frame.voxel_size_m,
            contact_source=self.contact_source,
            solid=self.solid,
            surface=self.surface,
            object_name=self.object_name,
            provenance_json=self.provenance_json,
        )

    @staticmethod
    def load_npz(path: Path) -> ContactMaps:
        """The maps of a ``maps.npz`` (`save_npz`); `InputError` naming the file when it is
        unreadable, cut short, lacks a key or holds inconsistent arrays."""
        try:
            with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
                return _maps_from_arrays({k: z[k] for k in z.files})
        except CACHE_READ_ERRORS as exc:
            raise InputError(
                f"unreadable contact maps {path} ({type(exc).__name__}: {one_line(exc)[:200]})"
            ) from exc


MAPS_KEYS = (
    "labels",
    "participants",
    "T_obj_grid",
    "voxel_size_m",
    "contact_source",
    "solid",
    "surface",
    "object_name",
)


def _maps_from_arrays(z: dict[str, np.ndarray]) -> ContactMaps:
    """`ContactMaps` from the arrays of a ``maps.npz``; ValueError (KeyError for a missing
    key) when they do not fit together: labels (P, R, R, R) with values 0..2, solid and
    surface (R, R, R), participants (P,), a finite 4x4 pose and a positive voxel size."""
    labels, solid, surface = z["labels"], z["solid"], z["surface"]
    T = np.asarray(z["T_obj_grid"], float)
    voxel_size_m = float(z["voxel_size_m"])
    res = labels.shape[-1] if labels.ndim == 4 else -1
    if labels.ndim != 4 or labels.shape[1:] != (res,) * 3 or len(labels) == 0:
        raise ValueError(f"labels of shape {labels.shape}, not (P, R, R, R)")
    if solid.shape != labels.shape[1:] or surface.shape != labels.shape[1:]:
        raise ValueError(f"solid {solid.shape} / surface {surface.shape} vs labels {labels.shape}")
    if z["participants"].shape != (len(labels),):
        raise ValueError(f"participants {z['participants'].shape} for {len(labels)} maps")
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError("T_obj_grid is not a finite 4x4 matrix")
    if not (np.isfinite(voxel_size_m) and voxel_size_m > 0):
        raise ValueError(f"voxel_size_m {voxel_size_m}")
    if int(labels.max()) > 2:
        raise ValueError(f"label value {int(labels.max())} (0, 1, 2 allowed)")
    prov = str(z["provenance_json"]) if "provenance_json" in z else "[]"
    json.loads(prov)  # JSONDecodeError is a ValueError
    return ContactMaps(
        str(z["object_name"]),
        labels,
        z["participants"],
        GridFrame(T, voxel_size_m, res),
        solid.astype(bool),
        surface.astype(bool),
        str(z["contact_source"]),
        prov,
    )


def describe_maps(contact_source: str, maps_per_object: set[int]) -> str:
    """A phrase for tables and reports: "real ContactDB maps, one per object", "synthetic maps
    (one per ContactDB participant id)", ..."""
    if contact_source == SOURCE_CONTACTDB:
        if not maps_per_object:
            return "real ContactDB maps"
        if maps_per_object == {1}:
            return "real ContactDB maps, one per object"
        n = "-".join(str(v) for v in sorted({min(maps_per_object), max(maps_per_object)}))
        return f"real ContactDB maps, {n} per object"
    if contact_source == SOURCE_SYNTHETIC:
        return "synthetic maps (one per ContactDB participant id)"
    return str(contact_source)


def resolve_map_object(object_name: str, asset=None):
    """The `assets.ObjectAsset` of an object that has contact maps (``asset``: the caller's
    already-resolved one, e.g. the world's); `UnknownObjectError` when it has none."""
    from contacthandover import assets
    from contacthandover.contacts.synthetic import unavailable_objects

    missing = unavailable_objects()
    if object_name in missing:
        raise UnknownObjectError(
            f"object '{object_name}' has no contact maps: {missing[object_name]}"
        )
    return asset if asset is not None else assets.resolve_object(object_name)


def _read_mesh(object_name: str, mesh_path: Path) -> trimesh.Trimesh:
    mesh = trimesh.load(mesh_path, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"mesh of '{object_name}' ({mesh_path}) is empty")
    return mesh


def load_mesh(object_name: str, asset=None) -> tuple[trimesh.Trimesh, str, Path]:
    """The object's mesh (mesh-file frame), its asset source and file path."""
    asset = resolve_map_object(object_name, asset)
    return _read_mesh(object_name, asset.mesh_path), asset.source, asset.mesh_path


def use_participants(object_name: str) -> np.ndarray:
    """Valid `use` participant ids of an object from ``datapoints.json``."""
    from contacthandover import assets

    table = assets.load_datapoints().get("use", {})
    if object_name not in table:
        raise UnknownObjectError(
            f"'{object_name}' is not in datapoints.json (use); choose one "
            f"of {', '.join(sorted(table))}"
        )
    return np.asarray(sorted(int(p) for p in table[object_name]), dtype=np.int64)


def _cache_key(
    object_name: str, mesh_path: Path, files: dict[int, Path] | None, extra: str = ""
) -> str:
    from contacthandover.contacts.data import READER_VERSION
    from contacthandover.contacts.synthetic import GENERATOR_VERSION, grasps_yaml_text

    h = hashlib.sha256()
    h.update(mesh_path.read_bytes())
    h.update(f"{VOXELIZER_VERSION}|{object_name}".encode())
    if files is None:
        h.update(GENERATOR_VERSION.encode())
        h.update(grasps_yaml_text().encode())
        h.update(",".join(map(str, use_participants(object_name))).encode())
    else:
        h.update(READER_VERSION.encode())
        h.update(extra.encode())
        for p, f in sorted(files.items()):
            st = f.stat()
            h.update(f"{p}|{f.resolve()}|{st.st_size}|{st.st_mtime_ns}".encode())
    return h.hexdigest()[:20]


def build_synthetic(object_name: str, vox: VoxelizedMesh) -> ContactMaps:
    """Synthetic maps for every `use` participant of the object (no cache)."""
    from contacthandover.contacts.data import surface_labels_to_grid, values_to_labels
    from contacthandover.contacts.synthetic import GENERATOR_VERSION, synthetic_values

    participants = use_participants(object_name)
    _, values = synthetic_values(vox, object_name, participants)
    labels = np.stack([surface_labels_to_grid(vox, values_to_labels(v)) for v in values])
    prov = [
        {"file": None, "sha256": None, "participant": int(p), "source": GENERATOR_VERSION}
        for p in participants
    ]
    return ContactMaps(
        object_name,
        labels,
        participants,
        vox.frame,
        vox.solid,
        vox.surface,
        SOURCE_SYNTHETIC,
        json.dumps(prov),
    )


def build_real(
    object_name: str,
    files: dict[int, Path],
    mesh: trimesh.Trimesh,
    source: str,
    vox: VoxelizedMesh,
    provenance: dict[int, dict] | None = None,
) -> ContactMaps:
    """Maps from real ContactDB files (participant -> path, -1 = not recorded) on the object's
    grid; ``provenance`` (participant -> dict) is recorded with each map, plus the
    registration transform when the map needed one."""
    from contacthandover.assets import file_sha256
    from contacthandover.contacts.data import MANIFEST_FORMATS, read_real_map

    participants = np.asarray(sorted(files), dtype=np.int64)
    labels, prov = [], []
    for p in participants:
        path = files[int(p)]
        entry = dict((provenance or {}).get(int(p)) or {})
        colour_map = MANIFEST_FORMATS.get(entry.get("format", "ply_raw_thermal"))
        real = read_real_map(path, object_name, mesh, source, vox, colour_map)
        labels.append(real.labels)
        entry.setdefault("file", str(path))
        entry.setdefault("sha256", file_sha256(path))
        entry.setdefault("participant", None if p < 0 else int(p))
        entry.setdefault("source", "ContactDB files (participant folder layout)")
        entry["frame"] = real.frame_note
        entry["T_mesh_file"] = None if real.T_mesh_file is None else real.T_mesh_file.tolist()
        entry["fit_residual_m"] = real.residual_m
        prov.append(entry)
    return ContactMaps(
        object_name,
        np.stack(labels),
        participants,
        vox.frame,
        vox.solid,
        vox.surface,
        SOURCE_CONTACTDB,
        json.dumps(prov),
    )


def real_files(
    object_name: str, contact_data: Path
) -> tuple[dict[int, Path], dict[int, dict] | None]:
    """The real map files of an object in ``contact_data`` (participant -> path) and, for a
    manifest folder, their provenance (sha256 checked); `InputError` when it has none."""
    import contacthandover.contacts.data as data

    contact_data = resolve_contact_data(contact_data)
    if data.is_manifest_folder(contact_data):
        entry = data.manifest_entry(contact_data, object_name)
        key = -1 if entry.participant is None else entry.participant
        return {key: entry.path}, {key: entry.provenance()}
    found = data.scan_contact_data(contact_data)
    if object_name not in found:
        raise InputError(
            f"--contact-data {contact_data}: no map of '{object_name}' (found "
            f"{', '.join(sorted(found))})"
        )
    return found[object_name], None


REAL_CONTACT_DATA = "real"


def resolve_contact_data(contact_data: Path | str) -> Path:
    """``"real"`` -> the shared real ContactDB maps (``contact_real/contactdb`` beside the
    assets, found by the asset locator); any other value is a folder path."""
    from contacthandover import assets

    if str(contact_data) == REAL_CONTACT_DATA:
        return assets.real_contact_dir()
    return Path(contact_data)


def real_map_objects(contact_data: Path | str = REAL_CONTACT_DATA) -> tuple[str, ...]:
    """Objects that have a real map in ``contact_data`` (manifest or ContactDB layout)."""
    import contacthandover.contacts.data as data

    root = resolve_contact_data(contact_data)
    if data.is_manifest_folder(root):
        return tuple(sorted(data.read_manifest(root)))
    return tuple(sorted(data.scan_contact_data(root)))


def load_object_maps(
    object_name: str, contact_data: Path | str | None = None, cache: bool = True, asset=None
) -> ContactMaps:
    """The `use` contact maps of an object: real ones from ``contact_data`` (a manifest folder,
    a ContactDB folder, or ``"real"``) when given, synthetic ones otherwise; cached on disk
    (see module doc). ``asset``: the object's `assets.ObjectAsset` when the caller has
    resolved it already; the mesh is read only when the maps are built."""
    from contacthandover import assets
    from contacthandover.assets import _normalise

    object_name = _normalise(object_name)
    asset = resolve_map_object(object_name, asset)
    mesh_path = asset.mesh_path
    files, provenance = (None, None)
    if contact_data is not None:
        files, provenance = real_files(object_name, contact_data)
    key = _cache_key(object_name, mesh_path, files, json.dumps(provenance, sort_keys=True))
    path = assets.cache_dir() / "contact_maps" / f"{object_name}-{key}.npz"
    if cache:
        # a cut or garbled file (a crash, a full disk) is rebuilt and overwritten, one warning
        cached = load_npz_checked(path, MAPS_KEYS, _maps_from_arrays)
        if cached is not None:
            return cached
    mesh = _read_mesh(object_name, mesh_path)
    vox = voxelize_mesh(mesh, name=object_name)
    if files is None:
        maps = build_synthetic(object_name, vox)
    else:
        maps = build_real(object_name, files, mesh, asset.source, vox, provenance)
    if cache:
        maps.save_npz(path)
    return maps


# ---------------------------------------------------------------------------------------
# Pictures


def draw_sheet(maps: ContactMaps, path: Path, n_single: int = 4) -> Path:
    """PNG: the object as a shaded surface (`contacts.render`) coloured by the contact
    frequency across the maps, by the object's real ContactDB map when the shared real maps
    have one (and these maps are synthetic), and by ``n_single`` single maps (contact dark
    red, no contact grey, unobserved pale blue), each from two views."""
    from contacthandover.contacts.render import panel_grid

    mesh, _, _ = load_mesh(maps.object_name)
    ijk = np.argwhere(maps.surface)
    pts = maps.frame.indices_to_points(ijk)
    lab = maps.labels[:, ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    observed = (lab != 2).sum(axis=0)
    freq = np.where(observed > 0, (lab == 1).sum(axis=0) / np.maximum(observed, 1), np.nan)
    reach = 1.5 * maps.frame.voxel_size_m
    text = describe_maps(maps.contact_source, {len(maps.labels)}).split(" (")[0]
    panels = [(f"contact frequency, {len(lab)} {text}", pts, freq, reach)]
    if maps.contact_source == SOURCE_SYNTHETIC:
        try:
            if maps.object_name in real_map_objects():
                real = load_object_maps(maps.object_name, REAL_CONTACT_DATA)
                rl = real.labels[0, ijk[:, 0], ijk[:, 1], ijk[:, 2]]
                panels.append(
                    ("real ContactDB map (one person)", pts, np.where(rl == 2, np.nan, rl), reach)
                )
        except (InputError, UnknownObjectError, OSError) as exc:
            log.info("no real map drawn for %s: %s", maps.object_name, exc)
        except Exception as exc:  # noqa: BLE001 - a missing shared folder must not stop a sheet
            log.info("no real map drawn for %s: %s", maps.object_name, exc)
    picks = np.linspace(0, len(lab) - 1, min(n_single, len(lab))).astype(int)
    for m in picks:
        share = (lab[m] == 1).sum() / max((lab[m] != 2).sum(), 1)
        who = maps.participants[m]
        label = f"participant {who}" if who >= 0 else "one map"
        panels.append(
            (
                f"{label}: {100 * share:.0f}% contact",
                pts,
                np.where(lab[m] == 2, np.nan, lab[m]),
                reach,
            )
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    panel_grid(
        mesh,
        panels,
        path,
        f"{maps.object_name}: {len(lab)} maps, source {maps.contact_source} (mesh frame)",
    )
    return path
