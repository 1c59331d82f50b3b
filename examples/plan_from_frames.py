"""Plan a handover from RGB-D frames without the simulator: `contacthandover.plan`.

Reads frames (``frames.npz`` as `contacthandover perceive` writes it, or your robot's own in
the same format: README "Your own object / your robot's frames") and the receiver's
keypoints (JSON, robot world frame, metres), and prints the plan: the chosen grasp, its
scores, the object's and the gripper's delivery poses, the predicted visibility and
reachability. Without ``--frames`` it first runs ``perceive --object mug`` to make some.

    .venv/bin/python examples/plan_from_frames.py --out runs/plan_example
    .venv/bin/python examples/plan_from_frames.py --frames DIR --keypoints receiver.json
    .venv/bin/python examples/plan_from_frames.py --method ours+ --out runs/plan_ours_plus
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np


def make_frames(out: Path) -> tuple[Path, Path]:
    """Frames and receiver keypoints from the simulated table-top (a separate process: this
    one never loads the simulator)."""
    frames = out / "perceive"
    subprocess.run(
        [sys.executable, "-m", "contacthandover.cli", "perceive", "--object", "mug", "--out",
         str(frames)],
        check=True,
    )  # fmt: skip
    from contacthandover.plan.receiver import keypoints_from_landmarks

    scene = json.loads((frames / "scene.json").read_text())
    keypoints = out / "receiver_keypoints.json"
    keypoints.write_text(json.dumps(keypoints_from_landmarks(scene["receiver"]["landmarks_world"])))
    return frames, keypoints


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=Path, default=None)
    parser.add_argument("--keypoints", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=Path("runs/plan_example"))
    parser.add_argument("--method", choices=("ours", "ours+"), default="ours")
    args = parser.parse_args(argv)

    from contacthandover.plan import load_frames, load_keypoints, plan_handover

    args.out.mkdir(parents=True, exist_ok=True)
    frames, keypoints = args.frames, args.keypoints
    if frames is None:
        frames, keypoints = make_frames(args.out)
    if keypoints is None:
        parser.error("--keypoints is required with --frames")
    plan = plan_handover(load_frames(frames), load_keypoints(keypoints), seed=0, method=args.method)
    if plan.chosen is None:
        print(f"no plan: {plan.failure}")
        return 1
    np.set_printoptions(precision=3, suppress=True)
    i = plan.chosen
    print(
        f"{len(plan.S)} grasps; chosen #{i}: "
        f"S {plan.S[i]:.2f}, O {plan.O[i]:.2f}, C {plan.C[i]:.2f}"
    )
    print("gripper at the grasp (world):\n", plan.T_world_gripper_grasp)
    print("object delivery pose (world <- object at rest):\n", plan.T_world_obj_delivery)
    print("gripper delivery pose (world):\n", plan.T_world_gripper_delivery)
    print(
        f"predicted visibility {plan.predicted_visibility:.2f}, reachability "
        f"{plan.predicted_reachability:.2f}; simulator loaded: {'pybullet' in sys.modules}"
    )
    plan.save_npz(args.out / "plan.npz")
    (args.out / "plan.json").write_text(json.dumps(plan.to_json(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
