"""`contacthandover.plan`: the simulator-free API on frames written by `perceive`, in a fresh
interpreter that must not load pybullet; the frames' and keypoints' checks; the command."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from contacthandover import cli
from contacthandover.errors import InputError
from contacthandover.plan import Frame, check_frames, load_frames, receiver_from_keypoints
from contacthandover.plan.receiver import body_from_keypoints, keypoints_from_landmarks

SCRIPT = """
import json, sys
from contacthandover.plan import load_frames, load_keypoints, plan_handover
mass = float(sys.argv[3])
plan = plan_handover(load_frames(sys.argv[1]), load_keypoints(sys.argv[2]), seed=0,
                     object_mass_kg=mass)
out = plan.to_json()
out["pybullet_loaded"] = "pybullet" in sys.modules
out["sim_loaded"] = sorted(m for m in sys.modules if m.startswith("contacthandover.sim."))
out["T_world_gripper_chosen"] = plan.T_world_gripper[plan.chosen].tolist()
print("PLAN " + json.dumps(out))
"""


@pytest.fixture(scope="module")
def perceived(tmp_path_factory):
    """`perceive --object mug` frames and the figure's keypoints as a tracker gives them."""
    out = tmp_path_factory.mktemp("perceive")
    assert cli.main(["perceive", "--object", "mug", "--out", str(out)]) == 0
    scene = json.loads((out / "scene.json").read_text())
    keypoints = out / "receiver.json"
    keypoints.write_text(json.dumps(keypoints_from_landmarks(scene["receiver"]["landmarks_world"])))
    return out, keypoints


@pytest.fixture(scope="module")
def simulated(perceived):
    """mug seed 0: the simulated pipeline's shared stages (the ranking of the grasps, the
    object's mass, the handover point) and, per method (ours, ours+), its episode up to the
    planned delivery pose (the executed grasp, the pose, the grasp choice), next to the
    in-process plans on perceive's frames given what the simulated robot knows: the mesh
    frame at rest, its reachability tests (the same callables: captured as the episode
    makes them), the receiver's body boxes; once with the grasp as planned, once as held."""
    from contacthandover import methods
    from contacthandover import pipeline as episode
    from contacthandover.config import PipelineConfig
    from contacthandover.delivery.position import handover_position
    from contacthandover.pipeline import receiver_steps
    from contacthandover.pipeline.prepared import StageTimer
    from contacthandover.pipeline.steps import (
        Episode,
        grasp_phase,
        orientation_step,
        position_step,
        receiver_load_step,
    )
    from contacthandover.plan import HeldGrasp, load_frames, load_keypoints, plan_handover
    from contacthandover.sim import motion

    frames_dir, keypoints = perceived
    frames, receiver = load_frames(frames_dir), load_keypoints(keypoints)
    made: list[tuple[str, object]] = []
    saved = {n: getattr(motion, n) for n in ("reachability_checker", "collision_free_checker")}

    def capture(name):
        def make(*args, **kw):
            made.append((name, saved[name](*args, **kw)))
            return made[-1][1]

        return make

    config = PipelineConfig()
    prepared = episode.prepare("mug", 0, config)
    out = {"methods": {}}
    try:
        mass = float(prepared.world.obj.mass_kg)
        point = handover_position(prepared.world.human_model(), mass, config.position)
        order = prepared.rankings[config.rerank].order
        out.update(order=[int(i) for i in order], mass=mass, point=point.position_world)
        for name in saved:
            setattr(motion, name, capture(name))
        # ours+ first: its grasp choice's IK runs in the world prepare built (kept open to
        # the end); a later episode's world is closed when the next one starts
        for method in ("ours+", "ours"):
            made.clear()
            prepared.world.restore_state(prepared.state_id)  # as run_method starts
            cfg = methods.method_config(method, config)
            rng = np.random.default_rng([0, methods.stream_index(method)])
            ep = Episode(prepared, method, cfg, rng, StageTimer(), {})
            for step in (grasp_phase, position_step, receiver_load_step, orientation_step):
                step(ep)
            executed = ep.carried.execution
            checks = dict(made)  # the last of each kind: the pose search's
            common = {
                "object_mass_kg": mass,
                "method": method,
                "T_world_obj_rest": prepared.T_world_obj_rest,
                "object_name": "mug",
                "receiver_body": receiver_steps._body(ep.world)[1],
                "reachable": checks.get("collision_free_checker")
                if method == "ours+"
                else checks["reachability_checker"],
                "choice_reachable": made[0][1],  # ours+' screening IK before the grasp
            }
            held = HeldGrasp(
                executed.executed_index, executed.T_obj_gripper, ep.world.fetch.gripper_opening_m()
            )
            out["methods"][method] = {
                "executed": executed.executed_index,
                "shift_m": float(executed.attempts[-1].depth_shift_m),
                "lifted_off": "fingertip lifted" in executed.attempts[-1].reason,
                "choice": ep.grasp_choice,
                "sim": ep.orientation,  # the planned delivery pose (before the arm moves)
                "planned": plan_handover(frames, receiver, **common),
                "held": plan_handover(frames, receiver, held=held, **common),
            }
    finally:
        for name, fn in saved.items():
            setattr(motion, name, fn)
        prepared.close()
    return out


