"""The handover state of an episode folder as a GLB scene (trimesh), for the report's 3D view.

Built from the folder's files only (``scene.json``, ``result_<method>.json``,
``cluster.npz``) plus the object's mesh file and the Fetch gripper's box geometry: the
object mesh at ``T_world_obj_at_handover``, the gripper's palm and finger boxes at the
handover ``T_world_gripper`` (opened to the executed grasp's finger opening), the contact
points carried to the handover pose (the ground-truth majority map when the object has maps,
the predicted cluster always; contacts inside the gripper's closing volume drawn apart), the
receiver (eye, shoulder, arm, torso), the handover point, the table and the robot base.

The GLB is glTF's Y-up: world (Z-up, metres) is rotated by `T_YUP_ZUP` before export. Each
node is named after its layer (`LAYERS`), which the viewer lists as toggles.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError
from contacthandover.transforms import apply

log = logging.getLogger(__name__)

# world (x, y, z up) -> glTF (x, y up, z): y_gltf = z_world, z_gltf = -y_world
T_YUP_ZUP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])

# layer name -> (RGBA 0-255, legend text)
LAYERS: dict[str, tuple[tuple[int, int, int, int], str]] = {
    "object": ((200, 190, 175, 255), "object at its realised handover pose"),
    "gripper": ((70, 75, 85, 255), "Fetch gripper (palm and finger boxes)"),
    "contacts_ground_truth": ((255, 120, 0, 255), "ground-truth contacts (majority of maps)"),
    "contacts_predicted": ((190, 40, 220, 255), "predicted contact cluster"),
    "contacts_in_gripper": ((40, 90, 230, 255), "contacts inside the gripper"),
    "receiver": ((120, 150, 190, 255), "receiver: torso, head and right arm at rest"),
    "eye": ((250, 210, 30, 255), "receiver's eyes"),
    "shoulder": ((230, 90, 60, 255), "receiver's right shoulder"),
    "handover_point": ((30, 170, 90, 255), "computed handover point"),
    "table": ((150, 115, 80, 255), "table"),
    "robot_base": ((160, 160, 165, 255), "robot base"),
}
MAX_OBJECT_FACES = 30000


@dataclass(frozen=True)
class SceneExport:
    """Where the GLB went and what it holds: ``layers`` (name -> point or face count)."""

    path: Path
    layers: dict[str, int]
    method: str


def _load_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable {path}: {exc}; rerun the episode") from exc


def result_path(episode_dir: Path, method: str) -> Path:
    """``result_<method>.json``, else ``result.json`` when it is that method's."""
    episode_dir = Path(episode_dir)
    p = episode_dir / f"result_{method}.json"
    if p.is_file():
        return p
    single = episode_dir / "result.json"
    if single.is_file() and _load_json(single).get("method") == method:
        return single
    raise InputError(f"{episode_dir}: no result of method '{method}' (result_{method}.json)")


def _material_mesh(mesh, rgba):
    import trimesh

    mesh = mesh.copy()
    mat = trimesh.visual.material.PBRMaterial(
        baseColorFactor=list(rgba), metallicFactor=0.0, roughnessFactor=0.8, doubleSided=True
    )
    mesh.visual = trimesh.visual.TextureVisuals(material=mat)
    return mesh


def _points(points_world: np.ndarray, rgba):
    import trimesh

    pts = np.asarray(points_world, float).reshape(-1, 3)
    return trimesh.PointCloud(pts, colors=np.tile(np.asarray(rgba, np.uint8), (len(pts), 1)))


def _segment(a: np.ndarray, b: np.ndarray, radius_m: float):
    import trimesh

    return trimesh.creation.cylinder(radius=radius_m, segment=np.array([a, b]), sections=12)


def _object_mesh(object_name: str):
    import trimesh

    from contacthandover.assets import resolve_object

    asset = resolve_object(object_name)
    mesh = trimesh.load(asset.mesh_path, force="mesh", process=False)
    if len(mesh.faces) > MAX_OBJECT_FACES:
        try:
            mesh = mesh.simplify_quadric_decimation(face_count=MAX_OBJECT_FACES)
        except Exception as exc:  # noqa: BLE001 - the full mesh still works, only larger
            log.warning("mesh of %s not simplified (%s)", object_name, exc)
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


def _finger_opening_m(result: dict) -> float:
    for attempt in reversed((result.get("grasp") or {}).get("attempts") or []):
        if attempt.get("outcome") == "success" and attempt.get("finger_opening_m") is not None:
            return float(attempt["finger_opening_m"])
    return 0.0


