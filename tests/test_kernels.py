"""The compiled loops (`contacthandover.kernels`) against brute-force NumPy forms of their
definitions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contacthandover import kernels
from contacthandover.metrics import hand_surface as hs
from contacthandover.robot.boxes import OrientedBox


def _box_sdf(points: np.ndarray, box: OrientedBox) -> np.ndarray:
    """Signed distance of (..., 3) points to a box (negative inside), by its definition."""
    T, half = box
    local = np.abs((points - T[:3, 3]) @ T[:3, :3]) - half
    outside = np.linalg.norm(np.maximum(local, 0.0), axis=-1)
    return outside + np.minimum(local.max(-1), 0.0)


def _random_boxes(rng, n: int) -> list[OrientedBox]:
    boxes = []
    for R in Rotation.random(n, random_state=rng).as_matrix():
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, rng.normal(size=3) * 0.15
        boxes.append(OrientedBox(T, rng.uniform(0.01, 0.08, size=3)))
    return boxes


def test_box_clearance_is_the_least_signed_distance_to_the_boxes():
    rng = np.random.default_rng(0)
    pts = (rng.normal(size=(40, 30, 3)) * 0.05 + rng.normal(size=(40, 1, 3)) * 0.2).astype(
        np.float32
    )
    centres = pts.mean(1).astype(float)
    radius = float(np.linalg.norm(pts - centres[:, None], axis=-1).max())
    boxes = _random_boxes(rng, 7)
    got = hs.box_clearance(pts, boxes, centres, radius)
    exact = np.min([_box_sdf(pts.astype(float), b).min(1) for b in boxes], axis=0)
    inside = exact < 0
    assert inside.any() and (~inside).any()  # both cases exercised
    # a box is skipped only when it cannot be nearer than the lower bound returned for it
    assert np.all(got <= exact + 1e-6)
    # by definition: each box's exact distance where the hand's reach sphere meets the box's
    # bounding sphere, else the gap between the two spheres (a lower bound)
    per_box = []
    for b in boxes:
        gap = np.linalg.norm(centres - b.T_frame_box[:3, 3], axis=1) - radius
        gap -= np.linalg.norm(b.half_extents_m)
        per_box.append(np.where(gap > 0, gap, _box_sdf(pts.astype(float), b).min(1)))
    np.testing.assert_allclose(got, np.min(per_box, axis=0), atol=1e-6)
    assert np.all(hs.box_clearance(pts, [], centres, radius) == np.inf)


def test_grid_distance_matches_the_fields_definition():
    rng = np.random.default_rng(1)
    cell, n = 0.004, (9, 7, 5)
    origin = np.array([0.1, -0.2, 0.3])
    values = rng.normal(size=n).astype(np.float32) * 0.01
    field = hs.ObjectField(origin, cell, values, np.zeros((1, 3)), np.zeros((1, 3)), cell)
    lo, hi = origin - 0.03, origin + cell * (np.array(n) - 1) + 0.03
    pts = rng.uniform(lo, hi, size=(500, 3)).astype(np.float32)
    f = (pts - origin.astype(np.float32)) / np.float32(cell)
    fc = np.clip(f, 0, np.array(n) - 1)
    ijk = np.floor(fc + 0.5).astype(int)
    beyond = np.abs(f - fc)
    expect = values[tuple(ijk.T)].astype(float)
    out = beyond.sum(1) > 0
    assert out.any() and (~out).any()
    expect[out] = np.maximum(cell * beyond[out].max(1), expect[out] - cell * beyond[out].sum(1))
    np.testing.assert_allclose(field.distance(pts), expect, atol=1e-6)
    assert field.distance(pts.reshape(50, 10, 3)).shape == (50, 10)


@pytest.mark.parametrize("radius", [0.01, 0.03])
def test_covered_is_a_nearest_point_test_on_the_flagged_points(radius):
    rng = np.random.default_rng(2)
    hand = rng.normal(size=(6, 80, 3)).astype(np.float32) * 0.05
    near = rng.random((6, 80)) < 0.6
    contacts = rng.normal(size=(50, 3)) * 0.05
    got = hs.covered(hand, near, contacts, radius)
    d = np.linalg.norm(hand[:, :, None, :].astype(float) - contacts[None, None], axis=-1)
    expect = np.where(near[..., None], d, np.inf).min(1) <= radius
    assert expect.any() and (~expect).any()
    np.testing.assert_array_equal(got, expect)
    assert hs.covered(hand, near, contacts[:0], radius).shape == (6, 0)


def test_posed_points_are_the_link_transforms_applied():
    rng = np.random.default_rng(3)
    U, L, N = 4, 5, 60
    T = np.tile(np.eye(4), (U, L, 1, 1))
    T[:, :, :3, :3] = Rotation.random(U * L, random_state=rng).as_matrix().reshape(U, L, 3, 3)
    T[:, :, :3, 3] = rng.normal(size=(U, L, 3)) * 0.1
    A = Rotation.random(U, random_state=rng).as_matrix() @ np.diag([-1.0, 1.0, 1.0])
    origin = rng.normal(size=(U, 3))
    link = np.sort(rng.integers(0, L, N))
    p = rng.normal(size=(N, 3)) * 0.02
    got = kernels.posed_points(T, A, origin, link, p)
    expect = np.einsum("uij,unj->uni", A, np.einsum("unij,nj->uni", T[:, link, :3, :3], p))
    expect += np.einsum("uij,unj->uni", A, T[:, link][:, :, :3, 3]) + origin[:, None]
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, expect, atol=1e-6)


def _farthest_points_numpy(points: np.ndarray, n: int) -> np.ndarray:
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    d = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(n - 1):
        k = int(np.argmax(d))
        chosen.append(k)
        d = np.minimum(d, np.linalg.norm(points - points[k], axis=1))
    return np.array(chosen)


def test_farthest_points_pick_what_the_numpy_selection_picks():
    from contacthandover.robot.hand import _farthest_points

    rng = np.random.default_rng(4)
    for M, n in ((500, 40), (3000, 120), (7, 7)):
        pts = rng.normal(size=(M, 3)) * 0.03
        np.testing.assert_array_equal(_farthest_points(pts, n), _farthest_points_numpy(pts, n))
    grid = np.stack(np.meshgrid(*[np.arange(4.0)] * 3), -1).reshape(-1, 3)  # ties everywhere
    np.testing.assert_array_equal(_farthest_points(grid, 20), _farthest_points_numpy(grid, 20))


def test_points_in_boxes_counts_what_the_box_test_counts():
    """`points_in_boxes` against NumPy's box test in each box's frame, for random poses and
    boxes (points on the faces included: the bound is <=)."""
    from scipy.spatial.transform import Rotation

    from contacthandover.kernels import points_in_boxes

    rng = np.random.default_rng(4)
    K, B, N = 7, 2, 3000
    points = rng.uniform(-0.2, 0.2, (N, 3))
    centres = rng.uniform(-0.1, 0.1, (K, B, 3))
    R = Rotation.random(K * B, random_state=5).as_matrix().reshape(K, B, 3, 3)
    half = rng.uniform(0.01, 0.08, (K, B, 3))
    # a point exactly on a face of the first box counts
    points[0] = centres[0, 0] + R[0, 0] @ (half[0, 0] * np.array([1.0, 0.0, 0.0]))
    want = np.zeros(K, int)
    for k in range(K):
        for b in range(B):
            local = (points - centres[k, b]) @ R[k, b]
            want[k] += int((np.abs(local) <= half[k, b] + 1e-12).all(1).sum())
    got = points_in_boxes(points, centres, R, half)
    np.testing.assert_array_equal(got, want)
    assert want.min() > 0


def test_stacked_boxes_give_the_box_by_box_answers():
    """`BoxStack`: the clearance and the point-in-box test of the boxes stacked once are the
    sequence's, to the bit."""
    from contacthandover.robot.boxes import inside_any_box, stack_boxes

    rng = np.random.default_rng(5)
    boxes = _random_boxes(rng, 9)
    stack = stack_boxes(boxes)
    pts = (rng.normal(size=(30, 40, 3)) * 0.05 + rng.normal(size=(30, 1, 3)) * 0.2).astype(
        np.float32
    )
    centres = pts.mean(1).astype(float)
    a = hs.box_clearance(pts, boxes, centres, 0.1)
    b = hs.box_clearance(pts, stack, centres, 0.1)
    assert a.tobytes() == b.tobytes()
    flat = pts.reshape(-1, 3).astype(float)
    inside = stack.contains_any(flat)
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(inside, inside_any_box(flat, boxes))
    empty = stack_boxes([])
    assert len(empty) == 0 and not empty.contains_any(flat).any()
    assert np.all(hs.box_clearance(pts, empty, centres, 0.1) == np.inf)


