"""The contact-maps command: files, keys, frame and bad arguments."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.commands.contact_maps import main
from contacthandover.contacts.maps import ContactMaps, load_object_maps
from contacthandover.errors import InputError


def test_object_writes_npz_and_sheet(tmp_path):
    assert main(object="knife", out=tmp_path) == 0
    with np.load(tmp_path / "maps.npz") as z:
        assert z["labels"].shape[1:] == (64, 64, 64) and z["labels"].dtype == np.uint8
        assert len(z["participants"]) == len(z["labels"]) == 49
        assert str(z["contact_source"]) == "synthetic"
        T = z["T_obj_grid"]
        size = float(z["voxel_size_m"])
    assert (tmp_path / "maps.png").stat().st_size > 10_000
    # T_obj_grid and voxel_size_m say where each voxel is on the mesh (mesh-file frame).
    import trimesh

    from contacthandover import assets

    mesh = trimesh.load(assets.resolve_object("knife").mesh_path, force="mesh")
    maps = ContactMaps.load_npz(tmp_path / "maps.npz")
    ijk = np.argwhere(maps.surface)
    centres = (ijk + 0.5) * size @ T[:3, :3].T + T[:3, 3]
    _, d, _ = trimesh.proximity.closest_point(mesh, centres[::7])
    assert d.max() < size
    # The cache returns the same maps.
    again = load_object_maps("knife")
    np.testing.assert_array_equal(again.labels, maps.labels)


def test_needs_object_or_all(tmp_path):
    with pytest.raises(InputError, match="either"):
        main(out=tmp_path)
    with pytest.raises(InputError, match="either"):
        main(object="mug", all=True, out=tmp_path)