def _ground_truth_majority_obj(object_name: str, contact_data: Path | None) -> np.ndarray | None:
    """(K, 3) object-frame contact points marked by at least half of the participant maps,
    or None for objects without maps."""
    if object_name.startswith(("ycb:", "mesh:")):  # no participant maps
        return None
    from contacthandover.contacts.maps import load_object_maps
    from contacthandover.metrics.majority import ground_truth_frequency_world

    maps = load_object_maps(object_name, contact_data=contact_data)
    pts, freq = ground_truth_frequency_world(maps, np.eye(4))
    return pts[freq >= 0.5]


def _colour(layer: str) -> tuple[int, int, int, int]:
    return LAYERS[layer][0]


def _object_layer(result: dict, T_world_obj: np.ndarray) -> dict:
    """``object``: the object's mesh at its handover pose."""
    obj = _object_mesh(result["object"])
    obj.apply_transform(T_world_obj)
    return {"object": _material_mesh(obj, _colour("object"))}


def _gripper_layer(
    T_world_gripper: np.ndarray, width_m: float, robot: str | None = None
) -> tuple[dict, list]:
    """(``gripper``: the palm and finger boxes opened to ``width_m``, the world boxes of the
    gripper's closing volume)."""
    import trimesh

    from contacthandover.robot.gripper import (
        pose_closing_volumes,
        pose_gripper_boxes,
        robot_gripper_geometry,
    )

    geometry = robot_gripper_geometry(robot)  # the record's robot (None: the Fetch)
    boxes = pose_gripper_boxes(T_world_gripper[None], [width_m], geometry)
    gripper = trimesh.util.concatenate(
        [trimesh.creation.box(extents=2 * h, transform=T) for T, h in boxes.world_boxes(0)]
    )
    closing = pose_closing_volumes(T_world_gripper[None], [width_m], geometry).world_boxes(0)
    return {"gripper": _material_mesh(gripper, _colour("gripper"))}, closing


def _contact_layers(
    episode_dir: Path,
    result: dict,
    T_world_obj: np.ndarray,
    T_world_obj_rest: np.ndarray,
    closing: list,
    contact_data: Path | None,
) -> dict:
    """``contacts_ground_truth`` (the majority map, objects with maps) and
    ``contacts_predicted`` (``cluster.npz``, taken from the rest pose) carried to the
    handover pose, less the points inside the closing volume: ``contacts_in_gripper``."""
    from contacthandover.robot.boxes import inside_any_box

    parts: dict = {}
    in_gripper = []
    gt_obj = _ground_truth_majority_obj(result["object"], contact_data)
    if gt_obj is not None and len(gt_obj):
        pts = apply(T_world_obj, gt_obj)
        inside = inside_any_box(pts, closing)
        parts["contacts_ground_truth"] = _points(pts[~inside], _colour("contacts_ground_truth"))
        in_gripper.append(pts[inside])
    cluster_file = episode_dir / "cluster.npz"
    if cluster_file.is_file():
        with np.load(cluster_file) as data:
            rest = np.asarray(data["points_world"], float)
        if len(rest):
            pts_obj = (rest - T_world_obj_rest[:3, 3]) @ T_world_obj_rest[:3, :3]
            pts = apply(T_world_obj, pts_obj)
            inside = inside_any_box(pts, closing)
            parts["contacts_predicted"] = _points(pts[~inside], _colour("contacts_predicted"))
            in_gripper.append(pts[inside])
    if in_gripper and sum(len(p) for p in in_gripper):
        parts["contacts_in_gripper"] = _points(
            np.concatenate(in_gripper), _colour("contacts_in_gripper")
        )
    return parts


