"""Grasp an object with a hand-made top-down grasp, drive to the receiver, move the gripper to
a fixed pose in front of the robot (0.65 m ahead of the delivery base, 1.05 m high, approach
axis towards the person) and render the result; prints per-stage timings and errors.

    .venv/bin/python scripts/render_delivery.py --objects mug,ycb:mustard_bottle --out /tmp/deliv
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from PIL import Image

from contacthandover.sim import motion
from contacthandover.sim.cameras import camera_looking_at
from contacthandover.sim.grasp_execution import execute_ranked_grasps, top_down_grasp
from contacthandover.sim.scene import contact_sheet, third_person_camera
from contacthandover.sim.world import HandoverWorld
from contacthandover.transforms import make_T


def delivery_target(T_world_base: np.ndarray, ahead_m: float = 0.65, height_m: float = 1.05):
    """gripper_link pose in front of the base, x (approach) along the base's +x, z up."""
    return T_world_base @ make_T(np.eye(3), [ahead_m, 0.0, height_m])


def pictures(world, size=(480, 360)) -> list[np.ndarray]:
    g = world.fetch.T_world_gripper()[:3, 3]
    side = camera_looking_at(g + np.array([0.1, -0.6, 0.15]), g, *size, 50.0)
    return [
        world.render(third_person_camera(world, *size)).rgb,
        world.render(side).rgb,
        world.render(world.eye_camera(width=size[0], height=size[1])).rgb,
    ]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", default="mug,ycb:mustard_bottle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--depth", type=float, default=0.035)
    ap.add_argument("--out", type=Path, default=Path("/tmp/delivery_png"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.objects.split(","):
        with HandoverWorld(name, seed=args.seed) as world:
            T, width = top_down_grasp(world, depth_m=args.depth)
            t0 = time.perf_counter()
            g = execute_ranked_grasps(world, T[None], np.array([width]))
            t1 = time.perf_counter()
            if not g.success:
                print(f"{name}: grasp failed: {g.failure}")
                continue
            base = motion.delivery_base_pose(world)
            moved = motion.drive_to_delivery(world, base)
            t2 = time.perf_counter()
            target = delivery_target(base)
            d = motion.move_gripper_to(world, target)
            t3 = time.perf_counter()
            expected_obj = target @ np.linalg.inv(g.T_obj_gripper)
            obj_err = np.linalg.norm(d.T_world_obj[:3, 3] - expected_obj[:3, 3])
            print(
                f"{name}: grasp {t1 - t0:.1f} s, base {t2 - t1:.1f} s (held={moved.object_held}, "
                f"table contacts {moved.table_contacts}), arm {t3 - t2:.1f} s: reached={d.reached} "
                f"held={d.object_held} gripper err {d.position_error_m * 100:.1f} cm "
                f"{np.rad2deg(d.angle_error_rad):.1f} deg, object vs expected "
                f"{obj_err * 100:.1f} cm"
                f"{'' if d.failure is None else ' failure: ' + d.failure}"
            )
            path = args.out / f"delivery_{name.replace(':', '_')}_seed{args.seed}.png"
            Image.fromarray(contact_sheet(pictures(world), columns=3)).save(path)
            print("  ", path)


if __name__ == "__main__":
    main()
