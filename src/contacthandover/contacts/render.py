"""Contact pictures that can be read: the object as a shaded surface coloured by contact.

Pure numpy (no renderer, no simulator): the mesh surface is sampled densely, each sample gets
the contact value of the nearest point of a map (voxel centres, fused-surface points, ...),
and the samples are splatted into an orthographic z-buffer from a view direction, with
Lambert shading and a light background; pixels left between samples inside the silhouette
are filled from their nearest neighbour.

Colours (`contact_rgb`): no contact light grey, contact dark red through orange (value 0..1:
frequency, probability or a 0/1 label), no value (unobserved, too far from any map point) pale
blue.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

BACKGROUND_RGB = (1.0, 1.0, 1.0)
NO_VALUE_RGB = np.array([0.70, 0.80, 0.92])
NO_CONTACT_RGB = np.array([0.82, 0.82, 0.80])
# value 0 -> light grey, 0.5 -> orange, 1 -> dark red
_STOPS = np.array([0.0, 0.35, 0.7, 1.0])
_COLOURS = np.array([NO_CONTACT_RGB, [0.98, 0.72, 0.35], [0.90, 0.30, 0.10], [0.60, 0.02, 0.05]])
# two views: from the front-left above, and from the back-right below (elevation, azimuth deg)
VIEWS_DEG = ((30.0, -60.0), (-25.0, 120.0))


def contact_rgb(values: np.ndarray) -> np.ndarray:
    """(N,) values in [0, 1] (NaN = no value) -> (N, 3) RGB in [0, 1] (see module doc)."""
    v = np.asarray(values, dtype=float)
    out = np.empty((len(v), 3))
    ok = np.isfinite(v)
    x = np.clip(v[ok], 0.0, 1.0)
    for c in range(3):
        out[ok, c] = np.interp(x, _STOPS, _COLOURS[:, c])
    out[~ok] = NO_VALUE_RGB
    return out


@dataclass(frozen=True)
class SurfaceSamples:
    """Dense samples of a mesh surface: points (N, 3) and unit face normals (N, 3), in the
    frame of the mesh (metres)."""

    points: np.ndarray
    normals: np.ndarray


def sample_surface(
    mesh: trimesh.Trimesh, size_px: int = 240, per_px: float = 3.0
) -> SurfaceSamples:
    """About ``per_px`` samples per pixel of a ``size_px`` picture of the mesh (capped)."""
    pixel = float(np.ptp(mesh.vertices, axis=0).max()) * 1.15 / size_px
    n = int(np.clip(per_px * mesh.area / pixel**2, 20_000, 400_000))
    points, face = trimesh.sample.sample_surface(mesh, n, seed=0)
    return SurfaceSamples(np.asarray(points), mesh.face_normals[face])


def values_on_samples(
    samples: SurfaceSamples, points: np.ndarray, values: np.ndarray, max_dist_m: float
) -> np.ndarray:
    """(N,) mean value of the (up to 4) nearest of ``points`` (K, 3) (same frame) within
    ``max_dist_m`` of every sample, ignoring NaN values; NaN where none qualifies."""
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        return np.full(len(samples.points), np.nan)
    k = min(4, len(points))
    d, idx = cKDTree(points).query(samples.points, k=k)
    d, idx = d.reshape(len(d), k), idx.reshape(len(idx), k)
    vals = np.asarray(values, dtype=float)[idx]
    ok = (d <= max_dist_m) & np.isfinite(vals)
    total = np.where(ok, vals, 0.0).sum(axis=1)
    count = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _view_basis(elev_deg: float, azim_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and towards-the-viewer unit vectors of a view (z up, like matplotlib's)."""
    el, az = np.deg2rad(elev_deg), np.deg2rad(azim_deg)
    toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], toward)
    right /= np.linalg.norm(right)
    up = np.cross(toward, right)
    return right, up, toward