@pytest.mark.parametrize("radius", [0.004, 0.01, 0.03])
def test_within_radius_is_the_nearest_neighbour_test(radius):
    """`kernels.within_radius` (a cell grid) answers what SciPy's KD-tree nearest-neighbour
    query with the radius as upper bound answers, points at the radius itself included."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(6)
    pts = rng.normal(size=(700, 3)) * 0.04
    queries = np.concatenate([rng.normal(size=(900, 3)) * 0.05, pts[:50] + [radius, 0.0, 0.0]])
    got = kernels.within_radius(pts, queries, radius)
    expect = cKDTree(pts).query(queries, distance_upper_bound=radius)[0] <= radius
    assert expect.any() and (~expect).any()
    np.testing.assert_array_equal(got, expect)
    grid = np.stack(np.meshgrid(*[np.arange(4) * radius] * 3), -1).reshape(-1, 3)
    near = grid + [0, 0, 0.999 * radius]  # a lattice the cells' own width apart, in reach
    np.testing.assert_array_equal(kernels.within_radius(grid, near, radius), np.ones(64, bool))
    assert not kernels.within_radius(pts[:0], queries, radius).any()
    assert kernels.within_radius(pts, queries[:0], radius).shape == (0,)


def test_sphere_trace_is_the_vectorised_approach_to_the_bit():
    """`hand_surface.approach` (now `kernels.sphere_trace`, hand by hand) against the
    vectorised loop it replaced, on a sphere's field: the same standoffs to the bit."""
    rng = np.random.default_rng(7)
    n = rng.normal(size=(3000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    field = hs.build_object_field(0.05 * n, n, 0.003, 0.06)
    pts_hand = (rng.normal(size=(120, 3)) * 0.03).astype(np.float32)
    R = Rotation.random(40, random_state=rng).as_matrix()
    normal = rng.normal(size=(40, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    start = 0.05 * normal
    s_max, iters, eps = 0.15, 40, 0.002

    rel = pts_hand @ np.swapaxes(R, 1, 2).astype(np.float32)
    s = np.full(len(rel), s_max)
    active = np.arange(len(rel))
    for _ in range(iters):
        x = start[active, None, :] + s[active, None, None] * normal[active, None, :]
        d = field.distance(x.astype(np.float32) + rel[active]).min(1)
        step = np.minimum(np.maximum(d - eps, 0.0), s[active])
        s[active] -= step
        active = active[step > 0.1 * eps]
        if active.size == 0:
            break
    got = hs.approach(field, pts_hand, R, start, normal, s_max, iters, eps)
    assert (got > 0).any() and (got < s_max).all()
    assert got.tobytes() == s.tobytes()
