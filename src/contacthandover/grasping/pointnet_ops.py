"""Point-cloud operators of PointNet++ in plain PyTorch (CPU): farthest-point sampling, the
radius neighbour search of set abstraction and 3-NN inverse-distance interpolation.

All functions take float32 tensors of positions, (N, 3), in one frame and unit (metres in the
grasp network); they are exact re-implementations of a stated rule, each with a brute-force
twin (``*_bruteforce``) used by the tests.
"""

from __future__ import annotations

import numpy as np
import torch


def squared_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Elementwise squared distance of broadcastable (..., 3) tensors, summed as dx²+dy²+dz²
    (one fixed summation order, so the fast and brute-force searches compare equal)."""
    d = a - b
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


# ----------------------------------------------------------------------------- sampling
def farthest_point_sample(points: torch.Tensor, n_samples: int, start_index: int) -> torch.Tensor:
    """Greedy farthest-point sampling.

    Starts at `start_index`; each next point maximises the squared distance (float32, summed as
    in `squared_distance`) to the points chosen so far, ties going to the lowest index. Returns
    (n_samples,) int64 indices into `points` (N, 3), in the order chosen. The loop runs in numpy
    on a (3, N) copy: a handful of vector operations per step and no thread hand-offs.
    """
    n = points.shape[0]
    if not 0 < n_samples <= n:
        raise ValueError(f"cannot sample {n_samples} of {n} points")
    if not 0 <= start_index < n:
        raise ValueError(f"start_index {start_index} out of range for {n} points")
    p = np.ascontiguousarray(points.detach().cpu().numpy().T)  # (3, N)
    diff = np.empty_like(p)
    d2 = np.empty(n, dtype=p.dtype)
    chosen = np.empty(n_samples, dtype=np.int64)
    chosen[0] = start_index
    np.subtract(p, p[:, start_index : start_index + 1], out=diff)
    np.square(diff, out=diff)
    min_d2 = diff[0] + diff[1]
    min_d2 += diff[2]
    for k in range(1, n_samples):
        nxt = int(min_d2.argmax())
        chosen[k] = nxt
        np.subtract(p, p[:, nxt : nxt + 1], out=diff)
        np.square(diff, out=diff)
        np.add(diff[0], diff[1], out=d2)
        np.add(d2, diff[2], out=d2)
        np.minimum(min_d2, d2, out=min_d2)
    return torch.from_numpy(chosen)


def farthest_point_sample_bruteforce(
    points: torch.Tensor, n_samples: int, start_index: int
) -> torch.Tensor:
    """O(N² · n) reference: recompute every point's distance to the whole chosen set."""
    chosen = [start_index]
    for _ in range(1, n_samples):
        d2 = squared_distance(points[:, None, :], points[chosen][None, :, :]).min(dim=1).values
        chosen.append(int(torch.argmax(d2)))
    return torch.tensor(chosen, dtype=torch.long)


# ----------------------------------------------------------------------------- radius search
def radius_neighbours(
    source: torch.Tensor,
    centres: torch.Tensor,
    radius: float,
    max_neighbours: int = 64,
    first_prefix: int = 2048,
) -> tuple[torch.Tensor, torch.Tensor]:
    """For each centre, the first `max_neighbours` source points (in index order) whose squared
    distance is < radius² (the CUDA torch-cluster ``radius`` rule).

    source (N, 3), centres (M, 3) float32. Returns ``index`` (M, max_neighbours) int64, ascending
    within a row and padded with -1, and ``count`` (M,) int64.

    Speed: a centre that already has `max_neighbours` hits among the first P source points has
    its answer, so the search runs on index prefixes: all centres on the first `first_prefix`
    points, then each unfinished centre on the prefix (x2 steps up to N) its first hit rate
    says should fill it, and on N if that was not enough. Each pass is a sorted-grid search
    (numpy): cell size `radius`, 9 contiguous runs of 3 cells per centre.
    """
    src = np.ascontiguousarray(source.detach().cpu().numpy())
    ctr = np.ascontiguousarray(centres.detach().cpu().numpy())
    n, m, k = src.shape[0], ctr.shape[0], max_neighbours
    index = np.full((m, k), -1, dtype=np.int64)
    count = np.zeros(m, dtype=np.int64)
    # pass 1 on a short prefix; then each unfinished centre goes to the shortest later prefix
    # (x2 steps up to N) at which its pass-1 hit rate predicts max_neighbours hits with margin
    prefix = min(n, max(int(first_prefix), 1))
    idx_p, cnt_p = _radius_grid(src[:prefix], ctr, radius, k)
    done = cnt_p >= k if prefix < n else np.ones(m, dtype=bool)
    index[done], count[done] = idx_p[done], cnt_p[done]
    todo = np.nonzero(~done)[0]
    need = np.minimum(n, prefix * 1.5 * k / np.maximum(cnt_p[todo], 0.5))
    steps = sorted({min(n, prefix * 2**i) for i in range(1, 24)})
    for step in steps:
        group = todo[need <= step] if step < n else todo
        if group.size == 0:
            continue
        idx_p, cnt_p = _radius_grid(src[:step], ctr[group], radius, k)
        ok = cnt_p >= k if step < n else np.ones(group.size, dtype=bool)
        index[group[ok]], count[group[ok]] = idx_p[ok], cnt_p[ok]
        finished = np.isin(todo, group[ok])
        todo, need = todo[~finished], np.maximum(need[~finished], step + 1)
        if todo.size == 0:
            break
    return torch.from_numpy(index), torch.from_numpy(count)


