"""``contacthandover handover``: one full episode (grasp, delivery, metrics) with pictures."""

from __future__ import annotations

from pathlib import Path

from contacthandover.commands.scene import Seed, parse_seed

NAME = "handover"


def main(
    object: str,
    out: Path,
    seed: Seed = "0",
    method: str = "ours",
    contact_data: Path | None = None,
    alpha: float = 0.5,
    contact_model: str = "all",
) -> int:
    """Run one handover episode and write scene.json, result.json, the predicted contacts,
    the grasps and PNGs (third-person and receiver-eye views of the handover) into OUT.

    Args:
        object: object name: a ContactDB `use` object (mug, wine_glass, ...) or ycb:<name>.
        out: output folder (created if missing).
        seed: integer seed of the object's pose and of every random choice.
        method: ours, a1, a2, a3 or a4 (see `contacthandover.pipeline`).
        contact_data: folder of real ContactDB `use` maps (PLY or NPY); default: synthetic maps.
        alpha: weight of joint displacement against joint torque in the handover position cost.
        contact_model: shipped contact-model checkpoint, all or heldout.
    """
    import dataclasses
    import logging

    from contacthandover import pipeline
    from contacthandover.delivery.position import PositionConfig
    from contacthandover.evaluation.episode import write_episode
    from contacthandover.runtime import seed_everything

    seed_value = parse_seed(seed)
    pipeline.method_spec(method)
    seed_everything(seed_value)
    defaults = pipeline.PipelineConfig()
    config = dataclasses.replace(
        defaults,
        contact_data=contact_data if contact_data is not None else defaults.contact_data,
        contact_model=contact_model,
        position=PositionConfig(alpha=alpha),
    )
    out = Path(out)
    prepared = pipeline.prepare(object, seed_value, config, out_dir=out)
    try:
        result = write_episode(prepared, method, out)
    finally:
        prepared.close()
    log = logging.getLogger(__name__)
    if result["failure"]:
        log.warning(
            "handover of %s (seed %d, %s) failed: %s", object, seed_value, method, result["failure"]
        )
    log.info(
        "%s seed %d %s: visibility %.2f, reachability %.2f, success %s (%s); %s",
        object,
        seed_value,
        method,
        result["visibility"] or 0.0,
        result["reachability"] or 0.0,
        result["success"],
        result["contact_source"],
        out / "result.json",
    )
    return 0
