"""`prepare(object, seed, config)`: build the world for (object, seed) and run the stages
every method shares (perception, contact prediction and clustering, grasp prediction and
their occlusion), then snapshot the world the methods start from (`HandoverWorld.snapshot`:
every episode runs in a fresh world made from it)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from contacthandover.config import PipelineConfig
from contacthandover.grasping.grasps import contacts_on_mask
from contacthandover.grasping.rerank import RANK_BY, rank_from_scores, rerank_grasps
from contacthandover.perception.tsdf import fuse_object
from contacthandover.pipeline.prepared import (
    Prepared,
    StageTimer,
    contact_model,
    grasp_net,
    rule_cluster,
)

if TYPE_CHECKING:
    from contacthandover.contacts.maps import ContactMaps


def _ground_truth(object_name: str, config: PipelineConfig, asset) -> ContactMaps | None:
    """The object's participant maps, or None for objects without maps (YCB tools);
    ``asset``: the object as the world resolved it (resolved once per episode)."""
    from contacthandover.contacts.maps import load_object_maps

    if object_name.startswith("mesh:") and config.contacts.data is not None:
        from contacthandover import assets
        from contacthandover.contacts.user_maps import load_user_maps  # the user's own maps

        return load_user_maps(object_name, config.contacts.data, assets.cache_dir())
    if object_name.startswith(("ycb:", "mesh:")):  # no participant maps
        return None
    return load_object_maps(object_name, contact_data=config.contacts.data, asset=asset)


def prepare(
    object_name: str, seed: int, config: PipelineConfig | None = None, out_dir: Path | None = None
) -> Prepared:
    """Build the world for (object, seed) and run the shared stages; see the module doc. The
    stages draw from one rng of the seed, in this order: fusion, the head camera's cloud,
    the grasp net."""
    from contacthandover.robot.robots import check_pipeline_robot
    from contacthandover.sim.world import HandoverWorld

    config = config or PipelineConfig()
    check_pipeline_robot(config.robot)
    timer = StageTimer()
    rng = np.random.default_rng(seed)
    with timer("world"):
        world = HandoverWorld(object_name, seed, config=config.world, robot=config.robot)
    try:
        with timer("ground_truth"):
            gt = _ground_truth(object_name, config, world.asset)
        capture, grid = _perceive(world, config, rng, timer)
        prob, surface, cluster = _predict_contacts(grid, config, timer)
        grasps = _predict_grasps(world, config, rng, timer)
        with timer("rerank"):
            T_world_gripper, rankings = _rank_grasps(grasps, cluster, config, world.robot)
        prepared = Prepared(
            object_name=object_name,
            seed=int(seed),
            config=config,
            world=world,
            state_id=world.snapshot(),
            capture_cameras=capture.cameras,
            grid=grid,
            contact_prob=prob,
            surface_contacts=surface,
            cluster=cluster,
            grasps=grasps,
            T_world_gripper=T_world_gripper,
            rankings=rankings,
            T_world_obj_rest=world.T_world_obj(),
            ground_truth=gt,
            contact_source=gt.contact_source if gt is not None else "predicted",
            timings_s=timer.seconds,
            out_dir=Path(out_dir) if out_dir else None,
            home=world,
        )
        if prepared.out_dir is not None:
            from contacthandover.pipeline.run_folder import write_shared

            write_shared(prepared, prepared.out_dir)
    except BaseException:
        world.close()
        raise
    return prepared


def _perceive(world, config: PipelineConfig, rng: np.random.Generator, timer: StageTimer):
    """The 16-view capture and its fusion into the object's grid: (capture, `ObjectGrid`)."""
    from contacthandover.sim.capture import capture_views

    with timer("capture"):
        capture = capture_views(world, config.capture)
    with timer("fusion"):
        grid = fuse_object(capture.views, capture.object_id, config.tsdf, rng)
    return capture, grid


def _predict_contacts(grid, config: PipelineConfig, timer: StageTimer):
    """The contact model on the grid, its surface contacts under ``contacts.rule`` and their
    largest cluster: (probability grid, `SurfaceContacts`, `ContactCluster` with the rule's
    record), world frame."""
    with timer("contacts"):
        prob = contact_model(config.contacts.model).predict(grid)
    surface, cluster = rule_cluster(grid, prob, config.contacts, config.cluster, timer)
    return prob, surface, cluster


