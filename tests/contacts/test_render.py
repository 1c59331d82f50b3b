"""Shaded contact pictures: colours where the contacts are, a light background, no holes."""

from __future__ import annotations

import numpy as np

from contacthandover.contacts.render import (
    NO_CONTACT_RGB,
    NO_VALUE_RGB,
    contact_rgb,
    panel_grid,
    render,
    sample_surface,
    values_on_samples,
)


def test_colours_of_values():
    rgb = contact_rgb(np.array([0.0, 1.0, np.nan]))
    np.testing.assert_allclose(rgb[0], NO_CONTACT_RGB)
    np.testing.assert_allclose(rgb[2], NO_VALUE_RGB)
    assert rgb[1, 0] > 0.5 and rgb[1, 1] < 0.1  # dark red


def test_sphere_half_in_contact_seen_from_both_sides(sphere_mesh, tmp_path):
    samples = sample_surface(sphere_mesh, size_px=120)
    pts = sphere_mesh.vertices
    values = values_on_samples(samples, pts, (pts[:, 0] > 0).astype(float), 0.01)
    half = 0.06
    front = render(samples, values, (0.0, 0.0), 120, np.zeros(3), half)  # from +x
    back = render(samples, values, (0.0, 180.0), 120, np.zeros(3), half)  # from -x
    object_px = np.any(front < 0.999, axis=2)
    # the silhouette is the disc of radius r, filled (no background holes inside)
    expected = np.pi * 0.05**2 / (2 * half) ** 2 * 120**2
    assert abs(object_px.sum() - expected) < 0.06 * expected
    yy, xx = np.mgrid[:120, :120]
    disc = (xx - 59.5) ** 2 + (yy - 59.5) ** 2 < (0.045 / (2 * half) * 119) ** 2
    assert object_px[disc].all()
    assert np.all(front[0, 0] == 1.0) and np.all(back[-1, -1] == 1.0)  # light background
    red = (front[..., 0] > front[..., 1] + 0.3)[disc].mean()
    grey = (np.abs(back[..., 0] - back[..., 1]) < 0.05)[disc].mean()
    assert red > 0.95 and grey > 0.95
    panel_grid(
        sphere_mesh, [("half", pts, (pts[:, 0] > 0).astype(float), 0.01)], tmp_path / "p.png", "t"
    )
    assert (tmp_path / "p.png").stat().st_size > 5000
