"""The receiver-hand grasp search (`metrics.take`, `metrics.hand_surface`) and the hand's
surface samples and synergies (`robot.hand`), on hand-built scenes: a vertical cylinder
(radius 2 cm, 12 cm tall) held at its bottom by the Fetch gripper in front of a standing
receiver. No simulator. Each geometric stage is checked against an independent computation
(the cylinder's analytic distance, a KD-tree, sampled box faces).

``python tests/metrics/test_take.py [out.png]`` draws the graspable case (default
/tmp/take_cylinder.png): hand samples blue, covered contacts green, missed ones red."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from contacthandover.assets import asset_path
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.metrics import hand_surface as hs
from contacthandover.metrics import take
from contacthandover.robot import hand as mpl
from contacthandover.robot.boxes import OrientedBox
from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes
from contacthandover.voxelgrid import frame_cube, surface_of

RADIUS, HEIGHT = 0.02, 0.12
CENTRE = np.array([0.40, -0.15, 1.10])  # 0.5 m from the right shoulder, in front of it
GRIP_DZ = -0.045  # the gripper holds the bottom: its fingers span z in CENTRE + [-5.8, -3.2] cm


def receiver() -> HumanModel:
    """A standing receiver facing +x, right shoulder at (0, -0.2, 1.4), arm 0.31 + 0.25 m."""
    sh = np.array([0.0, -0.2, 1.40])
    return HumanModel(
        T_world_base=np.eye(4),
        height_m=1.7,
        mass_kg=70.0,
        shoulder_world=sh,
        elbow_world=sh - [0, 0, 0.31],
        wrist_world=sh - [0, 0, 0.56],
        hand_world=sh - [0, 0, 0.65],
        eye_world=np.array([0.05, 0.0, 1.6]),
        waist_height_m=0.9,
        shoulder_height_m=1.4,
        upper_arm_m=0.31,
        forearm_m=0.25,
        hand_m=0.19,
        upper_arm_kg=2.0,
        forearm_kg=1.2,
        hand_kg=0.4,
        forward_world=np.array([1.0, 0, 0]),
        right_world=np.array([0, -1.0, 0]),
    )


def body_boxes() -> list[OrientedBox]:
    """Torso and head of the receiver (the reaching arm left out)."""
    out = []
    for centre, half in (((0, 0, 1.15), (0.11, 0.19, 0.3)), ((0, 0, 1.62), (0.1, 0.09, 0.12))):
        T = np.eye(4)
        T[:3, 3] = centre
        out.append(OrientedBox(T, np.array(half)))
    return out


def cylinder(centre: np.ndarray, spacing: float = 0.003):
    """Surface samples (S, 3), outward normals (S, 3) of the cylinder; the first n_side are
    on its side."""
    n_phi = int(round(2 * np.pi * RADIUS / spacing))
    P, Z = np.meshgrid(
        np.arange(n_phi) * 2 * np.pi / n_phi,
        np.arange(-HEIGHT / 2 + spacing / 2, HEIGHT / 2, spacing),
    )
    side_n = np.stack([np.cos(P), np.sin(P), 0 * P], -1).reshape(-1, 3)
    side = centre + RADIUS * side_n + np.stack([0 * P, 0 * P, Z], -1).reshape(-1, 3)
    g = np.arange(-RADIUS + spacing / 2, RADIUS, spacing)
    disc = np.stack([a.ravel() for a in np.meshgrid(g, g)], 1)
    disc = disc[np.linalg.norm(disc, axis=1) < RADIUS - spacing / 3]
    caps = [centre + np.c_[disc, np.full(len(disc), s * HEIGHT / 2)] for s in (-1, 1)]
    caps_n = [np.tile([0.0, 0.0, s], (len(disc), 1)) for s in (-1, 1)]
    return np.vstack([side, *caps]), np.vstack([side_n, *caps_n]), len(side)


def cylinder_distance(p: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Exact signed distance to the cylinder (negative inside)."""
    rr = np.linalg.norm(p[..., :2] - centre[:2], axis=-1) - RADIUS
    zz = np.abs(p[..., 2] - centre[2]) - HEIGHT / 2
    inside = np.maximum(rr, zz)
    return np.where(inside < 0, inside, np.hypot(np.maximum(rr, 0), np.maximum(zz, 0)))


