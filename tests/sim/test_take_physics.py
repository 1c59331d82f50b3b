"""The receiver's MPL hand (`sim.receiver_hand`) and the take (`sim.take`): the scaled and
mirrored copies against `robot.hand`'s kinematics, the loaded hand's length, a box held in the
air by a constraint (the stand-in robot) taken and held, the failure reasons, and a
left-handed receiver's left hand at the left wrist."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover import assets
from contacthandover.errors import AssetError

BOX_HALF_M = (0.02, 0.02, 0.05)  # a 4 x 4 x 10 cm box ...
BOX_KG = 0.2  # ... of 0.2 kg
# The box in the (right) hand frame for a closed power grasp: its long axis across the palm
# (hand x), in front of the palm (hand -z) over the finger roots, the thumb on its near face.
P_HAND_BOX = np.array([0.02, -0.135, -0.044])


def _require_assets() -> None:
    try:
        assets.receiver_hand_mjcf()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")


@pytest.fixture(scope="module")
def right_world():
    _require_assets()
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None) as w:
        yield w


@pytest.fixture(scope="module")
def left_world():
    _require_assets()
    from contacthandover.human_model import ReceiverConfig
    from contacthandover.sim.config import WorldConfig
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None, config=WorldConfig(receiver=ReceiverConfig(hand="left"))) as w:
        yield w


def closing_angles(names) -> np.ndarray:
    """A simple power grasp from the ranges: fingers flexed at MCP 1.4 / PIP 1.5 / DIP 1.2
    rad (past contact: position targets the force limit stops), thumb opposed (ABD 1.3) and
    lightly flexed, wrist straight."""
    q = np.zeros(len(names))
    for k, n in enumerate(names):
        finger, _, joint = n.partition("_")
        if finger in ("index", "middle", "ring", "pinky"):
            q[k] = {"MCP": 1.4, "PIP": 1.5, "DIP": 1.2}.get(joint, 0.0)
        elif finger == "thumb":
            q[k] = {"ABD": 1.3, "MCP": 0.5, "PIP": 0.5, "DIP": 0.3}[joint]
    return q


def scaled_hand(world):
    """The hand model of the receiver-scaled MJCF copy the physics take loads."""
    from contacthandover.robot.hand import load_hand_model
    from contacthandover.sim.receiver_hand import hand_mjcf, receiver_hand_scale

    return load_hand_model(str(hand_mjcf(receiver_hand_scale(world.human.config))), 1.0)


def held_in_air(world, mass_kg: float, col: int, vis: int, centre_world):
    """A free body of these shapes at `centre_world` (friction as the hand's tests need),
    held there by a fixed constraint of at most 200 N; returns (body, constraint)."""
    c = world.client
    body = pb.createMultiBody(mass_kg, col, vis, list(centre_world), physicsClientId=c)
    pb.changeDynamics(body, -1, lateralFriction=1.0, spinningFriction=0.01, physicsClientId=c)
    cid = pb.createConstraint(
        body,
        -1,
        -1,
        -1,
        pb.JOINT_FIXED,
        [0, 0, 0],
        [0, 0, 0],
        list(centre_world),
        physicsClientId=c,
    )
    pb.changeConstraint(cid, maxForce=200.0, physicsClientId=c)
    return body, cid


def box_in_air(world, centre_world):
    """A free 4 x 4 x 10 cm, 0.2 kg box, upright, held at `centre_world` by a fixed
    constraint; returns (body, constraint)."""
    c = world.client
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=BOX_HALF_M, physicsClientId=c)
    vis = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=BOX_HALF_M, rgbaColor=[0.2, 0.4, 0.9, 1], physicsClientId=c
    )
    return held_in_air(world, BOX_KG, col, vis, centre_world)


def take_pose(box_world, side: str) -> np.ndarray:
    """T_world_hand for the grasp of `P_HAND_BOX` on an upright box, palm facing +x (the
    robot), thumb up: hand x = world z (left hand: -z, its thumb lies on -x), approach +x."""
    from contacthandover.transforms import make_T

    s = 1.0 if side == "right" else -1.0
    R = np.array([[0.0, 0.0, -1.0], [0.0, s, 0.0], [s, 0.0, 0.0]])
    return make_T(R, np.asarray(box_world, float) - R @ (P_HAND_BOX * [s, 1.0, 1.0]))


def _box_world(world, side: str) -> np.ndarray:
    """In front of the receiving shoulder, at about elbow height, within reach."""
    hm = world.human_model()
    sh = hm.shoulder_world
    return np.array([sh[0] + 0.38, sh[1] - 0.075 * (1 if side == "right" else -1), 1.05])


def _take_box(world, side: str, grip_squeeze: float | None = None):
    """Take the box in the air; ``grip_squeeze``: the fingers squeeze by this share of the
    wrap synergy from the release on (`execute_take`'s ``q_grip``)."""
    from contacthandover.metrics.take import squeezed_angles
    from contacthandover.sim.take import ConstraintGiver, execute_take

    c = world.client
    centre = _box_world(world, side)
    box, cid = box_in_air(world, centre)
    n_before = pb.getNumBodies(physicsClientId=c)
    try:
        model = scaled_hand(world)
        q = closing_angles(model.joint_names)
        q_grip = None
        if grip_squeeze is not None:
            q_grip = squeezed_angles(model, "wrap", q, grip_squeeze)
        out = execute_take(
            world,
            take_pose(centre, side),
            q,
            side=side,
            obj=box,
            giver=ConstraintGiver(c, cid),
            q_grip=q_grip,
        )
        assert pb.getNumBodies(physicsClientId=c) == n_before  # the hand is gone
        return out
    finally:
        pb.removeBody(box, physicsClientId=c)


# ----------------------------------------------------------------------------- the copies
def test_scaled_and_mirrored_copies_match_the_kinematics(tmp_path, monkeypatch):
    _require_assets()
    from contacthandover.robot.hand import load_hand_model
    from contacthandover.sim.receiver_hand import hand_mjcf, mpl_hand_length_m

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    src = assets.receiver_hand_mjcf()
    s = 0.93
    right, left = hand_mjcf(s, "right"), hand_mjcf(s, "left")
    for p in (right, left):
        assert tmp_path in p.parents and src.parent not in p.parents
    assert hand_mjcf(s, "left") == left  # cached
    q = np.random.default_rng(0).uniform(-0.5, 1.0, 22)
    ref = load_hand_model(str(src), s).forward_kinematics(q)
    np.testing.assert_allclose(
        load_hand_model(str(right), 1.0).forward_kinematics(q), ref, atol=1e-9
    )
    M = np.diag([-1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(
        load_hand_model(str(left), 1.0).forward_kinematics(q), M @ ref @ M, atol=1e-9
    )
    assert mpl_hand_length_m() == pytest.approx(0.186, abs=0.002)


def test_missing_hand_is_a_one_line_error_naming_the_download(tmp_path, monkeypatch):
    root = tmp_path / "assets"
    for rel in assets.REQUIRED_FILES:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("x\n")
    (root / "contactdb/meshes").mkdir(parents=True)
    monkeypatch.setenv(assets.ENV_VAR, str(root))
    with pytest.raises(AssetError) as info:
        assets.receiver_hand_mjcf()
    msg = str(info.value)
    assert "\n" not in msg and "contacthandover assets --download" in msg
    assert any("receiver hand" in label and s == "MISSING" for label, s in assets.check_assets())


# ----------------------------------------------------------------------------- loading
def test_loaded_hand_length_matches_the_scale(right_world):
    from contacthandover.human_model import ReceiverConfig
    from contacthandover.sim.receiver_hand import (
        ReceiverHand,
        mpl_hand_length_m,
        receiver_hand_length_m,
        receiver_hand_scale,
    )

    rx = ReceiverConfig()
    assert receiver_hand_length_m(rx) == pytest.approx(0.108 * 1.70)
    for scale in (receiver_hand_scale(rx), 0.85):
        with ReceiverHand.load(right_world, scale, "right") as hand:
            wanted = scale * mpl_hand_length_m()
            assert hand.length_m == pytest.approx(wanted, rel=0.01)
            assert hand.measure_length_m() == pytest.approx(hand.length_m, abs=1e-9)


def test_left_handed_receiver_gets_a_left_hand_at_the_left_wrist(left_world):
    from contacthandover.sim._pb import get_T_world_link
    from contacthandover.sim.receiver_hand import (
        ReceiverHand,
        figure_hand_links,
        receiver_hand_scale,
    )

    w, c = left_world, left_world.client
    hm = w.human_model()
    assert hm.hand == "left"
    colours = {s[1]: s[7] for s in pb.getVisualShapeData(w.human.body, physicsClientId=c)}
    fig_hand = figure_hand_links(w.human, "left")
    with ReceiverHand.load(w, receiver_hand_scale(w.config.receiver), "left") as hand:
        np.testing.assert_allclose(hand.wrist_world(), hm.wrist_world, atol=1e-4)
        assert hm.wrist_world @ hm.right_world < 0  # the left wrist
        T = hand.T_world_hand()
        thumb = get_T_world_link(hand.body, hand.link("thumb3"), c)[:3, 3]
        thumb_hand = T[:3, :3].T @ (thumb - T[:3, 3])
        assert thumb_hand[0] < -0.05  # a left hand: its thumb on -x
        assert thumb @ hm.forward_world > hm.wrist_world @ hm.forward_world  # thumb forward
        hidden = {s[1]: s[7][3] for s in pb.getVisualShapeData(w.human.body, physicsClientId=c)}
        assert all(hidden[k] == 0.0 for k in fig_hand if k in hidden)
    restored = {s[1]: s[7] for s in pb.getVisualShapeData(w.human.body, physicsClientId=c)}
    assert restored == colours


def test_near_pairs_only_switches_off_the_pairs_that_come_close(right_world):
    """`ReceiverHand.separate_from_figure`: mounted at the wrist the MPL overlaps the figure's
    forearm; loaded with ``near_pairs_only`` it touches it until the near pairs are switched
    off (a handful of the 6 x 47), then not; far from the figure nothing more is switched."""
    from contacthandover.sim.receiver_hand import ReceiverHand, receiver_hand_scale
    from contacthandover.transforms import make_T

    w, c = right_world, right_world.client
    state = pb.saveState(physicsClientId=c)
    scale = receiver_hand_scale(w.human.config)
    try:
        with ReceiverHand.load(w, scale, "right", near_pairs_only=True) as hand:
            pb.performCollisionDetection(physicsClientId=c)
            assert hand.figure_pair_contacts() > 0  # the check can fail
            n_links = hand.num_joints + 1
            n = hand.separate_from_figure()
            assert 0 < n < len(hand._figure_links) * n_links
            assert hand.separate_from_figure() == 0  # nothing new
            pb.performCollisionDetection(physicsClientId=c)
            assert hand.figure_pair_contacts() == 0
            hand.teleport(hand.T_world_hand() @ make_T(t=[0.0, 0.0, 2.0]))
            assert hand.separate_from_figure() == 0
        with ReceiverHand.load(w, scale, "right") as hand:  # the default: every pair off
            assert len(hand._pairs_off) == len(hand._figure_links) * (hand.num_joints + 1)
            pb.performCollisionDetection(physicsClientId=c)
            assert hand.figure_pair_contacts() == 0
        # the next hand gets the same id: PyBullet kept the pair settings past removeBody, so
        # `remove` has switched them back on, and this one touches the forearm again
        with ReceiverHand.load(w, scale, "right", near_pairs_only=True) as hand:
            pb.performCollisionDetection(physicsClientId=c)
            assert hand.figure_pair_contacts() > 0
    finally:
        pb.restoreState(state, physicsClientId=c)


# ----------------------------------------------------------------------------- the take
def test_box_in_the_air_is_taken_and_held(right_world):
    out = _take_box(right_world, "right")
    assert out.held, out
    assert out.failure is None and out.in_hand
    assert out.drift_m < 0.02 and out.drift_deg < 15.0
    assert not out.robot_contact_before_release and not out.person_contact
    assert [f.phase for f in out.frames] == ["start", "approached", "closed", "released", "end"]
    assert out.to_json()["held"] is True


def test_the_same_take_gives_the_same_answer(right_world):
    """Three takes of the same box from the same state (each with a new box and a new hand in
    the same world, as successive episodes and participants do) end in the same state to the
    bit: Bullet's overlapping pairs are kept in a fixed order during the take."""
    outs = [_take_box(right_world, "right") for _ in range(3)]
    for out in outs[1:]:
        assert (out.held, out.failure) == (outs[0].held, outs[0].failure)
        assert out.drift_m == outs[0].drift_m and out.drift_deg == outs[0].drift_deg


def test_grip_targets_act_from_the_release_on(right_world, monkeypatch):
    """``q_grip`` is commanded when the giver lets go, not before: the hand's commands, in
    order, are the open hand, the closing angles, then the grip, right before the release;
    without it nothing is commanded between closing and release. The gripping hand holds."""
    from contacthandover.sim import take as take_mod
    from contacthandover.sim.receiver_hand import ReceiverHand

    log: list = []
    command, release = ReceiverHand.command, take_mod.ConstraintGiver.release

    def logged_command(self, q, *args, **kwargs):
        log.append(("command", np.array(q, float)))
        return command(self, q, *args, **kwargs)

    def logged_release(self, *args, **kwargs):
        log.append(("release", None))
        return release(self, *args, **kwargs)

    monkeypatch.setattr(ReceiverHand, "command", logged_command)
    monkeypatch.setattr(take_mod.ConstraintGiver, "release", logged_release)
    plain_log = log = []
    _take_box(right_world, "right")
    grip_log = log = []
    grip = _take_box(right_world, "right", grip_squeeze=0.25)

    q_closed = closing_angles(scaled_hand(right_world).joint_names)

    def after_close(entries):
        k = next(
            i for i, (n, q) in enumerate(entries) if n == "command" and np.array_equal(q, q_closed)
        )
        return entries[k + 1 :]  # what follows the closing command

    plain, gripped = after_close(plain_log), after_close(grip_log)
    assert [n for n, _ in plain] == ["release"]
    assert [n for n, _ in gripped] == ["command", "release"]
    q_grip = gripped[0][1]
    assert np.all(q_grip >= q_closed) and q_grip.sum() > q_closed.sum() + 0.5
    assert grip.held, grip


def test_grip_targets_need_one_angle_per_hinge(right_world):
    from contacthandover.errors import InputError
    from contacthandover.sim.take import execute_take

    with pytest.raises(InputError, match="q_grip needs 22 angles"):
        execute_take(right_world, np.eye(4), np.zeros(22), obj=0, q_grip=np.zeros(3))


def test_left_hand_takes_the_mirrored_box(left_world):
    out = _take_box(left_world, "left")
    assert out.held, out
    assert out.drift_m < 0.02 and out.drift_deg < 15.0


def test_out_of_reach_and_colliding_approach_give_their_reason(right_world):
    from contacthandover.sim.take import ConstraintGiver, execute_take

    w, c = right_world, right_world.client
    q = closing_angles(scaled_hand(w).joint_names)
    hm = w.human_model()
    far = _box_world(w, "right") + np.array([0.6, 0.0, 0.0])
    # close to the chest: 10 cm back along the approach the hand is inside the torso
    chest = np.array([hm.shoulder_world[0] + 0.17, hm.shoulder_world[1] + 0.12, 1.05])
    cases = ((far, "unreachable", "shoulder"), (chest, "approach_collides", "person"))
    for centre, reason, word in cases:
        box, cid = box_in_air(w, centre)
        n_before = pb.getNumBodies(physicsClientId=c)
        try:
            out = execute_take(
                w, take_pose(centre, "right"), q, obj=box, giver=ConstraintGiver(c, cid)
            )
        finally:
            assert pb.getNumBodies(physicsClientId=c) == n_before
            pb.removeBody(box, physicsClientId=c)
        assert not out.held and out.failure == reason and word in out.detail, out
        assert out.frames == ()


def test_take_from_the_fetch_opens_retracts_and_records(grasped_mug):
    """The Fetch as giver: the mug it carries is taken by a palm-up hand from below (5 cm
    approach: the table is under it; reach not checked: the robot is at the table, 2 m from
    the receiver). Whatever the outcome, the gripper opened and retracted 10 cm along its
    approach axis, the frames are recorded and the hand is gone."""
    from contacthandover.sim.config import TakeConfig
    from contacthandover.sim.take import FAILURES, execute_take
    from contacthandover.transforms import make_T

    w, state, _ = grasped_mug
    c = w.client
    try:
        lo, hi = w.object_aabb()
        R = np.diag([1.0, -1.0, -1.0])  # palm up (hand -z = world +z), fingers along +y
        centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] + 0.02])
        T_world_hand = make_T(R, centre - R @ np.array([0.0, -0.15, -0.045]))
        model = scaled_hand(w)
        cfg = TakeConfig(approach_back_m=0.05, reach_margin_m=5.0)
        n_before = pb.getNumBodies(physicsClientId=c)
        out = execute_take(w, T_world_hand, closing_angles(model.joint_names), cfg)
        assert pb.getNumBodies(physicsClientId=c) == n_before
        assert out.failure is None or out.failure in FAILURES
        assert out.held == (out.failure is None)
        if out.robot_contact_before_release:
            assert out.failure == "robot_contact"
            assert "on the robot's" in out.detail and " N" in out.detail  # the first touch
        else:
            assert out.detail == ""
        closed, released = out.frames[2], out.frames[3]
        assert (closed.phase, released.phase) == ("closed", "released")
        T0, T1 = closed.T_world_gripper, released.T_world_gripper
        back = -(T1[:3, 3] - T0[:3, 3]) @ T0[:3, 0]  # along -x of gripper_link
        assert back == pytest.approx(cfg.retract_m, abs=0.01)
        assert w.fetch.gripper_opening_m() > 0.095  # both fingers open (0.05 m each)
    finally:
        w.restore_state(state)
        w.fetch.hold_position()


CYL_RADIUS_M, CYL_HEIGHT_M, CYL_KG = 0.02, 0.12, 0.2


def cylinder_in_air(world, centre_world):
    """A free upright cylinder (radius 2 cm, 12 cm tall, 0.2 kg) held at ``centre_world`` by a
    fixed constraint; returns (body, constraint, surface samples (S, 3), outward normals
    (S, 3), contacts: the side's upper half all around (K, 3)), world frame."""
    c = world.client
    col = pb.createCollisionShape(
        pb.GEOM_CYLINDER, radius=CYL_RADIUS_M, height=CYL_HEIGHT_M, physicsClientId=c
    )
    vis = pb.createVisualShape(
        pb.GEOM_CYLINDER,
        radius=CYL_RADIUS_M,
        length=CYL_HEIGHT_M,
        rgbaColor=[0.9, 0.5, 0.2, 1],
        physicsClientId=c,
    )
    body, cid = held_in_air(world, CYL_KG, col, vis, centre_world)
    step = 0.003
    n_phi = int(round(2 * np.pi * CYL_RADIUS_M / step))
    phi, z = np.meshgrid(
        np.arange(n_phi) * 2 * np.pi / n_phi,
        np.arange(-CYL_HEIGHT_M / 2 + step / 2, CYL_HEIGHT_M / 2, step),
    )
    n_side = np.stack([np.cos(phi), np.sin(phi), 0 * phi], -1).reshape(-1, 3)
    side = centre_world + CYL_RADIUS_M * n_side + np.c_[0 * z.ravel(), 0 * z.ravel(), z.ravel()]
    g = np.arange(-CYL_RADIUS_M + step / 2, CYL_RADIUS_M, step)
    disc = np.stack([a.ravel() for a in np.meshgrid(g, g)], 1)
    disc = disc[np.linalg.norm(disc, axis=1) < CYL_RADIUS_M - step / 3]
    caps = [centre_world + np.c_[disc, np.full(len(disc), s * CYL_HEIGHT_M / 2)] for s in (-1, 1)]
    pts = np.vstack([side, *caps])
    nrm = np.vstack([n_side, *[np.tile([0.0, 0.0, s], (len(disc), 1)) for s in (-1, 1)]])
    rel = side[:, 2] - centre_world[2]
    return body, cid, pts, nrm, side[(rel > 0.005) & (rel < 0.055)]


def test_upright_cylinder_with_free_contacts_is_found_taken_and_held(right_world):
    """Done-when case: the search (`metrics.take`) finds a hand pose on the upright cylinder's
    free upper half, and the physics take from that pose and its closing angles (as the take
    step executes it) holds it after the stand-in giver lets go."""
    from contacthandover.metrics.take import TakeSearchConfig, search_hand_pose
    from contacthandover.robot.hand import load_hand_model
    from contacthandover.sim.receiver_hand import hand_mjcf, receiver_hand_scale
    from contacthandover.sim.take import ConstraintGiver, execute_take
    from contacthandover.sim.take_scene import receiver_body_boxes

    w, c = right_world, right_world.client
    centre = _box_world(w, "right")
    body, cid, pts, nrm, contacts = cylinder_in_air(w, centre)
    n_before = pb.getNumBodies(physicsClientId=c)
    try:
        scale = receiver_hand_scale(w.human.config)
        model = load_hand_model(str(hand_mjcf(1.0)), scale)
        pose = search_hand_pose(
            contacts,
            pts,
            nrm,
            (),
            receiver_body_boxes(w, "right"),
            w.human_model(),
            model,
            TakeSearchConfig(scale_to_receiver=False),
        )
        assert pose.success and pose.coverage >= 0.5, pose.failure
        out = execute_take(
            w,
            pose.T_world_hand,
            pose.q,
            obj=body,
            giver=ConstraintGiver(c, cid),
        )
        assert pb.getNumBodies(physicsClientId=c) == n_before  # the hand is gone
    finally:
        pb.removeBody(body, physicsClientId=c)
    assert out.held, out
    assert out.failure is None and out.in_hand
    assert out.drift_m < 0.02 and out.drift_deg < 15.0
    assert not out.person_contact


def test_approach_path_along_a_given_way_in():
    """The path starts ``approach_back_m`` out along the given back direction (normalised)
    and ends at the take pose; without one it comes back along the palm normal (hand +z)."""
    from contacthandover.sim.config import TakeConfig
    from contacthandover.sim.take import approach_path

    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0.4, -0.1, 1.0]
    cfg = TakeConfig()
    back = np.array([0.0, 3.0, 4.0])  # not unit on purpose
    path = approach_path(T, cfg, back)
    assert np.allclose(path[0][:3, 3], T[:3, 3] + cfg.approach_back_m * back / 5.0)
    assert np.allclose(path[-1], T) and all(np.allclose(P[:3, :3], T[:3, :3]) for P in path)
    steps = np.diff([P[:3, 3] for P in path], axis=0)
    assert np.allclose(np.linalg.norm(steps, axis=1), cfg.approach_back_m / (len(path) - 1))
    default = approach_path(T, cfg)
    assert np.allclose(default[0][:3, 3], T[:3, 3] + cfg.approach_back_m * T[:3, 2])
    assert np.allclose(approach_path(T, cfg, np.full(3, np.nan))[0], default[0])  # NaN: default


