"""``contacthandover scene``: build the handover world and write its pictures and scene.json."""

from __future__ import annotations

from pathlib import Path

from contacthandover.commands._flags import Seed, known_object, output_folder, parse_seed

NAME = "scene"


def main(object: str, out: Path, seed: Seed = "0", gui: bool = False) -> int:
    """Build the simulated world with one object and write third_person.png, eye_view.png,
    head_camera.png, capture_views.png (the 16 capture views) and scene.json into OUT.

    Args:
        object: object name: a ContactDB `use` object (mug, wine_glass, ...) or ycb:<name>.
        out: output folder (created if missing).
        seed: integer seed of the object's pose on the table.
        gui: open the PyBullet GUI (needs a display).
    """
    import logging

    seed_value = parse_seed(seed)  # the flags first: a bad one stops before the simulator loads
    known_object(object)
    out = output_folder(out)

    from contacthandover.runtime import seed_everything
    from contacthandover.sim.scene import write_scene
    from contacthandover.sim.world import HandoverWorld

    seed_everything(seed_value)
    with HandoverWorld(object, seed=seed_value, gui=gui) as world:
        record = write_scene(world, out)
    logging.getLogger(__name__).info(
        "scene of %s (seed %d) written to %s; object settled: %s",
        record["object"],
        seed_value,
        out,
        record["object_settled"],
    )
    return 0