def gripper(centre: np.ndarray):
    """Robot boxes (gripper palm and fingers, an arm link behind) and the closing volume of a
    Fetch gripper holding the cylinder's bottom from the robot's side (+x), fingers pointing
    at the receiver."""
    T = np.eye(4)
    T[:3, :3] = [[-1, 0, 0], [0, 1, 0], [0, 0, -1]]
    T[:3, 3] = centre + [0, 0, GRIP_DZ]
    width = np.array([2 * RADIUS])
    boxes = pose_gripper_boxes(T[None], width).world_boxes(0)
    arm = np.eye(4)
    arm[:3, 3] = T[:3, 3] + [0.26, 0, 0]
    boxes.append(OrientedBox(arm, np.array([0.08, 0.045, 0.045])))
    return boxes, pose_closing_volumes(T[None], width).world_boxes(0)


@pytest.fixture(scope="module")
def hand() -> mpl.HandModel:
    return mpl.load_hand_model(str(asset_path("mpl_hand/MPL.xml")), 1.0)


@pytest.fixture(scope="module")
def scene():
    pts, nrm, n_side = cylinder(CENTRE)
    rel = pts[:n_side, 2] - CENTRE[2]
    robot, volumes = gripper(CENTRE)
    return {
        "pts": pts,
        "nrm": nrm,
        "band": pts[:n_side][(rel > 0.005) & (rel < 0.055)],  # upper half, all around
        "under": pts[:n_side][np.abs(rel - GRIP_DZ) <= 0.013],  # between the fingers
        "robot": robot,
        "volumes": volumes,
    }


def search(scene, contacts, hand, **kw) -> take.HandPose:
    return take.search_hand_pose(
        contacts,
        scene["pts"],
        scene["nrm"],
        scene["robot"],
        body_boxes(),
        kw.pop("human", None) or receiver(),
        hand,
        take.TakeSearchConfig(**kw),
        scene["volumes"],
    )


# ----------------------------------------------------------------- robot.hand additions


def test_surface_samples_follow_the_links(hand):
    s = mpl.hand_surface_points(hand, 16)
    assert s is mpl.hand_surface_points(hand, 16)  # cached
    assert s.points_link.shape == s.normals_link.shape == (len(s), 3)
    assert set(np.unique(s.link)) == {i for i, ln in enumerate(hand.links) if ln.mesh_file}
    rng = np.random.default_rng(1)
    q = rng.uniform(hand.lower, hand.upper)
    T = hand.forward_kinematics(q)
    ref = np.array(
        [T[k, :3, :3] @ p + T[k, :3, 3] for k, p in zip(s.link, s.points_link, strict=True)]
    )
    np.testing.assert_allclose(mpl.points_at(hand, q, s), ref, atol=1e-12)
    half = mpl.load_hand_model(str(hand.mjcf_path), 0.5)
    np.testing.assert_allclose(mpl.hand_surface_points(half, 16).points_link, 0.5 * s.points_link)


def test_synergies_stay_in_range_and_do_what_they_say(hand):
    palm = mpl.palm_frame(hand)
    J = {n: i for i, n in enumerate(hand.joint_names)}
    for kind in mpl.GRASP_KINDS:
        q = mpl.grasp_q(hand, kind, np.linspace(0, 1, 11))
        assert np.all(q >= hand.lower - 1e-12) and np.all(q <= hand.upper + 1e-12), kind
        assert np.all(q[:, :3] == 0.0)  # wrist joints stay
    wrap = mpl.grasp_synergy(hand, "wrap")
    for f in ("index", "middle", "ring", "pinky"):
        for k in ("MCP", "PIP", "DIP"):
            assert wrap.q_closed[J[f"{f}_{k}"]] == hand.upper[J[f"{f}_{k}"]]
    pinch = mpl.grasp_synergy(hand, "pinch").q_closed
    pads = hand.site_points(pinch, ("thumb_distal", "index_distal", "middle_distal"))
    assert np.linalg.norm(pads[0] - pads[1:].mean(0)) < mpl.PINCH_GAP_M
    assert (pads.mean(0) - palm.point_hand) @ palm.normal_hand > 0.03  # tips, not a fist
    hook = mpl.grasp_synergy(hand, "hook").q_closed
    assert hook[J["index_MCP"]] == 0 and np.all(
        hook[[J[f"thumb_{k}"] for k in ("ABD", "MCP")]] == 0
    )
    assert hook[J["middle_PIP"]] == hand.upper[J["middle_PIP"]]
    per_chain = mpl.grasp_q(hand, "wrap", np.array([1.0, 0, 0, 0, 0]), per_chain=True)
    assert per_chain[J["thumb_PIP"]] > 0 and per_chain[J["index_PIP"]] == 0


