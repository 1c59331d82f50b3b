"""``contacthandover handover``: one full episode (grasp, delivery, metrics) with pictures."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from contacthandover.commands._flags import Seed, known_object, output_folder, parse_seed
from contacthandover.config import PipelineConfig

NAME = "handover"
DEFAULT_PIPELINE = PipelineConfig()  # the defaults every --pipeline.* flag shows


def apply_aliases(
    pipeline: PipelineConfig,
    contact_data: Path | None = None,
    alpha: float | None = None,
    contact_model: str | None = None,
    receiver: str | None = None,
    robot: str | None = None,
) -> PipelineConfig:
    """The config with the short flags applied: each replaces exactly its one field
    (``--alpha`` is ``--pipeline.position.alpha``; the other position fields stay;
    ``--receiver PRESET`` is ``--pipeline.world.receiver`` set to that preset; ``--robot``
    is ``--pipeline.robot``)."""
    import dataclasses

    from contacthandover.contacts.maps import resolve_contact_data
    from contacthandover.errors import InputError

    contacts = pipeline.contacts
    if contact_data is not None:
        folder = resolve_contact_data(contact_data)  # "real": the shared real maps
        if not folder.is_dir():
            raise InputError(f"--contact-data {contact_data}: no such folder")
        contacts = dataclasses.replace(contacts, data=folder.resolve())
    if contact_model is not None:
        contacts = dataclasses.replace(contacts, model=contact_model)
    position = pipeline.position
    if alpha is not None:
        position = dataclasses.replace(position, alpha=alpha)
    world = pipeline.world
    if receiver is not None:
        from contacthandover.human_model import receiver_preset

        world = dataclasses.replace(world, receiver=receiver_preset(receiver))
    robot = pipeline.robot if robot is None else robot
    return dataclasses.replace(
        pipeline, contacts=contacts, position=position, world=world, robot=robot
    )


def main(
    object: str,
    out: Path,
    seed: Seed = "0",
    method: str = "ours+",
    contact_data: Path | None = None,
    alpha: float | None = None,
    contact_model: Literal["all", "heldout"] | None = None,
    receiver: str | None = None,
    robot: str | None = None,
    object_scale: float = 1.0,
    pipeline: PipelineConfig = DEFAULT_PIPELINE,
) -> int:
    """Run one handover episode and write scene.json, capture.json, config.json (the method's
    fully resolved settings), result.json, the predicted contacts, the grasps and PNGs
    (third-person and receiver-eye views of the handover) into OUT.

    Args:
        object: object name: a ContactDB `use` object (mug, wine_glass, ...), ycb:<name>, or a
            mesh file (.obj, .stl, .ply, .glb; metres, 2 cm-1 m; checked, repaired and
            decomposed once, cached by its sha256; metrics against the predicted cluster).
        out: output folder (created if missing).
        seed: integer seed of the object's pose and of every random choice.
        method: a registered method (`contacthandover methods`: ours+, the project's default,
            ours, the paper's, a1, ...).
        contact_data: alias of --pipeline.contacts.data: real ContactDB `use` maps: "real"
            (the shared maps, one per object), a folder with a manifest.json, or a ContactDB
            folder (PLY or NPY); default: synthetic maps. For a mesh file, the user's own
            maps of it: files named after the mesh file (full<N>_use/<stem>.ply or
            full<N>_use_<stem>_solid.npy, or a manifest listing <stem>) in its frame and units.
        alpha: alias of --pipeline.position.alpha: weight of joint displacement against joint
            torque in the handover position cost.
        contact_model: alias of --pipeline.contacts.model: shipped contact-model checkpoint.
        receiver: receiver preset (standing, standing-short, standing-tall, seated,
            left-handed): sets --pipeline.world.receiver; default: the tree's (standing).
        robot: the robot that hands over (fetch, or panda: the Franka Panda on a driven
            pedestal): sets --pipeline.robot; default: the tree's (fetch).
        object_scale: factor applied to a mesh file's coordinates (0.001 for millimetres).
        pipeline: every stage's settings (the base config the method's variant is built
            from).
    """
    import logging

    from contacthandover import methods
    from contacthandover import pipeline as episode
    from contacthandover.pipeline.episode import write_episode
    from contacthandover.robot.robots import check_pipeline_robot
    from contacthandover.runtime import seed_everything

    seed_value = parse_seed(seed)
    object = known_object(object, object_scale)
    methods.get(method)
    seed_everything(seed_value)
    config = apply_aliases(pipeline, contact_data, alpha, contact_model, receiver, robot)
    check_pipeline_robot(config.robot)
    if object.startswith("mesh:") and config.contacts.data is not None:
        from contacthandover import assets
        from contacthandover.contacts.user_maps import load_user_maps

        load_user_maps(object, config.contacts.data, assets.cache_dir())  # checked before OUT
    out = output_folder(out)
    prepared = episode.prepare(object, seed_value, config, out_dir=out)
    try:
        result = write_episode(prepared, method, out)
    finally:
        prepared.close()
    log = logging.getLogger(__name__)
    if result.failure:
        log.warning(
            "handover of %s (seed %d, %s) failed: %s", object, seed_value, method, result.failure
        )
    log.info(
        "%s seed %d %s: visibility %.2f, reachability %.2f, success %s (%s); %s",
        object,
        seed_value,
        method,
        result.visibility or 0.0,
        result.reachability or 0.0,
        result.success,
        result.contact_source,
        out / "result.json",
    )
    return 0