def test_plan_in_a_fresh_interpreter_without_the_simulator(perceived, simulated):
    """The plan on perceive's frames, without pybullet, makes the simulated pipeline's
    choices: the same ranking of the same grasps and the same handover point (the
    simulated delivery pose follows the grasp as executed, so it is not compared)."""
    frames, keypoints = perceived
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(frames), str(keypoints), str(simulated["mass"])],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    line = next(x for x in run.stdout.splitlines() if x.startswith("PLAN "))
    plan = json.loads(line[5:])
    assert plan["pybullet_loaded"] is False
    # only the simulator's plain config dataclasses (the PipelineConfig tree holds them)
    assert set(plan["sim_loaded"]) <= {"contacthandover.sim.config", "contacthandover.sim._banner"}
    assert plan["failure"] is None and plan["chosen"] is not None
    assert plan["order"][:5] == simulated["order"][:5]
    assert np.allclose(plan["handover_point_world"], simulated["point"], atol=1e-6)
    T_obj = np.asarray(plan["T_world_obj_delivery"])
    T_grip = np.asarray(plan["T_world_gripper_delivery"])
    R = T_obj[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)
    # the grasp is rigid: the delivered gripper is the rest grasp moved with the object
    assert np.allclose(T_grip, T_obj @ np.asarray(plan["T_world_gripper_chosen"]), atol=1e-9)
    # the object's anchor (its fused box centre) is at the handover point (plus any offset)
    anchor = T_obj[:3, :3] @ np.asarray(plan["anchor_obj"]) + T_obj[:3, 3]
    offset = plan["orientation"].get("offset_world") or [0.0, 0.0, 0.0]
    target = np.asarray(plan["handover_point_world"]) + np.asarray(offset)
    assert np.linalg.norm(anchor - target) < 1e-6
    assert 0.0 <= plan["predicted_visibility"] <= 1.0
    assert 0.0 <= plan["predicted_reachability"] <= 1.0