def test_palm_frame_and_hand_length(hand):
    palm = mpl.palm_frame(hand)
    assert palm.normal_hand @ [0, 0, -1] > np.cos(np.radians(10))  # the palm side faces -z
    s = mpl.hand_surface_points(hand, 48)
    on_palm = mpl.points_at(hand, np.zeros(22), s)[s.link == hand.link_index("palm")]
    assert np.linalg.norm(on_palm - palm.point_hand, axis=1).min() < 0.004
    np.testing.assert_allclose(palm.T_hand_palm[:3, 2], palm.normal_hand)
    length = mpl.hand_length_m(hand)
    assert 0.17 < length < 0.21
    scale = mpl.hand_scale_for(str(hand.mjcf_path), 0.2)
    assert mpl.hand_length_m(mpl.load_hand_model(str(hand.mjcf_path), scale)) == pytest.approx(0.2)


# ----------------------------------------------------------------- geometry stages


def test_object_field_matches_the_cylinders_distance():
    pts, nrm, _ = cylinder(CENTRE)
    field = hs.build_object_field(pts, nrm, 0.003, 0.02)
    q = np.random.default_rng(0).random((20000, 3)) * 0.24 + CENTRE - 0.12
    exact = cylinder_distance(q, CENTRE)
    got = field.distance(q)
    near = np.abs(exact) < 0.01
    err = np.abs(got[near] - exact[near])
    assert err.mean() < 0.0015 and np.percentile(err, 95) < 0.003
    far = np.abs(exact) > 0.006
    assert np.all(np.sign(got[far]) == np.sign(exact[far]))
    assert np.all(got[exact > 0.03] <= exact[exact > 0.03] + 0.003)  # never overshoots far out


def test_box_clearance_and_coverage_against_brute_force():
    rng = np.random.default_rng(2)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R * np.sign(np.linalg.det(R)), rng.normal(size=3) * 0.02
    box = OrientedBox(T, np.array([0.03, 0.02, 0.01]))
    pts = rng.normal(size=(4, 300, 3)) * 0.04
    got = hs.box_clearance(pts, [box], np.zeros((4, 3)), 1.0)
    u, v = (a.ravel() for a in np.meshgrid(np.linspace(-1, 1, 81), np.linspace(-1, 1, 81)))
    faces = []
    for ax in range(3):
        for sign in (-1.0, 1.0):
            f = np.zeros((u.size, 3))
            f[:, ax], f[:, [k for k in range(3) if k != ax]] = sign, np.c_[u, v]
            faces.append(f)
    on_box = (np.concatenate(faces) * box.half_extents_m) @ T[:3, :3].T + T[:3, 3]
    d = cKDTree(on_box).query(pts.reshape(-1, 3))[0]
    signed = np.where(box.contains(pts.reshape(-1, 3)), -d, d).reshape(4, 300)
    np.testing.assert_allclose(got, signed.min(1), atol=1e-3)
    contacts = rng.normal(size=(50, 3)) * 0.03
    cov = hs.covered(pts, np.ones((4, 300), bool), contacts, 0.01)
    ref = np.stack([cKDTree(p).query(contacts)[0] <= 0.01 for p in pts])
    assert np.array_equal(cov, ref)


