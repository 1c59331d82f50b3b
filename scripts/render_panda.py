"""Picture of the Panda on its pedestal in the Fetch's scene (TinyRenderer, CPU).

The handover world built with the Panda (``HandoverWorld(robot="panda")``: on its pedestal at
the Fetch's place) and an object (default the mug): four panels, (1) overview with the hand
over the table, (2) the same from behind the robot, (3) the hand in a handover pose (grasp
point 0.70 m ahead at 1.2 m, presented horizontally), (4) the view of the Panda's fixed
camera at home.

Usage: python scripts/render_panda.py --out panda_scene.png [--object mug]
"""

from __future__ import annotations

import argparse

import numpy as np
from PIL import Image

from contacthandover.robot.robots import PANDA
from contacthandover.sim.cameras import camera_looking_at, render
from contacthandover.sim.world import HandoverWorld
from contacthandover.transforms import make_T


def hand_pose(grasp_point_world, approach, closing) -> np.ndarray:
    """``T_world_ee`` of panda_hand with its grasp point (the contact centre) at the point."""
    a = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float) - np.dot(closing, a) * a
    y /= np.linalg.norm(y)
    p = np.asarray(grasp_point_world, float) - PANDA.grasp_frame.contact_depth_m * a
    return make_T(np.column_stack([np.cross(y, a), y, a]), p)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="panda_scene.png")
    ap.add_argument("--object", default="mug")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with HandoverWorld(args.object, seed=0, robot="panda") as world:
        c = world.client
        panda = world.robot
        top = world.table_top_height_m
        panels = []
        ik = panda.solve_ik(hand_pose([0.65, -0.12, top + 0.08], [0, 0, -1], [0, 1, 0]), rng)
        panda.set_arm_configuration(ik.joint_positions)
        for eye in ([1.6, -2.2, 1.7], [-1.2, -1.6, 1.6]):
            cam = camera_looking_at(np.array(eye), np.array([0.35, 0.2, 0.8]), 640, 480, 50.0)
            panels.append(render(c, cam).rgb)
        ik = panda.solve_ik(hand_pose([0.7, 0.0, 1.2], [1, 0, 0], [0, 0, 1]), rng)
        panda.set_arm_configuration(ik.joint_positions)
        cam = camera_looking_at(np.array([0.4, -2.4, 1.3]), np.array([0.35, 0.2, 0.85]), 640, 480)
        panels.append(render(c, cam).rgb)
        panda.set_arm_configuration(PANDA.home)
        view = render(c, panda.camera(320, 240)).rgb
        panels.append(np.asarray(Image.fromarray(view).resize((640, 480))))
    sheet = np.concatenate([np.concatenate(panels[:2], 1), np.concatenate(panels[2:], 1)], 0)
    Image.fromarray(sheet).save(args.out)
    print(args.out)


if __name__ == "__main__":
    main()
