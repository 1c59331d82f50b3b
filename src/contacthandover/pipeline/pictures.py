"""Episode pictures: predicted vs ground-truth contacts, and the contacts as the receiver
sees them at handover (visible / hidden / inside the gripper)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contacthandover.delivery.orientation import to_object_frame
from contacthandover.metrics.majority import ground_truth_frequency_world
from contacthandover.transforms import apply

VISIBLE_RGB = (40, 200, 60)
HIDDEN_RGB = (220, 40, 40)
IN_GRIPPER_RGB = (40, 90, 230)


def _point_spacing(points: np.ndarray) -> float:
    """Median distance from a point to its nearest neighbour (metres)."""
    from scipy.spatial import cKDTree

    if len(points) < 2:
        return 0.005
    sample = points[:: max(1, len(points) // 3000)]
    d, _ = cKDTree(points).query(sample, k=2)
    return float(np.median(d[:, 1]))


def _object_mesh(object_name: str):
    import trimesh

    from contacthandover import assets

    return trimesh.load(assets.resolve_object(object_name).mesh_path, force="mesh")


def _real_map(object_name: str):
    """The shared real map of the object (`--contact-data real`), or None."""
    from contacthandover.contacts.maps import load_object_maps, real_map_objects
    from contacthandover.errors import ContactHandoverError

    try:
        if object_name not in real_map_objects():
            return None
        return load_object_maps(object_name, "real")
    except ContactHandoverError:
        return None


def _maps_panel(maps, T_world_obj: np.ndarray, title: str):
    """(title, world points, contact frequency among the maps that observed each surface
    voxel (NaN: none did), reach) of a set of maps."""
    surface = np.argwhere(maps.surface)
    lab = maps.labels[:, surface[:, 0], surface[:, 1], surface[:, 2]]
    observed = (lab != 2).sum(axis=0)
    freq = np.where(observed > 0, (lab == 1).sum(axis=0) / np.maximum(observed, 1), np.nan)
    pts = apply(T_world_obj, maps.frame.indices_to_points(surface))
    return (title, pts, freq, 1.5 * maps.frame.voxel_size_m)


def contact_surfaces_figure(
    object_name: str,
    T_world_obj: np.ndarray,
    predicted_world: np.ndarray,
    predicted_values: np.ndarray,
    ground_truth,
    path: Path,
    title: str,
    cluster_mask: np.ndarray | None = None,
    threshold: float | None = None,
) -> Path:
    """The object as a shaded surface (its mesh at ``T_world_obj``, world frame) coloured by
    the predicted contact probability (``predicted_world`` (N, 3) points and their values),
    the ground-truth contact frequency (``ground_truth`` maps, if any), the real ContactDB map
    of the object (when the shared real maps have one and the ground truth is not already
    it) and the largest predicted cluster (``cluster_mask`` (N,) bool), side by side, from two
    views, on a light background (`contacts.render`)."""
    from contacthandover.contacts.maps import describe_maps
    from contacthandover.contacts.render import panel_grid

    mesh = _object_mesh(object_name).copy()
    mesh.apply_transform(T_world_obj)
    spacing = 3.0 * _point_spacing(predicted_world)
    what = f", contact >= {threshold:.2f}" if threshold is not None else ""
    panels = [(f"predicted probability{what}", predicted_world, predicted_values, spacing)]
    if ground_truth is not None:
        n = len(ground_truth.labels)
        if ground_truth.contact_source == "contactdb" and n == 1:
            text = "ground truth: the real ContactDB map (one person)"
        else:
            what = describe_maps(ground_truth.contact_source, {n}).split(" (")[0].split(",")[0]
            text = f"ground truth: contact frequency of {n} {what}"
        panels.append(_maps_panel(ground_truth, T_world_obj, text))
    if ground_truth is None or ground_truth.contact_source != "contactdb":
        real = _real_map(object_name)
        if real is not None:
            panels.append(_maps_panel(real, T_world_obj, "real ContactDB map (one person)"))
    if cluster_mask is not None:
        panels.append(
            ("largest predicted cluster", predicted_world, cluster_mask.astype(float), spacing)
        )
    panel_grid(mesh, panels, path, title)
    return Path(path)


def contacts_figure(prepared, path: Path) -> Path | None:
    """contacts.png of an episode: predicted contact probability on the fused surface, the
    ground truth and (if any) the real map, and the chosen cluster, as shaded surfaces at the
    object's resting pose (`contact_surfaces_figure`). None, nothing drawn, when the prepared
    config draws no pictures (``save_pictures`` off: a benchmark sweep without --pictures)."""
    if not prepared.config.save_pictures:
        return None
    sc = prepared.surface_contacts
    member = np.zeros(len(sc.points_world), bool)
    member[prepared.cluster.indices] = True
    return contact_surfaces_figure(
        prepared.object_name,
        prepared.T_world_obj_rest,
        sc.points_world,
        sc.prob_points,
        prepared.ground_truth,
        path,
        f"{prepared.object_name} (seed {prepared.seed}), world frame",
        cluster_mask=member,
        threshold=getattr(sc, "threshold", None),
    )


def eye_contacts_image(
    view, points_world: np.ndarray, visible: np.ndarray, in_gripper: np.ndarray, radius_px: int = 1
) -> np.ndarray:
    """The eye view (H, W, 3) uint8 with each contact point drawn at its pixel: green seen,
    red hidden, blue inside the gripper's closing volume."""
    img = np.array(view.rgb[..., :3], dtype=np.uint8, copy=True)
    uv, z = view.camera.project(np.asarray(points_world, float))
    h, w = img.shape[:2]
    order = np.argsort(-z)  # far first, near drawn on top
    for i in order:
        if not (z[i] > 0 and np.all(np.isfinite(uv[i]))):
            continue
        u, v = int(uv[i, 0]), int(uv[i, 1])
        if not (0 <= u < w and 0 <= v < h):
            continue
        colour = IN_GRIPPER_RGB if in_gripper[i] else VISIBLE_RGB if visible[i] else HIDDEN_RGB
        img[
            max(v - radius_px, 0) : v + radius_px + 1, max(u - radius_px, 0) : u + radius_px + 1
        ] = colour
    return img