def test_failure_reason_order():
    yes, no = np.array([True, True]), np.array([False, False])
    cov = np.array([0.7, 0.2])
    assert take.take_failure_reason(0, 1.0, yes, yes, yes, cov) == "no_contacts"
    assert take.take_failure_reason(10, 0.1, no, yes, yes, cov) == "out_of_reach"
    assert take.take_failure_reason(10, 0.3, yes, yes, yes, cov) == "contacts_blocked"
    assert take.take_failure_reason(10, 1.0, yes, no, yes, cov) == "contacts_blocked"
    assert take.take_failure_reason(10, 1.0, yes, no, yes, 0.1 * cov) == "no_hand_pose"
    assert take.take_failure_reason(10, 1.0, yes, yes, no, cov) == "no_hand_pose"


# ----------------------------------------------------------------- the search


def test_band_on_the_upper_half_is_graspable(scene, hand):
    pose = search(scene, scene["band"], hand)
    assert pose.success and pose.failure is None, pose.failure
    assert pose.coverage >= 0.5 and pose.reach_ok and pose.robot_clearance_m > 0
    kit = hs.hand_kit(mpl.load_hand_model(str(hand.mjcf_path), pose.hand_scale))
    T = pose.T_world_hand
    palm, normal = T[:3, :3] @ kit.palm_point + T[:3, 3], T[:3, :3] @ kit.palm_normal
    to_axis = np.r_[CENTRE[:2] - palm[:2], 0.0]
    # the palm faces the cylinder (a wrap that seats a thin rod at the finger roots sees its
    # axis up to about 70 degrees off the palm normal)
    assert normal @ to_axis / np.linalg.norm(to_axis) > 0.3
    pts = take.hand_points_world(pose, hand, 24)
    assert cylinder_distance(pts, CENTRE).min() > -0.006  # no finger through the object
    dense = take.hand_points_world(pose, hand, 128)  # the measure's own density, sampled anew
    covered = cKDTree(dense).query(scene["band"])[0] <= 0.01
    assert covered.mean() == pytest.approx(pose.coverage, abs=0.02)
    assert np.all(pose.q >= hand.lower - 1e-9) and np.all(pose.q <= hand.upper + 1e-9)
    assert take.graspable_share([pose]) == 1.0
    assert len(pose.candidate_scores) == len(pose.candidate_coverage) >= 24
    assert pose.to_json()["kind"] == pose.kind


def test_contacts_under_the_gripper_are_blocked(scene, hand):
    pose = search(scene, scene["under"], hand)
    assert not pose.success and pose.failure == "contacts_blocked"


def test_cylinder_far_from_the_shoulder_is_out_of_reach(hand):
    far = np.array([0.0, -0.2, 1.4]) + [1.2, 0.0, -0.1]
    pts, nrm, n_side = cylinder(far)
    robot, volumes = gripper(far)
    band = pts[:n_side][np.abs(pts[:n_side, 2] - far[2] - 0.03) < 0.025]
    pose = take.search_hand_pose(band, pts, nrm, robot, body_boxes(), receiver(), hand)
    assert not pose.success and pose.failure == "out_of_reach" and not pose.reach_ok


def test_left_handed_receiver_mirrors_the_hand(scene, hand):
    flip = np.diag([1.0, -1.0, 1.0])
    h = receiver()
    left = HumanModel(
        **{
            **h.__dict__,
            "shoulder_world": flip @ h.shoulder_world,
            "right_world": flip @ h.right_world,
            "hand": "left",
        }
    )
    mirrored = {**scene}
    mirrored["pts"], mirrored["nrm"] = scene["pts"] @ flip, scene["nrm"] @ flip
    mirrored["robot"], mirrored["volumes"] = gripper(flip @ CENTRE)
    pose = search(mirrored, scene["band"] @ flip, hand, human=left)
    assert pose.mirrored and pose.success and pose.coverage >= 0.5


