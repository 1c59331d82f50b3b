"""Geometry of the receiver-hand grasp search (`contacthandover.metrics.take`): the object's
signed distance field, the hand's closing tables, the kinematic approach and closing, box
clearance and contact coverage. Pure numpy/scipy, vectorised over candidate hand poses;
every point is in the world frame, metres, unless its name says ``_hand`` (the MPL hand
frame of `contacthandover.robot.hand`).

Nothing here depends on a participant's contact map: the `ObjectField`, the closed hands of
`approach` and `close_chains` (once per episode) and the `HandKit` (once per process) are
shared by every map's search; only `covered` looks at a map's contacts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from scipy.ndimage import binary_dilation, distance_transform_edt, gaussian_filter, label
from scipy.spatial import cKDTree

from contacthandover import kernels
from contacthandover.errors import InputError
from contacthandover.metrics.base import check_points
from contacthandover.robot import hand as mpl
from contacthandover.robot.boxes import BoxStack, OrientedBox, stack_boxes
from contacthandover.transforms import invert
from contacthandover.voxelgrid import GridFrame

MIRROR_X = np.diag([-1.0, 1.0, 1.0])  # a left hand: the MPL (right) hand mirrored in its x


@dataclass(frozen=True)
class ObjectField:
    """Signed distance (metres, negative inside) to the object's surface, sampled on a regular
    world-axis grid: cell (i, j, k) has its centre at ``origin_world + cell_m * (i, j, k)``;
    ``values`` (nx, ny, nz) float32. ``points_world`` / ``normals_world`` (S, 3) are the
    surface samples it was built from (outward unit normals), ``spacing_m`` their typical
    spacing (median nearest-neighbour distance), ``nearest_sample`` (nx, ny, nz) int32 the
    sample each cell's value was measured from (None: `nearest` asks the KD-tree)."""

    origin_world: np.ndarray
    cell_m: float
    values: np.ndarray
    points_world: np.ndarray
    normals_world: np.ndarray
    spacing_m: float
    nearest_sample: np.ndarray | None = None

    @cached_property
    def tree(self) -> cKDTree:
        """KD-tree of ``points_world``."""
        return cKDTree(self.points_world)

    def _cells(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat index of each point's nearest grid cell (N,) and the part of its offset beyond
        the grid (N, 3), in cells (0 inside)."""
        f = np.asarray(points_world, np.float32).reshape(-1, 3) - self.origin_world.astype(
            np.float32
        )
        f *= np.float32(1 / self.cell_m)
        n = self.values.shape
        fc = np.minimum(np.maximum(f, 0), np.array(n, np.float32) - 1)
        ic = (fc + 0.5).astype(np.int32)
        f -= fc
        return (ic[:, 0] * n[1] + ic[:, 1]) * n[2] + ic[:, 2], f

    def nearest(self, points_world: np.ndarray) -> np.ndarray:
        """(N,) index of a surface sample near each of the (N, 3) points: the nearest sample of
        the point's grid cell (within about a cell of the true nearest near the surface)."""
        if self.nearest_sample is None:
            return self.tree.query(np.asarray(points_world, float).reshape(-1, 3))[1]
        return self.nearest_sample.ravel()[self._cells(points_world)[0]]

    def distance(self, points_world: np.ndarray) -> np.ndarray:
        """(...,) signed distances of (..., 3) world points: the nearest grid cell's value
        (error at most half a cell diagonal); outside the grid, a lower bound: the larger of
        the distance to the grid and the nearest border cell's value less that distance (so
        an approach stepping by it never jumps through the surface; the distance to the grid
        is bounded below by its largest axis part and above by the sum of its parts)."""
        shape = np.shape(points_world)[:-1]
        pts = np.ascontiguousarray(np.reshape(points_world, (-1, 3)), np.float32)
        return kernels.grid_distance(pts, *self.kernel_grid()).reshape(shape)

    def kernel_grid(self) -> tuple:
        """The grid as the compiled lookups take it: float32 origin, 1 / cell and cell, the
        shape (3,) int64 and the flat values."""
        return (
            self.origin_world.astype(np.float32),
            np.float32(1 / self.cell_m),
            np.float32(self.cell_m),
            np.asarray(self.values.shape, np.int64),
            self.values.ravel(),
        )


def _border_slices() -> tuple:
    """Index expressions of the six faces of a 3D array."""
    full = slice(None)
    return tuple(
        tuple(full if a != ax else end for a in range(3)) for ax in range(3) for end in (0, -1)
    )


def _cell_owners(pts: np.ndarray, lo: np.ndarray, cell: float, n: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) int: in each grid cell holding samples, the one nearest its centre; -1
    elsewhere."""
    f = (pts - lo) / cell
    ijk = np.clip(np.rint(f).astype(np.intp), 0, n - 1)
    flat = np.ravel_multi_index(tuple(ijk.T), tuple(n))
    order = np.lexsort((np.linalg.norm(f - ijk, axis=1), flat))
    first = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
    owner = np.full(int(np.prod(n)), -1, dtype=np.intp)
    owner[flat[first]] = first
    return owner.reshape(tuple(n))


def build_object_field(
    points_world: np.ndarray,
    normals_world: np.ndarray,
    cell_m: float = 0.003,
    margin_m: float = 0.02,
    max_cells: int = 400_000,
) -> ObjectField:
    """The `ObjectField` of an object given by (S, 3) surface samples and their outward
    normals (world, metres), on a grid over their bounds plus ``margin_m``; the cell grows past
    ``cell_m`` where the grid would exceed ``max_cells``. Each sample stands for a small disc
    (radius half the sample spacing) in its tangent plane: a cell's distance is that to the
    disc of its nearest sample. The nearest sample is taken through the nearest grid cell
    holding one (an exact Euclidean distance transform), within a cell of the true nearest.
    The sign: within a cell of a sample, the side of that sample's tangent plane; farther
    out, inside unless the cell connects to the grid's border without crossing the samples
    (a flood fill, robust at edges and corners where tangent planes disagree)."""
    pts = check_points(points_world, "object surface points")
    nrm = check_points(normals_world, "object surface normals")
    if len(pts) == 0 or nrm.shape != pts.shape:
        raise InputError(
            f"object surface needs S >= 1 points and S normals, got {pts.shape} and {nrm.shape}"
        )
    norms = np.linalg.norm(nrm, axis=1, keepdims=True)
    if np.any(norms < 1e-9):
        raise InputError("object surface normals must be non-zero")
    nrm = nrm / norms
    tree = cKDTree(pts)
    probe = pts[:: max(1, len(pts) // 2000)]
    spacing = float(np.median(tree.query(probe, k=2)[0][:, 1])) if len(pts) > 1 else cell_m
    lo, hi = pts.min(0) - margin_m, pts.max(0) + margin_m
    cell = max(float(cell_m), float(np.prod(hi - lo) / max_cells) ** (1.0 / 3.0))
    n = np.ceil((hi - lo) / cell).astype(int) + 1
    owner = _cell_owners(pts, lo, cell, n)
    _, near_cell = distance_transform_edt(owner < 0, return_indices=True)
    idx = owner[tuple(near_cell)].ravel()  # each cell's nearest sample (via the nearest owned cell)
    axes = [lo[k] + cell * np.arange(n[k]) for k in range(3)]
    v = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) - pts[idx]
    vn = np.einsum("ij,ij->i", v, nrm[idx])
    vt = np.sqrt(np.maximum(np.einsum("ij,ij->i", v, v) - vn * vn, 0.0))
    mag = np.sqrt(vn * vn + np.maximum(vt - 0.5 * spacing, 0.0) ** 2)
    inside = np.where(vn < 0, True, False).reshape(tuple(n))
    shell = binary_dilation(owner >= 0)
    labels, _ = label(~shell)
    border = np.unique(np.concatenate([labels[i].ravel() for i in _border_slices()]))
    off_shell = ~shell
    inside[off_shell] = ~np.isin(labels[off_shell], border[border > 0])
    values = np.where(inside.ravel(), -mag, mag).astype(np.float32).reshape(tuple(n))
    field = ObjectField(lo, cell, values, pts, nrm, spacing, idx.reshape(tuple(n)).astype(np.int32))
    field.__dict__["tree"] = tree  # reuse the tree built here (cached_property slot)
    return field


def surface_samples(
    solid: np.ndarray, frame: GridFrame, surface: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Surface samples of a voxelised object: (S, 3) points and outward unit normals in the
    grid's parent frame (``frame.T_frame_grid``), one per surface voxel (``surface``, default
    solid voxels with an empty 6-neighbour). Normals are minus the gradient of the solid
    smoothed by a 1-voxel Gaussian; each point is the voxel centre moved half a voxel out
    along its normal (a surface voxel's centre lies about that far inside the surface)."""
    solid = np.asarray(solid, bool)
    if solid.ndim != 3:
        raise InputError(f"solid must be a 3D voxel grid, got shape {solid.shape}")
    if surface is None:
        inner = solid.copy()
        for ax in range(3):
            for sh in (1, -1):
                inner &= np.roll(solid, sh, axis=ax)
        surface = solid & ~inner
    idx = np.argwhere(np.asarray(surface, bool))
    if len(idx) == 0:
        raise InputError("the object's voxel grid has no surface voxels")
    smooth = np.pad(gaussian_filter(solid.astype(np.float32), 1.0), 1, mode="constant")
    g = np.empty((len(idx), 3))
    for ax in range(3):
        up, dn = idx + 1, idx + 1
        up[:, ax] += 1
        dn[:, ax] -= 1
        g[:, ax] = smooth[tuple(up.T)] - smooth[tuple(dn.T)]
    normals_grid = -g
    weak = np.linalg.norm(normals_grid, axis=1) < 1e-9
    normals_grid[weak] = idx[weak] - idx.mean(0) + 1e-6
    normals_grid /= np.linalg.norm(normals_grid, axis=1, keepdims=True)
    R = np.asarray(frame.T_frame_grid, float)[:3, :3]
    normals = normals_grid @ R.T
    points = frame.indices_to_points(idx) + 0.5 * frame.voxel_size_m * normals
    return points, normals


N_LEVELS = 4  # joints per finger chain, palm outward (a 3-link chain gets a dummy first level)


@dataclass(frozen=True)
class ChainTables:
    """One synergy's finger chains at the kit's n closures, for closing link by link. Chain c
    (`robot.hand.CHAIN_NAMES`) has `N_LEVELS` levels, its hinges from the palm out (a chain of
    3 links has a dummy level 0, identity, no joint). ``root`` (5, 4, 4): the pose of each
    chain's root parent (a link the closing does not move) in the hand frame; ``rel``
    (5, 4, n, 4, 4): the pose of level l's link in its parent's frame at closure k; ``pts``
    (5, 4, n, P, 3) metres: the samples of the links at levels >= l in the frame of level l's
    parent at closure k (padded by repeating the last); ``pt_level`` (5, 4, P): each such
    sample's level; ``stops`` (5, 4, P) bool: whether a touch of that sample stops joints
    (False on the abduction links, thumb0 and the finger bases, which sit in the palm: the
    palm may touch); ``joint`` (5, 4): each level's joint index in the model (-1 dummy)."""

    root: np.ndarray
    rel: np.ndarray
    pts: np.ndarray
    pt_level: np.ndarray
    stops: np.ndarray
    joint: np.ndarray

    @cached_property
    def pts32(self) -> np.ndarray:
        """``pts`` as float32 (what the closing transforms)."""
        return self.pts.astype(np.float32)


def _chain_links(model: mpl.HandModel) -> list[list[int | None]]:
    """Each chain's links from the palm out, front-padded with None to `N_LEVELS`."""
    lc = mpl.link_chains(model)
    out = []
    for c in range(len(mpl.CHAIN_NAMES)):
        links = [int(i) for i in np.flatnonzero(lc == c)]
        for a, b in zip(links[:-1], links[1:], strict=True):
            if model.links[b].parent != a:
                raise InputError(f"hand chain {mpl.CHAIN_NAMES[c]} is not a simple path")
        out.append([None] * (N_LEVELS - len(links)) + links)
    return out


def _chain_tables(model: mpl.HandModel, kind: str, t: np.ndarray, per_link: int) -> ChainTables:
    s = mpl.hand_surface_points(model, per_link)
    T = model.forward_kinematics(mpl.grasp_q(model, kind, t))  # (n, L, 4, 4)
    Tinv = invert(T)
    n, C = len(t), len(mpl.CHAIN_NAMES)
    root = np.zeros((C, 4, 4))
    rel = np.broadcast_to(np.eye(4), (C, N_LEVELS, n, 4, 4)).copy()
    joint = np.full((C, N_LEVELS), -1, dtype=np.int64)
    per: list[list[tuple[np.ndarray, np.ndarray]]] = []
    for c, links in enumerate(_chain_links(model)):
        first = next(i for i, link in enumerate(links) if link is not None)
        root[c] = T[0, model.links[links[first]].parent]
        for lev in range(first, N_LEVELS):
            link = links[lev]
            rel[c, lev] = Tinv[:, model.links[link].parent] @ T[:, link]
            joint[c, lev] = model.links[link].joint
        per.append([])
        for lev in range(N_LEVELS):
            frame = model.links[links[max(lev, first)]].parent
            chunks, levels = [], []
            for m in range(max(lev, first), N_LEVELS):
                p = s.points_link[s.link == links[m]]
                T_f_m = Tinv[:, frame] @ T[:, links[m]]  # (n, 4, 4)
                chunks.append(np.einsum("kij,pj->kpi", T_f_m[:, :3, :3], p) + T_f_m[:, None, :3, 3])
                levels.append(np.full(len(p), m))
            per[c].append((np.concatenate(chunks, axis=1), np.concatenate(levels)))
    P = max(len(lv) for row in per for _, lv in row)
    pts = np.zeros((C, N_LEVELS, n, P, 3))
    pt_level = np.zeros((C, N_LEVELS, P), dtype=np.int64)
    for c, row in enumerate(per):
        for lev, (p, lv) in enumerate(row):
            pad = np.r_[np.arange(len(lv)), np.full(P - len(lv), len(lv) - 1)]
            pts[c, lev], pt_level[c, lev] = p[:, pad], lv[pad]
    abd = np.array([[j >= 0 and model.joint_names[j].endswith("_ABD") for j in r] for r in joint])
    stops = ~np.take_along_axis(abd[:, None, :], pt_level.reshape(C, -1)[:, None, :], 2)
    return ChainTables(root, rel, pts, pt_level, stops.reshape(pt_level.shape), joint)


@dataclass(frozen=True)
class HandKit:
    """Everything about the hand the search needs. ``M`` (3, 3): identity, or the mirror in x
    for a left hand (the MPL file is a right hand); hand-frame points of the right hand ``p``
    become the left hand's ``M @ p``. Closures ``t`` (n,); per grasp kind the `ChainTables`
    (``chains``) and the open hand's sparse samples (``open_pts`` (N, 3), right-hand frame);
    ``close_surface`` / ``cover_surface``: the sparse and dense `robot.hand.HandSurface`. In
    the (mirrored) hand frame, metres: the palm point and normal, the finger-curl axis
    ``x_axis`` (hand x made square to the normal), ``finger_dir`` (unit, in the palm plane
    toward the fingertips), ``knuckle_m`` (palm point to the line of the finger MCP joints
    along it), ``forearm_dir`` (unit, wrist -> forearm),
    the ``wrist`` point, each kind's ``centre`` (placed over the chosen anchor: the palm point
    for a wrap, the proximal finger phalanges for a hook, the pads' meeting point for a pinch,
    each moved into the palm plane) and ``radius_m`` (the flat hand's farthest sample from the
    palm point)."""

    mjcf_path: str
    scale: float
    mirror: bool
    M: np.ndarray
    t: np.ndarray
    chains: dict
    open_pts: dict
    close_surface: mpl.HandSurface
    cover_surface: mpl.HandSurface
    palm_point: np.ndarray
    palm_normal: np.ndarray
    x_axis: np.ndarray
    finger_dir: np.ndarray
    knuckle_m: float
    forearm_dir: np.ndarray
    wrist: np.ndarray
    centre: dict
    radius_m: float


def _centre(model: mpl.HandModel, kind: str, palm: mpl.PalmFrame) -> np.ndarray:
    """The kind's centre (`HandKit`), right-hand frame."""
    if kind == "pinch":
        q = mpl.grasp_synergy(model, kind).q_closed
        c = model.site_points(q, ("thumb_distal", "index_distal", "middle_distal")).mean(0)
    elif kind == "hook":
        s = mpl.hand_surface_points(model, 16)
        pts = mpl.points_at(model, np.zeros(len(model.joints)), s)
        c = pts[s.link == model.link_index("middle1")].mean(0)
    else:
        c = palm.point_hand
    rel = c - palm.point_hand
    return palm.point_hand + rel - (rel @ palm.normal_hand) * palm.normal_hand


@lru_cache(maxsize=16)
def _kit_cached(
    mjcf_path: str, scale: float, mirror: bool, steps: int, per_close: int, per_cover: int
) -> HandKit:
    model = mpl.load_hand_model(mjcf_path, scale)
    M = MIRROR_X if mirror else np.eye(3)
    t = np.linspace(0.0, 1.0, steps)
    sparse = mpl.hand_surface_points(model, per_close)
    dense = mpl.hand_surface_points(model, per_cover)
    chains = {k: _chain_tables(model, k, t, per_close) for k in mpl.GRASP_KINDS}
    open_pts = {
        k: mpl.points_at(model, mpl.grasp_synergy(model, k).q_open, sparse) for k in mpl.GRASP_KINDS
    }
    palm = mpl.palm_frame(model)
    n = M @ palm.normal_hand
    x = M @ np.array([1.0, 0.0, 0.0])
    x = (x - (x @ n) * n) / np.linalg.norm(x - (x @ n) * n)
    wrist = M @ mpl.wrist_point(model)
    centre = {k: M @ _centre(model, k, palm) for k in mpl.GRASP_KINDS}
    q0 = np.zeros(len(model.joints))
    flat = mpl.points_at(model, q0, dense)
    radius = float(np.linalg.norm(flat - palm.point_hand, axis=1).max())
    T0 = model.forward_kinematics(q0)
    mcp = np.mean([T0[model.link_index(f"{c}1"), :3, 3] for c in mpl.CHAIN_NAMES[1:]], axis=0)
    f = M @ (mcp - palm.point_hand)
    f -= (f @ n) * n
    return HandKit(
        mjcf_path=mjcf_path,
        scale=scale,
        mirror=mirror,
        M=M,
        t=t,
        chains=chains,
        open_pts=open_pts,
        close_surface=sparse,
        cover_surface=dense,
        palm_point=M @ palm.point_hand,
        palm_normal=n,
        x_axis=x,
        finger_dir=f / np.linalg.norm(f),
        knuckle_m=float(np.linalg.norm(f)),
        forearm_dir=-wrist / np.linalg.norm(wrist),
        wrist=wrist,
        centre=centre,
        radius_m=radius,
    )


def hand_kit(
    model: mpl.HandModel,
    mirror: bool = False,
    steps: int = 48,
    per_close: int = 12,
    per_cover: int = 16,
) -> HandKit:
    """The `HandKit` of ``model`` (cached per file, scale and arguments): ``steps`` closures
    from open to closed, ``per_close`` / ``per_cover`` surface samples per finger link for
    closing and for coverage, penetration and clearance (`robot.hand.hand_surface_points`)."""
    if model.mjcf_path is None:
        raise InputError("the grasp search needs a hand model loaded from its MJCF file")
    if steps < 2:
        raise InputError(f"closure steps must be >= 2, got {steps}")
    return _kit_cached(
        str(model.mjcf_path), float(model.scale), bool(mirror), int(steps), per_close, per_cover
    )


def approach(
    field: ObjectField,
    pts_hand: np.ndarray,
    R_world_hand: np.ndarray,
    start_world: np.ndarray,
    normal_world: np.ndarray,
    s_max: float,
    iters: int,
    eps: float,
) -> np.ndarray:
    """How far out along the anchor normal each open hand stops when it slides in toward the
    object (sphere tracing: each step is the nearest sample's distance less ``eps``, so no
    sample crosses the surface): (U,) standoffs in [0, s_max] metres. The hand's sample p
    (``pts_hand`` (N, 3), relative to the placed centre) sits at ``start + s * normal +
    R p``; ``R_world_hand`` (U, 3, 3), ``start_world`` and ``normal_world`` (U, 3). Each
    hand is traced on its own (`kernels.sphere_trace`: the arithmetic of the vectorised
    form, step for step)."""
    rel = np.asarray(pts_hand, np.float32) @ np.swapaxes(R_world_hand, 1, 2).astype(np.float32)
    return kernels.sphere_trace(
        np.ascontiguousarray(rel),
        np.ascontiguousarray(start_world, float),
        np.ascontiguousarray(normal_world, float),
        float(s_max),
        int(iters),
        float(eps),
        *field.kernel_grid(),
    )


def _first_contact(field, tb, c, lev, k0, G, g, every, eps, tol):
    """For A chains at levels ``lev`` from closure ``k0`` (world <- level frame: linear ``G``
    (A, 3, 3), offset ``g`` (A, 3)): the closure where the moving links first touch (A,), the
    level of the nearest-palm touching link (A,) and whether any touched (A,). A sample
    already within ``eps`` at ``k0`` counts only once it comes ``eps / 4`` closer."""
    n = tb.pts.shape[2]
    ar = np.arange(len(c))
    ks = np.minimum(k0[:, None] + every * np.arange(-(-(n - 1) // every) + 1), n - 1)
    d = field.distance(xform(G, g, tb.pts32[c[:, None], lev[:, None], ks]))  # (A, nc, P)
    thr = np.minimum(eps, d[:, 0] - 0.25 * eps)[:, None, :]
    stops = tb.stops[c, lev][:, None, :]
    hit = ((d <= thr) & stops).any(-1)
    first = np.argmax(hit, axis=1)
    touched = hit.any(1)
    hi = np.where(touched, ks[ar, first], n - 1)
    lo = np.where(touched & (first > 0), ks[ar, np.maximum(first - 1, 0)], hi)
    fine = np.minimum(lo[:, None] + 1 + np.arange(every), hi[:, None])
    fine = np.where((lo == hi)[:, None], hi[:, None], fine)
    df = field.distance(xform(G, g, tb.pts32[c[:, None], lev[:, None], fine]))  # (A, J, P)
    hf = (df <= thr) & stops
    kf = np.argmax(hf.any(-1), axis=1)
    k_hit = np.where(touched, fine[ar, kf], n - 1)
    at = np.where(hf[ar, kf], tb.pt_level[c, lev], N_LEVELS)
    lev_hit = np.where(touched, at.min(1), N_LEVELS - 1)
    back = touched & (df[ar, kf].min(1) < -tol) & (k_hit > k0)
    return np.where(back, k_hit - 1, k_hit), lev_hit, touched


def close_chains(
    field: ObjectField,
    tb: ChainTables,
    A: np.ndarray,
    origin: np.ndarray,
    every: int,
    eps: float,
    tol: float,
    n_joints: int,
) -> np.ndarray:
    """Close every finger chain of U hands (world <- hand: linear ``A`` (U, 3, 3), a rotation
    times the hand's mirror, and ``origin`` (U, 3)) from open until it touches the object, by
    GraspIt's autograsp rule: all of a chain's joints step together along the synergy; when a
    link touches (a sample within ``eps`` of the surface), the joints from the palm up to that
    link stop there and the joints beyond it go on. Every ``every``-th closure is tested, then
    the bracket where contact began; a stop that sinks deeper than ``tol`` backs off a step.
    Returns (U, n_joints) int: each joint's closure index (0 for the wrist joints)."""
    U, C = len(A), tb.root.shape[0]
    uu, cc = (a.ravel() for a in np.meshgrid(np.arange(U), np.arange(C), indexing="ij"))
    level = np.where(tb.joint[cc, 0] < 0, 1, 0)
    k0 = np.zeros(U * C, dtype=np.int64)
    T_par = tb.root[cc].copy()
    freeze = np.full((U * C, N_LEVELS), tb.pts.shape[2] - 1)
    active = np.arange(U * C)
    for _ in range(N_LEVELS):
        if active.size == 0:
            break
        a = active
        G = A[uu[a]] @ T_par[a, :3, :3]
        g = np.einsum("aij,aj->ai", A[uu[a]], T_par[a, :3, 3]) + origin[uu[a]]
        k_hit, lev_hit, touched = _first_contact(
            field, tb, cc[a], level[a], k0[a], G, g, every, eps, tol
        )
        last = np.where(touched, lev_hit, N_LEVELS - 1)
        for lev in range(N_LEVELS):
            m = (lev >= level[a]) & (lev <= last)
            freeze[a[m], lev] = k_hit[m]
            upd = a[m & (last < N_LEVELS - 1)]
            sel = m & (last < N_LEVELS - 1)
            T_par[upd] = T_par[upd] @ tb.rel[cc[upd], lev, k_hit[sel]]
        go_on = last < N_LEVELS - 1
        level[a[go_on]], k0[a[go_on]] = last[go_on] + 1, k_hit[go_on]
        active = a[go_on]
    steps = np.zeros((U, n_joints), dtype=np.int64)
    j = tb.joint[cc]
    real = j >= 0
    steps[np.repeat(uu, N_LEVELS).reshape(-1, N_LEVELS)[real], j[real]] = freeze[real]
    return steps


def xform(G: np.ndarray, g: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(U, ..., 3) float32: ``G @ p + g`` for points (U, ..., 3) with a linear map ``G``
    (U, 3, 3) and an offset ``g`` (U, 3) per row (batched matmul in float32: a tenth of a
    millimetre is far below every tolerance here)."""
    U = len(G)
    flat = np.asarray(pts, np.float32).reshape(U, -1, 3)
    out = flat @ np.swapaxes(G, 1, 2).astype(np.float32) + g[:, None, :].astype(np.float32)
    return out.reshape(np.shape(pts))


def surface_world(
    model: mpl.HandModel,
    q: np.ndarray,
    surface: mpl.HandSurface,
    A: np.ndarray,
    origin: np.ndarray,
) -> np.ndarray:
    """(U, N, 3) float32 world points of the surface samples at joint angles ``q`` (U, 22):
    forward kinematics, then link by link ``A @ (T_hand_link p) + origin`` (``A`` (U, 3, 3)
    rotation times mirror, ``origin`` (U, 3))."""
    T = model.forward_kinematics(q)  # (U, L, 4, 4)
    return kernels.posed_points(
        np.ascontiguousarray(T, float),
        np.ascontiguousarray(np.broadcast_to(A, (len(q), 3, 3)), float),
        np.ascontiguousarray(np.broadcast_to(origin, (len(q), 3)), float),
        np.ascontiguousarray(surface.link, np.int64),
        np.ascontiguousarray(surface.points_link, float),
    )


def box_clearance(
    points_world: np.ndarray,
    boxes: Sequence[OrientedBox] | BoxStack,
    centres_world: np.ndarray,
    radius_m: float,
) -> np.ndarray:
    """(U,) smallest signed distance (metres; negative: a point inside) from each hand's points
    (U, N, 3) to the boxes (a sequence, or stacked once with `stack_boxes` by a caller that
    tests the same boxes often); ``inf`` with no boxes. A box farther than ``radius_m`` (the
    hand's reach about its centre ``centres_world`` (U, 3)) plus its own half diagonal from a
    hand is not tested point by point: that hand gets the lower bound of the centre
    distance."""
    U = points_world.shape[0]
    stack = boxes if isinstance(boxes, BoxStack) else stack_boxes(boxes)
    if len(stack) == 0:
        return np.full(U, np.inf)
    return kernels.box_clearance(
        np.ascontiguousarray(points_world),
        stack.centre,
        stack.R,
        stack.half,
        stack.diag,
        np.ascontiguousarray(centres_world, float),
        float(radius_m),
    )


def covered(
    hand_world: np.ndarray, near: np.ndarray, contacts_world: np.ndarray, radius_m: float
) -> np.ndarray:
    """(U, K) bool: which contacts (K, 3) lie within ``radius_m`` of each hand's points
    (U, N, 3), testing only the points flagged ``near`` (U, N) (near the object surface;
    points farther away cannot cover a contact on it); brute force, each contact's loop
    stopping at its first covering point (`kernels.covered`)."""
    U, K = hand_world.shape[0], len(contacts_world)
    if K == 0 or U == 0:
        return np.zeros((U, K), bool)
    return kernels.covered(
        np.ascontiguousarray(hand_world),
        np.ascontiguousarray(near, bool),
        np.ascontiguousarray(contacts_world, float),
        float(radius_m),
    )