def _picture_contacts_world(prepared, T_world_obj: np.ndarray) -> np.ndarray:
    """Contacts to draw at handover: the ground-truth majority-vote map (voxels marked by at
    least half of the participants), else the predicted cluster; world frame."""
    gt = prepared.ground_truth
    if gt is not None:
        pts, freq = ground_truth_frequency_world(gt, T_world_obj)
        return pts[freq >= 0.5]
    points_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
    return apply(T_world_obj, points_obj)


def save_pictures(prepared, method: str, T_world_obj: np.ndarray) -> dict[str, str]:
    """PNGs of the current (handover) state: third-person view, receiver-eye view, and the
    eye view with the contacts drawn green (seen), red (hidden), blue (inside the gripper)."""
    from PIL import Image

    from contacthandover.metrics import inside_any_box, visible_mask
    from contacthandover.pipeline.pictures import eye_contacts_image
    from contacthandover.robot.gripper import pose_closing_volumes
    from contacthandover.sim.scene import third_person_camera

    world = prepared.world
    out = prepared.out_dir
    out.mkdir(parents=True, exist_ok=True)
    eye = world.render(world.eye_camera(target_world=T_world_obj[:3, 3], width=640, height=480))
    third = world.render(third_person_camera(world))
    points = _picture_contacts_world(prepared, T_world_obj)
    T_g = world.robot.T_world_gripper()
    closing = pose_closing_volumes(
        T_g[None], [world.robot.gripper_opening_m()], world.robot.gripper_geometry
    ).world_boxes(0)
    voxel = (
        prepared.ground_truth.frame.voxel_size_m
        if prepared.ground_truth is not None
        else prepared.grid.voxel_size_m
    )
    seen = visible_mask(points, eye, world.obj.body, voxel, closing)
    in_gripper = inside_any_box(points, closing) if len(points) else np.zeros(0, bool)
    images = {
        "third_person": third.rgb,
        "eye_view": eye.rgb,
        "eye_contacts": eye_contacts_image(eye, points, seen, in_gripper, radius_px=2),
    }
    paths = {}
    for name, rgb in images.items():
        path = out / f"{method}_{name}.png"
        Image.fromarray(np.asarray(rgb)[..., :3]).save(path)
        paths[name] = str(path)
    return paths