def cylinder_maps(n_maps: int, per_map: int, seed: int = 0):
    """Contact maps on a 64^3 voxel grid of the cylinder (object frame at its centre): each
    the ``per_map`` surface voxels nearest a random side voxel of its upper two thirds."""
    frame = frame_cube(np.array([[-RADIUS, -RADIUS, -HEIGHT / 2], [RADIUS, RADIUS, HEIGHT / 2]]))
    cen = frame.centres()
    solid = (np.hypot(cen[..., 0], cen[..., 1]) <= RADIUS) & (np.abs(cen[..., 2]) <= HEIGHT / 2)
    idx = np.argwhere(surface_of(solid))
    p = frame.indices_to_points(idx)
    tree, rng = cKDTree(p), np.random.default_rng(seed)
    side = np.flatnonzero((p[:, 2] > -0.01) & (p[:, 2] < HEIGHT / 2 - 0.01))
    labels = np.zeros((n_maps, *solid.shape), np.uint8)
    for k in range(n_maps):
        labels[k][tuple(idx[tree.query(p[rng.choice(side)], k=per_map)[1]].T)] = 1
    return labels, frame, solid


def test_all_maps_share_the_work_and_an_empty_map_is_a_failure(hand):
    labels, frame, solid = cylinder_maps(50, 300)
    T = np.eye(4)
    T[:3, 3] = CENTRE
    robot, volumes = gripper(CENTRE)
    args = (frame, T, solid, robot, body_boxes(), receiver(), hand, None, volumes)
    take.search_all_maps(labels[:1], *args)  # warm the per-process caches (hand kit)
    # its time is a benchmark figure (the take_search stage of benchmarks/profile_sweep.py),
    # not an assertion: a loaded machine would fail it
    poses = take.search_all_maps(labels, *args)
    assert len(poses) == 50 and all(p.n_contacts == 300 for p in poses)
    assert all(p.failure in (None, *take.TAKE_FAILURES) for p in poses)
    assert take.graspable_share(poses) >= 0.5
    again = take.search_all_maps(labels[3:4], *args)[0]
    assert again.success == poses[3].success and again.coverage == pytest.approx(poses[3].coverage)
    empty = labels[:2].copy()
    empty[1] = 0
    out = take.search_all_maps(empty, *args)
    assert out[1].failure == "no_contacts" and not out[1].success and out[1].kind is None
    assert take.graspable_share(out) == pytest.approx(0.5 * out[0].success)
    with pytest.raises(Exception, match="zero participant maps"):
        take.graspable_share([])


def _draw(path: str) -> None:  # pragma: no cover - a picture for people
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hand = mpl.load_hand_model(str(asset_path("mpl_hand/MPL.xml")), 1.0)
    pts, nrm, n_side = cylinder(CENTRE)
    rel = pts[:n_side, 2] - CENTRE[2]
    band = pts[:n_side][(rel > 0.005) & (rel < 0.055)]
    robot, volumes = gripper(CENTRE)
    pose = take.search_hand_pose(
        band, pts, nrm, robot, body_boxes(), receiver(), hand, None, volumes
    )
    samples = take.hand_points_world(pose, hand, 24)
    cov = cKDTree(samples).query(band)[0] <= 0.01
    fig = plt.figure(figsize=(16, 5.5))
    for i, (el, az) in enumerate([(20, -60), (0, 0), (89.9, -90)]):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        ax.scatter(*pts[::3].T, s=1, c="0.75", alpha=0.3)
        ax.scatter(*band[cov].T, s=3, c="g")
        ax.scatter(*band[~cov].T, s=3, c="r")
        ax.scatter(*samples.T, s=2, c="b", alpha=0.5)
        ax.set_xlim(CENTRE[0] - 0.13, CENTRE[0] + 0.13)
        ax.set_ylim(CENTRE[1] - 0.13, CENTRE[1] + 0.13)
        ax.set_zlim(CENTRE[2] - 0.13, CENTRE[2] + 0.13)
        ax.view_init(el, az)
        ax.set_box_aspect((1, 1, 1))
    fig.suptitle(f"{pose.kind}: coverage {pose.coverage:.2f}, success {pose.success}")
    fig.savefig(path, dpi=75)


if __name__ == "__main__":  # pragma: no cover
    _draw(sys.argv[1] if len(sys.argv) > 1 else "/tmp/take_cylinder.png")


# ----------------------------------------------------------------- the hold check