def _predict_grasps(world, config: PipelineConfig, rng: np.random.Generator, timer: StageTimer):
    """Contact-GraspNet on the head camera's partial cloud: the `Grasps` whose contact lies on
    the object (the segment filter of its inference) with S >= ``grasp_filter.min_score``.
    When none does, or none of them passes the executor's kinematic checks (table, object,
    IK: `sim.grasp_execution.first_executable`): Contact-GraspNet's own fallbacks (more
    forward passes over the same cloud, then its second threshold:
    `grasps.select_candidates`), then the same from a second view of the head camera, the
    torso raised by 0.15 m and the head on the object (the robot is put back afterwards).
    ``Grasps.selection`` records what was used. The rng is drawn from only as far as
    needed: an episode whose first pass has usable candidates draws exactly as before."""
    from contacthandover.grasping.grasps import select_candidates
    from contacthandover.perception.pointcloud import partial_cloud, table_workspace
    from contacthandover.sim.capture import head_camera_view

    second_view_torso_m = 0.15
    first = config.grasp_filter.min_score
    workspace = table_workspace(world.T_world_table, world.config.table_size_m)

    def head_cloud():
        with timer("cloud"):
            return partial_cloud(
                head_camera_view(world), world.obj.body, rng, workspace, config.cloud
            )

    def one_pass(cloud):
        predicted = grasp_net(config.grasp_net).predict(cloud.points_world, rng)
        on_object = contacts_on_mask(
            predicted.contact_points_world, cloud.points_world, cloud.object_mask
        )
        return predicted.subset(np.nonzero(on_object)[0])

    def usable(grasps) -> bool:  # any candidate the executor's kinematic checks pass
        from contacthandover.grasping.frames import grasps_to_ee
        from contacthandover.sim.grasp_execution import first_executable

        T = grasps_to_ee(grasps.T_world_grasp, world.robot_description)
        order = np.argsort(-grasps.scores, kind="stable")
        return first_executable(world, T, grasps.widths_m, order, config.grasp) is not None

    cloud = head_cloud()
    with timer("grasp_net"):
        grasps = select_candidates(lambda: one_pass(cloud), first, usable=usable)
    if grasps.selection["usable"] or world.robot_description.camera.kind != "head":
        return grasps  # a fixed camera has no second view
    fetch = world.robot
    saved = fetch.save()
    try:
        torso = fetch.arm_joints[0]  # the second view: the torso raised (the Fetch's lift)
        fetch.set_joint_positions((torso,), (second_view_torso_m,))
        fetch.point_head(world.object_centre_world())
        cloud2 = head_cloud()
    finally:
        fetch.restore(saved)
        fetch.hold_position()
    with timer("grasp_net"):
        second = select_candidates(
            lambda: one_pass(cloud2), first, view="head camera, torso raised 0.15 m", usable=usable
        )
    chosen = second if second.selection["usable"] or len(grasps) == 0 else grasps
    chosen.selection["views"] = [grasps.selection.copy(), second.selection.copy()]
    return chosen


def _rank_grasps(grasps, cluster, config: PipelineConfig, robot):
    """The grasps as the robot's ee poses (M, 4, 4, world) and their rankings under the
    configured rerank settings and under every ``rank_by``, from one occlusion computation
    with the robot's own gripper boxes (`robot`: the world's `ArmRobot`)."""
    from contacthandover.grasping.frames import grasps_to_ee

    T_world_gripper = grasps_to_ee(grasps.T_world_grasp, robot.description)
    geometry = robot.gripper_geometry
    first = rerank_grasps(grasps, cluster, T_world_gripper, config.rerank, geometry)
    rankings = {config.rerank: first}
    for rank_by in RANK_BY:
        other = dataclasses.replace(config.rerank, rank_by=rank_by)
        if other not in rankings:
            res = rank_from_scores(first.S, first.O, other)
            if not first.occlusion_defined:
                res = dataclasses.replace(res, occlusion_defined=False)
            rankings[other] = res
    return T_world_gripper, rankings


def release(prepared: Prepared) -> None:
    """Free the physics client of `prepared` (the benchmark calls this after the methods)."""
    prepared.close()
