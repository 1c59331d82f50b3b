"""``contacthandover perceive``: capture the 16 views, fuse the object's grid, take the head
camera's partial cloud, and write them with pictures."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from contacthandover.commands._flags import Seed, known_object, output_folder, parse_seed
from contacthandover.config import PipelineConfig

if TYPE_CHECKING:
    from contacthandover.perception.grid import ObjectGrid
    from contacthandover.perception.pointcloud import PartialCloud
    from contacthandover.sim.capture import Capture

NAME = "perceive"
DEFAULT_PIPELINE = PipelineConfig()

log = logging.getLogger(__name__)


def main(
    object: str,
    out: Path,
    seed: Seed = "0",
    points: int | None = None,
    object_scale: float = 1.0,
    pipeline: PipelineConfig = DEFAULT_PIPELINE,
) -> int:
    """Build the world, render the 16 capture views and fuse them into the object's 64^3 grid;
    back-project the Fetch head camera's depth into the partial cloud. Writes into OUT:
    scene.json, config.json (the settings), capture.json (the 16 cameras handed to the
    fusion: T_world_camera, K, width, height), grid.npz (occupancy, surface, T_world_grid,
    voxel_size_m, surface points and normals), frames.npz (the 16 views and the head
    camera's as RGB-D frames in the `contacthandover plan` format), cloud.npz
    (points_world, normals_world, object_mask), grid.png (surface voxels next to a view of
    the object), cloud.png and capture_views.png.

    Args:
        object: object name: a ContactDB `use` object (mug, wine_glass, ...), ycb:<name>, or a
            mesh file (.obj, .stl, .ply, .glb; see `handover --help`).
        out: output folder (created if missing).
        seed: integer seed of the object's pose on the table.
        points: alias of --pipeline.cloud.n-points: number of points of the partial cloud
            (sub-sampled; default 20000).
        object_scale: factor applied to a mesh file's coordinates (0.001 for millimetres).
        pipeline: the settings (world, capture, tsdf and cloud are used here); the resolved
            tree is written to OUT/config.json.
    """
    import json

    from contacthandover.config import write_config_json
    from contacthandover.runtime import seed_everything

    seed_value = parse_seed(seed)
    object = known_object(object, object_scale)
    pipeline = with_points(pipeline, points)
    from contacthandover.robot.robots import check_pipeline_robot

    check_pipeline_robot(pipeline.robot)  # the partial cloud is the robot's camera's
    rng = seed_everything(seed_value)
    out = output_folder(out)
    seen = perceive(object, seed_value, pipeline, rng)  # an unknown object stops here
    write_config_json(pipeline, out / "config.json")
    write_perception(seen, out, title=f"{object} (seed {seed_value})")
    grid, cloud, capture = seen.grid, seen.cloud, seen.capture
    log.info(
        "perceived %s (seed %d): %d solid voxels of %.2f mm, %d/%d views, renders %.2f s, "
        "fusion %.2f s, cloud %d points; written to %s",
        object,
        seed_value,
        int(grid.occupancy.sum()),
        1000 * grid.voxel_size_m,
        len(grid.views_used),
        len(capture.views),
        capture.seconds,
        seen.fuse_s,
        len(cloud.points_world),
        out,
    )
    print(
        json.dumps(
            {
                "out": str(out),
                "solid_voxels": int(grid.occupancy.sum()),
                "views_used": len(grid.views_used),
                "cloud_points": len(cloud.points_world),
            }
        )
    )
    return 0


def with_points(pipeline: PipelineConfig, points: int | None) -> PipelineConfig:
    """The settings with the --points alias applied (--pipeline.cloud.n-points)."""
    import dataclasses

    from contacthandover.errors import InputError

    if points is None:
        return pipeline
    if points < 1:
        raise InputError(f"--points must be positive, got {points}")
    return dataclasses.replace(pipeline, cloud=dataclasses.replace(pipeline.cloud, n_points=points))


class Perceived(NamedTuple):
    """What `perceive` saw: the 16 views, the fused grid (and its fusion time), the head
    camera's partial cloud and the scene record (with its "perception" entry)."""

    capture: Capture
    grid: ObjectGrid
    fuse_s: float
    cloud: PartialCloud
    record: dict
    frames: dict | None = None  # the frames.npz arrays (`plan.frames.frames_arrays`)


def perceive(object: str, seed: int, pipeline: PipelineConfig, rng) -> Perceived:
    """Build the world, render and fuse the capture views, and take the head camera's cloud."""
    import time

    from contacthandover.perception.pointcloud import partial_cloud, table_workspace
    from contacthandover.perception.tsdf import fuse_object
    from contacthandover.sim.capture import capture_views, head_camera_view
    from contacthandover.sim.scene import scene_record
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(object, seed=seed, config=pipeline.world, robot=pipeline.robot) as world:
        capture = capture_views(world, pipeline.capture)
        t0 = time.perf_counter()
        grid = fuse_object(capture.views, capture.object_id, pipeline.tsdf)
        fuse_s = time.perf_counter() - t0
        head = head_camera_view(world)
        workspace = table_workspace(world.T_world_table, world.config.table_size_m)
        cloud = partial_cloud(head, capture.object_id, rng, workspace, pipeline.cloud)
        record = scene_record(world, capture=capture.cameras)
        record["perception"] = {
            "views_used": list(grid.views_used),
            "views_skipped": list(grid.views_skipped),
            "render_s": capture.seconds,
            "fusion_s": fuse_s,
            "voxel_size_m": grid.voxel_size_m,
            "T_world_grid": grid.T_world_grid.tolist(),
            "support_plane": None if grid.support_plane is None else grid.support_plane.tolist(),
            "cloud_points": len(cloud.points_world),
            "cloud_object_points": int(cloud.object_mask.sum()),
            "cloud_camera": cloud.camera.to_json(),
        }
    from contacthandover.plan.frames import frames_arrays

    frames = frames_arrays(capture.views, capture.object_id, head, workspace)
    return Perceived(capture, grid, fuse_s, cloud, record, frames)


def write_perception(seen: Perceived, out: Path, title: str) -> None:
    """Write scene.json, capture.json, grid.npz, cloud.npz, grid.png, cloud.png and
    capture_views.png into ``out``; ``title`` ("mug (seed 0)") heads the pictures."""
    from PIL import Image

    from contacthandover.perception.figures import cloud_figure, grid_figure
    from contacthandover.sim.scene import contact_sheet, write_scene_json

    capture, grid, cloud = seen.capture, seen.grid, seen.cloud
    write_scene_json(seen.record, out / "scene.json")
    write_scene_json(capture.to_json(), out / "capture.json")
    grid.save_npz(out / "grid.npz")
    cloud.save_npz(out / "cloud.npz")
    if seen.frames is not None:  # the robot-side input of `contacthandover plan`
        import numpy as np

        np.savez_compressed(out / "frames.npz", **seen.frames)
    # The picture's view: the high-ring view that sees most of the object.
    centre_z = float(grid.points_world[:, 2].mean())
    used = [capture.views[i] for i in grid.views_used]
    high = [v for v in used if v.camera.T_world_camera[2, 3] > centre_z + 0.3] or used
    shown = max(high, key=lambda v: int((v.segmentation == capture.object_id).sum()))
    grid_figure(grid, shown, capture.object_id, out / "grid.png", title=f"{title}: fused grid")
    cloud_figure(
        cloud,
        out / "cloud.png",
        title=f"{title}: head camera "
        f"cloud, {len(cloud.points_world)} points, {int(cloud.object_mask.sum())} on "
        "the object",
    )
    Image.fromarray(contact_sheet([v.rgb for v in capture.views])).save(out / "capture_views.png")