def test_closure_quality_on_analytic_contact_sets():
    """Closure of outward normals: a full ring about z leaves only sliding along z (about
    0); the ring with both caps encloses (positive); a half ring lets it slide out at its
    edges (about 0), a third of a ring lets it leave (-cos 60 deg); a palm on one face only
    is -1 in the direction away from it; no contact is -1."""
    phi = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.c_[np.cos(phi), np.sin(phi), 0 * phi]
    assert take.closure_quality(ring) == pytest.approx(0.0, abs=0.1)
    caps = np.vstack([ring, [[0, 0, 1.0], [0, 0, -1.0]]])
    assert take.closure_quality(caps) > 0.3
    half = ring[np.cos(phi) >= -1e-9]  # a half wrap: pulled toward -x it slides at the edges
    assert take.closure_quality(half) == pytest.approx(0.0, abs=0.1)
    arc = ring[np.cos(phi) >= 0.5]  # fingers on a third of the ring: -x frees it by -cos 60
    assert take.closure_quality(arc) == pytest.approx(-0.5, abs=0.1)
    assert take.closure_quality(np.tile([0, 0, 1.0], (10, 1))) == pytest.approx(-1.0, abs=0.01)
    assert take.closure_quality(np.zeros((0, 3))) == -1.0
    # brute force over a dense sphere agrees with the 200-direction lattice within its spacing
    rng = np.random.default_rng(1)
    for _ in range(5):
        n = rng.normal(size=(int(rng.integers(2, 12)), 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        d = rng.normal(size=(20000, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        exact = (n @ d.T).max(0).min()
        assert take.closure_quality(n) == pytest.approx(exact, abs=0.15)


def test_executed_pose_wraps_the_band_and_passes_the_hold_check(scene, hand):
    """With the optional checks on (off by default, docs/take.md), the pose the physics take
    would execute on the band is valid, 5 mm clear of the robot, and its closed hand encloses
    the cylinder at least as a wrap does (closure about 0 or better: only sliding along the
    axis is left to friction); the open hand at the same pose does not."""
    s = take.take_scene(
        scene["pts"],
        scene["nrm"],
        scene["robot"],
        body_boxes(),
        receiver(),
        hand,
        take.TakeSearchConfig(check_hold=True, exec_clearance_m=0.005),
        scene["volumes"],
    )
    pose = take.executable_pose(s, scene["band"])
    assert pose.success, pose.failure
    # the closed hand keeps the executed pose's gap to the robot's boxes (dense samples)
    pts = take.hand_points_world(pose, hand, 24)
    gaps = [hs.box_clearance(pts[None], [b], pts.mean(0)[None], 1.0)[0] for b in scene["robot"]]
    assert min(gaps) > 0.5 * s.config.exec_clearance_m
    assert take.pose_closure(s, pose) >= s.config.min_closure
    # the same hand held with its palm against the side only (fingers open) does not enclose
    open_hand = dataclasses.replace(pose, q=np.zeros_like(pose.q))
    assert take.pose_closure(s, open_hand) < s.config.min_closure


def test_squeezed_angles_press_on_only_the_flexion_hinges(hand):
    syn = mpl.grasp_synergy(hand, "wrap")
    q = syn.q_at(np.full(22, 0.4))
    out = take.squeezed_angles(hand, "wrap", q, 0.15)
    flex = np.array([not (n.endswith("_ABD") or n.startswith("wrist")) for n in hand.joint_names])
    want = hand.clip(q + 0.15 * (syn.q_closed - syn.q_open))
    assert np.allclose(out[flex], want[flex]) and np.array_equal(out[~flex], q[~flex])
    assert np.all(out >= hand.lower - 1e-12) and np.all(out <= hand.upper + 1e-12)
    assert np.array_equal(take.squeezed_angles(hand, "wrap", q, 0.0), q)
    assert (np.abs(out - q)[flex] > 0).any()


def test_executed_checks_cascade():
    from contacthandover.pipeline.take_step import _executable_tries

    off = take.TakeSearchConfig()
    assert _executable_tries(off) == [("path", False, 0.0)]
    on = take.TakeSearchConfig(check_hold=True, exec_clearance_m=0.005)
    assert [t[0] for t in _executable_tries(on)] == ["path+gap+hold", "path+gap", "path"]


def test_an_excluded_candidate_gives_way_to_the_next(scene, hand):
    """`search_maps(exclude=...)`: the best pose's candidate, excluded (its way in found
    blocked), is never chosen again; the next pose is a different, still valid candidate
    that scores no better than the first (it was ranked below it)."""
    s = take.take_scene(
        scene["pts"], scene["nrm"], scene["robot"], body_boxes(), receiver(), hand,
        take.TakeSearchConfig(), scene["volumes"],
    )  # fmt: skip
    first = take.search_maps(s, [scene["band"]])[0]
    assert first.success and first.candidate_key >= 0
    blocked = [first.candidate_key]
    second = take.search_maps(s, [scene["band"]], exclude=blocked)[0]
    assert second.success and second.candidate_key not in blocked
    assert not np.allclose(second.T_world_hand, first.T_world_hand)
    assert second.coverage <= first.coverage + 0.05  # the measure of the finalists can reorder
    again = take.executable_pose(s, scene["band"], exclude=[*blocked, second.candidate_key])
    assert again.candidate_key not in (first.candidate_key, second.candidate_key)
    # every candidate of the map excluded: nothing valid is left
    every = take._map_request(s, scene["band"]).keys
    assert not take.search_maps(s, [scene["band"]], exclude=every)[0].success


def test_a_blocked_way_in_tries_the_next_pose(scene, hand):
    """`take_step.execute_ways_in`: an outcome ``approach_collides`` makes the step execute
    the participant's next pose (a different candidate), up to ``take.way_ins`` poses; any
    other outcome, or way_ins = 1, stops at the first."""
    from types import SimpleNamespace

    from contacthandover.pipeline.take_step import execute_ways_in

    s = take.take_scene(
        scene["pts"], scene["nrm"], scene["robot"], body_boxes(), receiver(), hand,
        take.TakeSearchConfig(), scene["volumes"],
    )  # fmt: skip
    first = take.executable_pose(s, scene["band"])
    executed = []

    def execute(ep, pose, observer):  # the first two ways in are blocked
        executed.append(pose.candidate_key)
        failure = "approach_collides" if len(executed) <= 2 else None
        return SimpleNamespace(failure=failure, held=failure is None)

    def episode(n):
        return SimpleNamespace(config=SimpleNamespace(take=SimpleNamespace(way_ins=n)))

    pose, out, tried = execute_ways_in(episode(4), first, s, scene["band"], execute=execute)
    assert (
        tried == 3 and out.held and len(set(executed)) == 3 and executed[0] == first.candidate_key
    )
    assert pose.candidate_key == executed[-1] and pose.success
    executed.clear()
    pose, out, tried = execute_ways_in(episode(1), first, s, scene["band"], execute=execute)
    assert tried == 1 and out.failure == "approach_collides" and pose is first


def test_way_ins_is_checked():
    from contacthandover.config import TakeReadingConfig

    assert TakeReadingConfig().way_ins == 1 and TakeReadingConfig(way_ins=4).way_ins == 4
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(InputError, match="take.way_ins"):
            TakeReadingConfig(way_ins=bad)


def test_the_executed_way_in_is_clear_along_the_direction_it_records(scene, hand):
    """A box placed behind the band's executed pose, on its palm normal, blocks the straight
    way in; with three ways in (`approach_directions`) the executed pose still has one, and
    the open hand swept along its recorded `approach_back_world` stays out of every box, to
    within the samples' spacing (checked point by point with other samples and the boxes'
    own `contains`, not the search's clearance)."""
    kw = dict(approach_dirs=1)
    s1 = take.take_scene(
        scene["pts"], scene["nrm"], scene["robot"], body_boxes(), receiver(), hand,
        take.TakeSearchConfig(**kw), scene["volumes"],
    )  # fmt: skip
    first = take.executable_pose(s1, scene["band"])
    assert first.success
    back = first.T_world_hand[:3, 2]
    assert np.allclose(first.approach_back_world, back)
    T = np.eye(4)
    T[:3, 3] = first.T_world_hand[:3, 3] + 0.09 * back
    blocker = OrientedBox(T, np.array([0.04, 0.04, 0.04]))
    s3 = take.take_scene(
        scene["pts"], scene["nrm"], scene["robot"], [*body_boxes(), blocker], receiver(), hand,
        take.TakeSearchConfig(approach_dirs=3), scene["volumes"],
    )  # fmt: skip
    pose = take.executable_pose(s3, scene["band"])
    assert pose.success and np.all(np.isfinite(pose.approach_back_world))
    # the same pose, come at from another side (the straight way in is blocked)
    assert np.allclose(pose.T_world_hand, first.T_world_hand)
    assert not np.allclose(pose.approach_back_world, back)
    # with one way in, a pose is executable only with its way in checked and recorded
    s1b = dataclasses.replace(s3, config=dataclasses.replace(s3.config, approach_dirs=1))
    alone = take.executable_pose(s1b, scene["band"])
    assert not alone.success or np.all(np.isfinite(alone.approach_back_world))
    b = pose.approach_back_world
    assert abs(np.linalg.norm(b) - 1.0) < 1e-9
    keep = np.array([n.endswith("_ABD") or n.startswith("wrist") for n in hand.joint_names])
    q_open = hand.clip(np.where(keep, pose.q, 0.0))  # the approach shape (`sim.take`)
    pts = take.hand_points_world(dataclasses.replace(pose, q=q_open), hand, 12)
    for d in np.linspace(0.0, 0.10, 11):
        for box in [*s3.robot_boxes, *s3.body_boxes]:
            inner = OrientedBox(box.T_frame_box, np.maximum(box.half_extents_m - 0.003, 0.0))
            assert not inner.contains(pts + d * b).any(), (d, box)  # to the samples' 3 mm


def test_coverage_is_measured_against_the_closed_hands_surface(scene, hand):
    """The coverage that decides validity agrees with the share of contacts within 1 cm of
    the posed link meshes themselves (trimesh's exact closest points), where the search's
    sparse samples (16 per link) read low."""
    import trimesh

    pose = search(scene, scene["band"], hand)
    _, d, _ = trimesh.proximity.closest_point(take.hand_mesh_world(pose, hand), scene["band"])
    exact = float((d <= 0.01).mean())
    assert pose.coverage == pytest.approx(exact, abs=0.03)
    sparse = cKDTree(take.hand_points_world(pose, hand, 16)).query(scene["band"])[0]
    assert float((sparse <= 0.01).mean()) <= exact + 1e-9
    with pytest.raises(InputError, match="per_link_measure"):
        take.TakeSearchConfig(per_link_measure=0)


def test_the_take_search_is_shared_by_episodes_that_delivered_the_same_state(monkeypatch):
    """`take_step._searched`: a second episode whose world has the same state digest and take
    settings gets the first's search (copies: its poses list is its own) and the first
    method's name; another state or other settings search again."""
    import dataclasses
    from types import SimpleNamespace

    from contacthandover.config import TakeReadingConfig
    from contacthandover.pipeline import take_step

    @dataclasses.dataclass(frozen=True)
    class Scene:
        config: take.TakeSearchConfig

    calls = []
    pose = SimpleNamespace(coverage=0.8, n_contacts=10, success=False)

    def fake_search(ep):
        calls.append(ep.method)
        return [pose], Scene(take.TakeSearchConfig()), ["map"]

    monkeypatch.setattr(take_step, "_search", fake_search)
    prepared = SimpleNamespace(variants={})

    class Timer:
        def __call__(self, name):
            import contextlib

            return contextlib.nullcontext()

    def episode(method, digest, cfg=None):
        cfg = cfg if cfg is not None else TakeReadingConfig()
        world = SimpleNamespace(state_digest=lambda: digest)
        return SimpleNamespace(
            method=method, world=world, prepared=prepared, timer=Timer(),
            config=SimpleNamespace(take=cfg),
        )  # fmt: skip

    first = take_step._searched(episode("ours", "A"))
    again = take_step._searched(episode("a1", "A"))
    assert calls == ["ours"] and first[-1] == "ours" and again[-1] == "ours"
    assert again[0] == first[0] and again[0] is not first[0]
    again[0].append("mutated")
    assert len(take_step._searched(episode("a2", "A"))[0]) == 1
    take_step._searched(episode("a3", "B"))
    take_step._searched(episode("a4", "A", TakeReadingConfig(way_ins=3)))
    assert calls == ["ours", "a3", "a4"]