def _receiver_layers(human: dict) -> dict:
    """``eye``, ``shoulder`` and ``receiver`` (the right arm's segments, torso, legs and
    head) from ``scene.json``'s human record, where it has them."""
    import trimesh

    parts: dict = {}
    if "eye_world" in human:
        eye = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
        eye.apply_translation(human["eye_world"])
        parts["eye"] = _material_mesh(eye, _colour("eye"))
    if "shoulder_world" in human:
        sh = trimesh.creation.icosphere(subdivisions=2, radius=0.035)
        sh.apply_translation(human["shoulder_world"])
        parts["shoulder"] = _material_mesh(sh, _colour("shoulder"))
    body = []
    chain = [human.get(k) for k in ("shoulder_world", "elbow_world", "wrist_world", "hand_world")]
    chain = [np.asarray(p, float) for p in chain if p is not None]
    body += [_segment(a, b, 0.025) for a, b in zip(chain, chain[1:], strict=False)]
    if "T_world_base" in human and "shoulder_height_m" in human:
        base = np.asarray(human["T_world_base"], float)[:3, 3]
        waist = float(human.get("waist_height_m", 0.9))
        top = float(human["shoulder_height_m"])
        body.append(_segment(np.r_[base[:2], waist], np.r_[base[:2], top], 0.14))
        body.append(_segment(np.r_[base[:2], 0.0], np.r_[base[:2], waist], 0.1))
        if "eye_world" in human:
            head = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
            head.apply_translation(np.r_[base[:2], float(human["eye_world"][2]) + 0.02])
            body.append(head)
    if body:
        parts["receiver"] = _material_mesh(trimesh.util.concatenate(body), _colour("receiver"))
    return parts


def _surroundings_layers(handover: dict, scene_rec: dict, result: dict) -> dict:
    """``handover_point``, ``table`` and ``robot_base`` (at the handover), where recorded."""
    import trimesh

    parts: dict = {}
    if handover.get("position_world") is not None:
        hp = trimesh.creation.icosphere(subdivisions=1, radius=0.015)
        hp.apply_translation(handover["position_world"])
        parts["handover_point"] = _material_mesh(hp, _colour("handover_point"))
    table = scene_rec.get("table") or {}
    if "T_world_table" in table and "size_m" in table:
        T = np.asarray(table["T_world_table"], float).copy()
        T[2, 3] -= 0.015
        sx, sy = table["size_m"][:2]
        parts["table"] = _material_mesh(
            trimesh.creation.box(extents=[sx, sy, 0.03], transform=T), _colour("table")
        )
    if result.get("robot_T_world_base_at_handover") is not None:
        Tb = np.asarray(result["robot_T_world_base_at_handover"], float)
        base = trimesh.creation.cylinder(radius=0.28, height=0.36, sections=32)
        base.apply_translation([0, 0, 0.18])
        base.apply_transform(Tb)
        parts["robot_base"] = _material_mesh(base, _colour("robot_base"))
    return parts


def build_scene(episode_dir: Path, method: str, contact_data: Path | None = None):
    """(trimesh.Scene in world Z-up metres, {layer: count}) of one method's handover state,
    one node per layer (object, gripper, contacts, receiver, surroundings). Raises
    `InputError` when the episode never reached a handover pose."""
    import trimesh

    episode_dir = Path(episode_dir)
    result = _load_json(result_path(episode_dir, method))
    scene_rec = _load_json(episode_dir / "scene.json")
    T_world_obj = result.get("T_world_obj_at_handover")
    handover = result.get("handover") or {}
    if T_world_obj is None or handover.get("T_world_gripper") is None:
        raise InputError(
            f"{episode_dir} {method}: no handover state to show ({result.get('failure')})"
        )
    T_world_obj = np.asarray(T_world_obj, float)
    T_world_gripper = np.asarray(handover["T_world_gripper"], float)
    T_world_obj_rest = np.asarray(scene_rec["T_world_obj"], float)

    parts = _object_layer(result, T_world_obj)
    gripper, closing = _gripper_layer(
        T_world_gripper, _finger_opening_m(result), result.get("robot")
    )
    parts.update(gripper)
    parts.update(
        _contact_layers(episode_dir, result, T_world_obj, T_world_obj_rest, closing, contact_data)
    )
    parts.update(_receiver_layers(scene_rec.get("human") or {}))
    parts.update(_surroundings_layers(handover, scene_rec, result))

    scene = trimesh.Scene()
    counts: dict[str, int] = {}
    for name, geom in parts.items():
        scene.add_geometry(geom, node_name=name, geom_name=name)
        counts[name] = int(len(geom.faces) if hasattr(geom, "faces") else len(geom.vertices))
    return scene, counts


def export_glb(
    episode_dir: Path, method: str, path: Path, contact_data: Path | None = None
) -> SceneExport:
    """Write the handover state of ``method`` in ``episode_dir`` as a Y-up GLB at ``path``."""
    scene, counts = build_scene(episode_dir, method, contact_data)
    scene.apply_transform(T_YUP_ZUP)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(scene.export(file_type="glb"))
    return SceneExport(path, counts, method)