def test_touch_is_penetrating_or_pressing_not_near():
    from contacthandover.sim.receiver_hand import is_touch

    assert is_touch(-1e-5, 0.0) and is_touch(0.0015, 0.2)
    assert not is_touch(0.0015, 0.0) and not is_touch(0.0, 0.0)


def test_first_touch_ignores_a_box_near_the_hand_and_finds_one_inside_it(right_world):
    """A static box 0.3 mm from the hand gives a Bullet contact point inside its margin with
    no force (what the take once counted as touching the robot); pushed 0.5 mm into the hand
    it is a touch, with the hand link named."""
    from contacthandover.sim.receiver_hand import ReceiverHand, receiver_hand_scale

    w, c = right_world, right_world.client
    hand = ReceiverHand.load(w, receiver_hand_scale(w.human.config), "right")
    half = [0.05, 0.05, 0.05]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
    lo, hi = (np.asarray(v) for v in pb.getAABB(hand.body, -1, physicsClientId=c))
    start = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.1])
    box = pb.createMultiBody(0.0, col, -1, list(start), physicsClientId=c)
    try:

        def gap_to(target_m: float) -> None:
            pts = pb.getClosestPoints(hand.body, box, 1.0, physicsClientId=c)
            d = min(p[8] for p in pts)
            pos = np.asarray(pb.getBasePositionAndOrientation(box, physicsClientId=c)[0])
            pos[2] -= d - target_m
            pb.resetBasePositionAndOrientation(box, list(pos), [0, 0, 0, 1], physicsClientId=c)
            pb.performCollisionDetection(physicsClientId=c)

        gap_to(0.0003)
        assert hand.contacts(box) > 0  # Bullet reports the near box ...
        assert hand.first_touch(box) is None  # ... which does not touch
        gap_to(-0.0005)
        touch = hand.first_touch(box)
        assert touch is not None and touch[2] < 0.0
        assert touch[0] in hand.links or touch[0] == "base"
    finally:
        pb.removeBody(box, physicsClientId=c)
        hand.remove()