def _gap(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(mm, degrees) between two poses (4, 4)."""
    R = A[:3, :3].T @ B[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))
    return 1000 * float(np.linalg.norm(A[:3, 3] - B[:3, 3])), float(angle)


@pytest.mark.parametrize("method", ["ours", "ours+"])
def test_plan_makes_the_simulated_pipelines_choices(simulated, method):
    """mug seed 0: given what the simulated robot knows, the plan chooses the grasp the
    simulated pipeline executed (ours+: by the same delivery-aware order) and its planned
    delivery pose of the object; with the grasp as the simulation holds it (`HeldGrasp`),
    its planned gripper pose too (the grasp as planned differs by the slip in the fingers,
    which the grasp execution sets: ours 13.4 mm / 11.8 deg, ours+ 8.4 mm / 13.0 deg with the
    finger centring of 70b5466). Where the executor backed the grasp off along its approach
    (to clear the table, `sim.grasp_execution.KinematicPlan`) or lifted a fingertip off the
    object before closing (``landing_retract_m``: ours+' grasp 72), the grasp as planned is
    not the one held, and only the plan given the held grasp must make the simulated
    delivery pose."""
    run = simulated["methods"][method]
    planned, held, sim = run["planned"], run["held"], run["sim"]
    assert planned.failure is None and planned.chosen == run["executed"]
    if method == "ours+":
        assert planned.record["grasp_choice"]["order_head"] == run["choice"]["order_head"]
    if run["shift_m"] == 0.0 and not run["lifted_off"]:  # held where planned (but the slip)
        mm, deg = _gap(planned.T_world_obj_delivery, sim.T_world_obj)
        upright = planned.record["orientation"].get("constraints", {}).get("upright")
        if upright is None or upright["limit"] - upright["value"] > 1.0:
            assert planned.record["orientation"]["level"] == sim.level
            assert mm < 1.0 and deg < 1.0, (mm, deg)
        # else the planned pose is within 1 degree of the upright limit (ours+ since the
        # landing retract: 24.8 of 25 degrees) and the grasp's slip in the fingers decides:
        # only the plan given the held grasp is compared
    assert held.chosen == run["executed"]
    for plan_T, sim_T in [
        (held.T_world_obj_delivery, sim.T_world_obj),
        (held.T_world_gripper_delivery, sim.T_world_gripper),
    ]:
        mm, deg = _gap(plan_T, sim_T)
        assert mm < 1.0 and deg < 1.0, (mm, deg)
    if method == "ours+":  # the pose search's own prediction, the same scene
        assert np.isclose(held.predicted_visibility, sim.visibility, atol=1e-6)
        assert np.isclose(held.predicted_reachability, sim.reachability, atol=1e-6)


def test_plan_command_writes_the_plan(perceived, tmp_path):
    """``plan --method ours+``: the receiver-first delivery pose, its grasp chosen for it."""
    frames, keypoints = perceived
    out = tmp_path / "plan"
    assert cli.main(["plan", "--frames", str(frames), "--receiver-keypoints", str(keypoints),
                     "--method", "ours+", "--out", str(out)]) == 0  # fmt: skip
    plan = json.loads((out / "plan.json").read_text())
    assert plan["method"] == "ours+" and plan["orientation_method"] == "receiver"
    assert plan["failure"] is None and plan["grasp_choice"]["evaluated"]
    assert plan["chosen"] == plan["grasp_choice"]["order_head"][0]
    pose = plan["orientation"]  # the search's own predicted shares are the plan's
    assert np.isclose(pose["visibility"], plan["predicted_visibility"], atol=1e-9)
    assert np.isclose(pose["reachability"], plan["predicted_reachability"], atol=1e-9)
    config = json.loads((out / "config.json").read_text())
    assert config["orientation"]["mode"] == "receiver"
    # the receiver's body (boxes round the keypoints) is kept clear of the object
    assert {"object_clearance", "gripper_clearance"} <= set(pose["constraints"])
    z = np.load(out / "plan.npz")
    assert z["T_world_gripper"].shape == (plan["n_grasps"], 4, 4)
    assert plan["order"][0] == int(z["order"][0])
    C = z["C"]
    assert np.all(np.diff(C[z["order"]]) <= 1e-12)  # ranked best first


def test_fused_cloud_input(perceived, tmp_path, capsys):
    """A fused cloud in place of frames (perceive's frames back-projected): its object grid
    agrees with the TSDF fusion's, and ``plan --cloud`` writes a plan."""
    from contacthandover.perception.grid import iou, surface_chamfer_voxels
    from contacthandover.perception.tsdf import fuse_object
    from contacthandover.plan.cloud import cloud_from_frames, cloud_grid
    from contacthandover.plan.frames import OBJECT_ID, rgbd_views

    frames_dir, keypoints = perceived
    frames = load_frames(frames_dir)
    cloud = cloud_from_frames(frames)
    grid, fused = cloud_grid(cloud), fuse_object(rgbd_views(frames.frames), OBJECT_ID)
    assert np.allclose(grid.T_world_grid, fused.T_world_grid)  # the same framing rule
    # the fusion's carving keeps a voxel wherever the surface may pass: thicker walls
    assert iou(grid.occupancy, fused.occupancy) > 0.55
    assert surface_chamfer_voxels(grid.occupancy, fused.occupancy) < 1.0
    path = tmp_path / "cloud.npz"
    np.savez(path, points_world=cloud.points_world, object_mask=cloud.object_mask,
             workspace_lo_world=frames.workspace_lo_world,
             workspace_hi_world=frames.workspace_hi_world)  # fmt: skip
    out = tmp_path / "plan"
    argv = ["plan", "--receiver-keypoints", str(keypoints), "--out", str(out)]
    assert cli.main([*argv, "--cloud", str(path)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["failure"] is None and plan["chosen"] is not None and plan["cluster_points"] > 0
    assert plan["cloud"] == str(path) and plan["frames"] is None
    bad = tmp_path / "bad"
    for extra, pattern in [
        ([], "give one of --frames DIR and --cloud FILE.npz"),
        (["--cloud", str(path), "--frames", str(frames_dir)], "give one of"),
        (["--cloud", str(tmp_path / "none.npz")], "no such file"),
    ]:
        assert cli.main(["plan", "--receiver-keypoints", str(keypoints), "--out", str(bad),
                         *extra]) == 2  # fmt: skip
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "\n" not in err and pattern in err, err
        assert not bad.exists()


def test_cloud_checks_one_line(tmp_path):
    from contacthandover.plan import check_cloud, load_cloud

    rng = np.random.default_rng(0)
    pts = rng.uniform([0.5, -0.05, 0.75], [0.6, 0.05, 0.85], (500, 3))
    assert check_cloud(pts).object_mask.all()
    nan = pts.copy()
    nan[3] = np.nan
    cases = [
        ((pts[:, :2],), "must be (N, 3) metres"),
        ((nan,), "1 non-finite points"),
        ((pts, np.ones(499, bool)), "does not match the 500 points"),
        ((pts, np.arange(500) < 10), "10 object points"),
        ((pts * 1000,), "not metres? millimetres"),
        ((pts, None, [0, 0, 0], None), "give both workspace"),
    ]
    for args, pattern in cases:
        with pytest.raises(InputError, match=re.escape(pattern)) as info:
            check_cloud(*args)
        assert "\n" not in str(info.value)
    np.savez(tmp_path / "nopoints.npz", xyz=pts)
    with pytest.raises(InputError, match="no 'points_world'"):
        load_cloud(tmp_path / "nopoints.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(InputError, match="not a readable npz"):
        load_cloud(tmp_path / "text.npz")
    np.savez(tmp_path / "mm.npz", points_world=pts * 1000)
    with pytest.raises(InputError, match=r"mm.npz: cloud's object spans"):
        load_cloud(tmp_path / "mm.npz")


def _frame(h=24, w=32, depth=0.8):
    mask = np.zeros((h, w), bool)
    mask[8:16, 10:20] = True
    K = np.array([[30.0, 0, w / 2], [0, 30.0, h / 2], [0, 0, 1]])
    return Frame(np.full((h, w), depth), K, np.eye(4), mask)


def test_frame_checks_one_line():
    good = _frame()
    assert len(check_frames([good, good]).frames) == 2
    cases = {
        "missing intrinsics": Frame(good.depth_m, None, np.eye(4), good.object_mask),
        "integers, not float metres": Frame(
            (good.depth_m * 1000).astype(np.uint16), good.K, np.eye(4), good.object_mask
        ),
        "not metres": Frame(good.depth_m * 1000.0, good.K, np.eye(4), good.object_mask),
        "does not match": Frame(good.depth_m, good.K, np.eye(4), good.object_mask[:-1]),
    }
    for pattern, bad in cases.items():
        with pytest.raises(InputError, match=pattern) as info:
            check_frames([good, bad])
        assert "\n" not in str(info.value)
    with pytest.raises(InputError, match="frames of different sizes: frame 1 is 40x30"):
        check_frames([good, _frame(30, 40)])
    empty = Frame(good.depth_m, good.K, np.eye(4), np.zeros_like(good.object_mask))
    with pytest.raises(InputError, match="shows the object"):
        check_frames([empty])


def test_npz_and_png_folder_formats(tmp_path):
    from PIL import Image

    f = _frame()
    arrays = {"depth_m": f.depth_m[None], "T_world_camera": np.eye(4)[None]}
    np.savez(tmp_path / "frames.npz", K=f.K, object_mask=f.object_mask[None], **arrays)
    loaded = load_frames(tmp_path)
    assert len(loaded.frames) == 1 and np.allclose(loaded.grasp.depth_m, 0.8)
    np.savez(tmp_path / "noK.npz", depth_m=f.depth_m[None], T_world_camera=np.eye(4)[None],
             object_mask=f.object_mask[None])  # fmt: skip
    with pytest.raises(InputError, match="missing intrinsics"):
        load_frames(tmp_path / "noK.npz")
    folder = tmp_path / "png"
    folder.mkdir()
    for i, (h, w) in enumerate([(24, 32), (24, 32)]):
        fr = _frame(h, w)
        Image.fromarray((fr.depth_m * 1000).astype(np.uint16)).save(folder / f"frame_{i}_depth.png")
        Image.fromarray(fr.object_mask.astype(np.uint8) * 255).save(folder / f"frame_{i}_mask.png")
        meta = {"K": fr.K.tolist(), "T_world_camera": np.eye(4).tolist(), "depth_scale_m": 0.001}
        (folder / f"frame_{i}.json").write_text(json.dumps(meta))
    assert np.allclose(load_frames(folder).frames[1].depth_m, 0.8)
    (folder / "frame_1.json").write_text(json.dumps({**meta, "depth_scale_m": None}))
    with pytest.raises(InputError, match="depth_scale_m"):
        load_frames(folder)


def test_keypoint_checks(tmp_path, capsys):
    kp = {
        "eyes": [2.0, 0.0, 1.6],
        "left_shoulder": [2.0, -0.2, 1.4],
        "right_shoulder": [2.0, 0.2, 1.4],
        "left_elbow": [2.0, -0.22, 1.1],
        "right_elbow": [1.95, 0.22, 1.1],
        "left_wrist": [2.0, -0.22, 0.85],
        "right_wrist": [1.8, 0.22, 0.88],
    }
    human = receiver_from_keypoints(kp)
    assert np.allclose(human.forward_world, [-1, 0, 0])  # right shoulder at +y: faces -x
    body = body_from_keypoints(kp)  # torso, head, four arm segments
    assert len(body.lo) == 6 and np.all(body.lo < body.hi)
    points = np.array(list(kp.values()))
    assert np.all(body.distance(points) == 0.0)  # every keypoint inside the body
    assert np.isclose(body.lo[0, 2], human.waist_height_m)  # the torso down to the waist
    assert body.distance(np.array([[1.4, 0.2, 1.1]]))[0] > 0.3  # half a metre in front
    assert np.isclose(human.height_m, 1.6 / 0.936)
    assert human.waist_height_m < human.shoulder_height_m
    with pytest.raises(InputError, match="'left_wrist' is missing"):
        receiver_from_keypoints({k: v for k, v in kp.items() if k != "left_wrist"})
    with pytest.raises(InputError, match="keypoints in metres"):
        receiver_from_keypoints({k: np.asarray(v) * 1000 for k, v in kp.items()})
    # the command: a bad input is one line, exit 2, and no output folder
    f = _frame()
    np.savez(tmp_path / "mm.npz", depth_m=(f.depth_m * 1000).astype(np.uint16)[None], K=f.K,
             T_world_camera=np.eye(4)[None], object_mask=f.object_mask[None])  # fmt: skip
    good_kp = tmp_path / "kp.json"
    good_kp.write_text(json.dumps(kp))
    out = tmp_path / "out"
    for frames, keypoints, pattern in [
        (tmp_path / "mm.npz", good_kp, "integers, not float metres"),
        (tmp_path / "nowhere", good_kp, "no such file or folder"),
        (tmp_path / "mm.npz", tmp_path / "none.json", "integers"),  # frames are checked first
    ]:
        argv = ["plan", "--frames", str(frames), "--receiver-keypoints", str(keypoints)]
        assert cli.main([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "\n" not in err and pattern in err, err
        assert not out.exists()