def render(
    samples: SurfaceSamples,
    values: np.ndarray,
    view_deg: tuple[float, float],
    size_px: int = 240,
    centre: np.ndarray | None = None,
    half_extent_m: float | None = None,
) -> np.ndarray:
    """(size_px, size_px, 3) float RGB picture of the samples coloured by ``values`` (see
    `contact_rgb`), seen along ``view_deg`` (elevation, azimuth), shaded, light background."""
    right, up, toward = _view_basis(*view_deg)
    p = samples.points
    centre = p.mean(axis=0) if centre is None else centre
    half = 0.55 * float(np.ptp(p, axis=0).max()) if half_extent_m is None else half_extent_m
    q = p - centre
    u = ((q @ right) / (2 * half) + 0.5) * (size_px - 1)
    v = (0.5 - (q @ up) / (2 * half)) * (size_px - 1)
    depth = -(q @ toward)  # smaller is nearer the viewer
    iu, iv = np.round(u).astype(int), np.round(v).astype(int)
    ok = (iu >= 0) & (iu < size_px) & (iv >= 0) & (iv < size_px)
    pix = iv[ok] * size_px + iu[ok]
    order = np.lexsort((depth[ok], pix))  # per pixel, nearest first
    pix_sorted = pix[order]
    first = np.ones(len(order), bool)
    first[1:] = pix_sorted[1:] != pix_sorted[:-1]
    winner = np.flatnonzero(ok)[order[first]]
    # shading: two-sided Lambert, light from the viewer's upper left
    light = toward + 0.5 * up - 0.4 * right
    light /= np.linalg.norm(light)
    n = samples.normals[winner]
    lam = np.abs(n @ light)
    shade = 0.58 + 0.42 * lam
    rgb = contact_rgb(np.asarray(values, dtype=float)[winner]) * shade[:, None]
    img = np.empty((size_px * size_px, 3))
    img[:] = BACKGROUND_RGB
    filled = np.zeros(size_px * size_px, bool)
    img[pix_sorted[first]] = rgb
    filled[pix_sorted[first]] = True
    img = img.reshape(size_px, size_px, 3)
    filled = filled.reshape(size_px, size_px)
    # fill the gaps between samples inside the silhouette from the nearest filled pixel
    inside = ndimage.binary_closing(filled, structure=np.ones((3, 3)), iterations=2)
    holes = inside & ~filled
    if holes.any():
        _, (ii, jj) = ndimage.distance_transform_edt(~filled, return_indices=True)
        img[holes] = img[ii[holes], jj[holes]]
    return np.clip(img, 0.0, 1.0)


def panel_grid(
    mesh: trimesh.Trimesh,
    panels: list[tuple[str, np.ndarray, np.ndarray, float]],
    path,
    title: str,
    views: tuple[tuple[float, float], ...] = VIEWS_DEG,
    size_px: int = 240,
    legend: str = "contact frequency, probability or label: grey 0 -> orange -> dark red 1",
) -> None:
    """A PNG with one column per panel (title, points (K, 3), values (K,), max distance m) and
    one row per view, all in the mesh's frame and scale; a colour bar and ``legend`` below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    samples = sample_surface(mesh, size_px)
    lo, hi = mesh.bounds
    centre = 0.5 * (lo + hi)
    half = 0.51 * float(np.linalg.norm(hi - lo))  # the bounding box fits every view
    cols, rows = len(panels), len(views)
    width = max(2.7 * cols, 6.0)
    fig, axes = plt.subplots(
        rows, cols, figsize=(width, 2.7 * rows + 0.8), squeeze=False, facecolor="white"
    )
    for c, (name, pts, vals, max_dist) in enumerate(panels):
        on = values_on_samples(samples, pts, vals, max_dist)
        for r, view in enumerate(views):
            ax = axes[r, c]
            ax.imshow(render(samples, on, view, size_px, centre, half), interpolation="bilinear")
            ax.set_xticks([])
            ax.set_yticks([])
            for spine in ax.spines.values():
                spine.set_visible(False)
            if r == 0:
                ax.set_title("\n".join(textwrap.wrap(name, 30)), fontsize=8.5)
            if c == 0:
                ax.set_ylabel(f"view {r + 1}: elev {view[0]:.0f}°, azim {view[1]:.0f}°", fontsize=7)
    cmap = ListedColormap(contact_rgb(np.linspace(0, 1, 256)))
    sm = plt.cm.ScalarMappable(cmap=cmap)
    fig.subplots_adjust(left=0.05, right=0.98, top=0.86, bottom=0.2, wspace=0.04, hspace=0.04)
    cax = fig.add_axes([0.25, 0.1, 0.5, 0.025])
    bar = fig.colorbar(sm, cax=cax, orientation="horizontal")
    bar.ax.tick_params(labelsize=7)
    bar.set_label(f"{legend}\npale blue: no value (unobserved)", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=90, facecolor="white")
    plt.close(fig)