def _radius_grid(
    source: np.ndarray, centres: np.ndarray, radius: float, k: int, split: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """`radius_neighbours` for one source set, on a sorted grid of cell size radius / split:
    a centre's hits lie in the (2 split + 1)³ cells around its own, i.e. in (2 split + 1)²
    (x, y) columns, each a contiguous run of key-sorted points over 2 split + 1 cells in z."""
    n, m = source.shape[0], centres.shape[0]
    index = np.full((m, k), -1, dtype=np.int64)
    if n == 0 or m == 0:
        return index, np.zeros(m, dtype=np.int64)
    r = np.float32(radius)
    cell_m = np.float32(radius / split)
    lo = np.minimum(source.min(0), centres.min(0))
    # integer cells with a margin of `split` cells, so neighbour cells never leave the grid
    cell_src = np.floor((source - lo) / cell_m).astype(np.int64) + split
    cell_ctr = np.floor((centres - lo) / cell_m).astype(np.int64) + split
    dims = np.maximum(cell_src.max(0), cell_ctr.max(0)) + 2 * split + 1
    stride = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.int64)
    key_src = cell_src @ stride
    order = np.argsort(key_src, kind="stable")
    key_sorted = key_src[order]
    sx, sy, sz = (np.ascontiguousarray(source[order, a]) for a in range(3))
    span = range(-split, split + 1)
    column = np.array([dx * stride[0] + dy * stride[1] for dx in span for dy in span])
    query = (cell_ctr @ stride)[:, None] + column[None, :]  # (M, (2 split + 1)²)
    start = np.searchsorted(key_sorted, query - split, side="left")
    stop = np.searchsorted(key_sorted, query + split, side="right")
    run = (stop - start).ravel()
    total = int(run.sum())
    if total == 0:
        return index, np.zeros(m, dtype=np.int64)
    pos = np.arange(total) + np.repeat(start.ravel() - (np.cumsum(run) - run), run)
    per_centre = (stop - start).sum(1)
    d = sx[pos] - np.repeat(centres[:, 0], per_centre)
    d2 = d * d
    d = sy[pos] - np.repeat(centres[:, 1], per_centre)
    d2 += d * d
    d = sz[pos] - np.repeat(centres[:, 2], per_centre)
    d2 += d * d
    inside = d2 < r * r
    owner = np.repeat(np.arange(m, dtype=np.int64), per_centre)[inside]
    cand = order[pos[inside]]
    count = np.bincount(owner, minlength=m)
    # sort each centre's hits by index (the list is grouped by centre already), keep the first k
    key = owner * n + cand
    key.sort()
    owner, cand = np.divmod(key, n)
    rank = np.arange(key.shape[0]) - (np.cumsum(count) - count)[owner]
    keep = rank < k
    index[owner[keep], rank[keep]] = cand[keep]
    return index, np.minimum(count, k)


def radius_neighbours_bruteforce(
    source: torch.Tensor, centres: torch.Tensor, radius: float, max_neighbours: int = 64
) -> tuple[torch.Tensor, torch.Tensor]:
    """Dense O(N·M) reference of `radius_neighbours` (same outputs)."""
    r2 = torch.tensor(radius * radius, dtype=source.dtype)
    inside = squared_distance(centres[:, None, :], source[None, :, :]) < r2  # (M, N)
    index = torch.full((centres.shape[0], max_neighbours), -1, dtype=torch.long)
    count = torch.zeros(centres.shape[0], dtype=torch.long)
    for i in range(centres.shape[0]):
        js = torch.nonzero(inside[i]).reshape(-1)[:max_neighbours]
        index[i, : js.shape[0]] = js
        count[i] = js.shape[0]
    return index, count


# ----------------------------------------------------------------------------- interpolation
def knn_interpolate(
    features: torch.Tensor, source: torch.Tensor, target: torch.Tensor, k: int = 3
) -> torch.Tensor:
    """Inverse-squared-distance interpolation from the k nearest source points.

    features (N, C) at source (N, 3) -> (M, C) at target (M, 3); weights 1 / max(d², 1e-16)
    normalised over the k neighbours (so a coincident source point dominates).
    """
    k = min(k, source.shape[0])
    d2_all = squared_distance(target[:, None, :], source[None, :, :])  # (M, N)
    nn_index = torch.topk(d2_all, k, dim=1, largest=False).indices  # (M, k)
    d2 = squared_distance(source[nn_index], target[:, None, :])
    w = 1.0 / torch.clamp(d2, min=1e-16)
    return (features[nn_index] * w[..., None]).sum(1) / w.sum(1, keepdim=True)


def knn_interpolate_bruteforce(
    features: torch.Tensor, source: torch.Tensor, target: torch.Tensor, k: int = 3
) -> torch.Tensor:
    """Loop reference of `knn_interpolate` in float64."""
    f, s, t = features.double(), source.double(), target.double()
    out = torch.empty((t.shape[0], f.shape[1]), dtype=torch.float64)
    for i in range(t.shape[0]):
        d2 = ((s - t[i]) ** 2).sum(1)
        nn_index = torch.argsort(d2)[:k]
        w = 1.0 / torch.clamp(d2[nn_index], min=1e-16)
        out[i] = (f[nn_index] * w[:, None]).sum(0) / w.sum()
    return out.to(features.dtype)