TAKE_PHASES = ("searched", "start", "approached", "closed", "released", "end")
HAND_RGB = (250, 200, 60)


def take_observer(world, T_world_obj: np.ndarray, frames: dict, hand_points=None):
    """An observer for `sim.take.execute_take`: at each phase, a third-person view of the
    scene and a close view (from the side of the robot-receiver line, 45 cm out) into
    ``frames[phase]`` as ``(third (H, W, 3), close (H, W, 3), close view)``;
    ``hand_points`` (N, 3) world, when given, are drawn yellow on the close view (the searched
    hand pose, for a take that ran no physics)."""
    from contacthandover.sim.cameras import camera_looking_at
    from contacthandover.sim.scene import third_person_camera

    target = np.asarray(T_world_obj, float)[:3, 3]
    eye = np.asarray(world.human_model().eye_world, float)
    to_eye = eye - target
    to_eye[2] = 0.0
    to_eye = to_eye / max(np.linalg.norm(to_eye), 1e-9)
    side = np.cross([0.0, 0.0, 1.0], to_eye)  # across the robot-receiver line
    eye_close = target + 0.45 * side + 0.15 * to_eye + [0.0, 0.0, 0.12]
    close_cam = camera_looking_at(eye_close, target, 320, 240, 45)
    third_cam = third_person_camera(world, 320, 240)

    def observe(phase: str, hand) -> None:
        third = world.render(third_cam).rgb[..., :3]
        close = world.render(close_cam)
        rgb = np.asarray(close.rgb[..., :3])
        if hand_points is not None and len(hand_points):
            rgb = _draw_points(close, rgb, np.asarray(hand_points, float), HAND_RGB)
        frames[phase] = (np.asarray(third), rgb, close)

    return observe


def _draw_points(view, rgb: np.ndarray, points_world: np.ndarray, colour) -> np.ndarray:
    """``rgb`` (H, W, 3) with the (N, 3) world points drawn at their pixels in ``colour``."""
    img = np.array(rgb, dtype=np.uint8, copy=True)
    if len(points_world) == 0:
        return img
    uv, z = view.camera.project(points_world)
    h, w = img.shape[:2]
    ok = (z > 0) & np.all(np.isfinite(uv), axis=1)
    u, v = uv[ok, 0].astype(int), uv[ok, 1].astype(int)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    img[v[inside], u[inside]] = colour
    return img


def take_pictures(
    out_dir: Path,
    method: str,
    frames: dict,
    contacts_world: np.ndarray,
    covered: np.ndarray,
) -> dict[str, str]:
    """``<method>_take.png``: a filmstrip of the take (columns: the phases; rows: third
    person, close view; the closed hand's close view with the participant's contact voxels
    the hand covers in green, those it misses in red) and ``<method>_take.gif``."""
    from PIL import Image

    phases = [p for p in TAKE_PHASES if p in frames]
    if not phases:
        return {}
    cols = []
    for p in phases:
        third, close, view = frames[p]
        if p in ("closed", "searched") and len(contacts_world):
            close = _draw_points(view, close, contacts_world[covered], VISIBLE_RGB)
            close = _draw_points(view, close, contacts_world[~covered], HIDDEN_RGB)
        cols.append(np.concatenate([third, close], axis=0))
    strip = np.concatenate(cols, axis=1)
    out_dir = Path(out_dir)
    png = out_dir / f"{method}_take.png"
    Image.fromarray(strip.astype(np.uint8)).save(png)
    gif = out_dir / f"{method}_take.gif"
    images = [Image.fromarray(c.astype(np.uint8)) for c in cols]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=700, loop=0)
    return {"take": str(png), "take_gif": str(gif)}
