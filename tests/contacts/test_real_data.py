"""Real ContactDB formats: fixtures written in the real layouts, round trips, frames, scan."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from contactdb_files import write_contactdb_ply

from contacthandover.contacts.data import (
    npy_map_to_labels,
    ply_map_to_labels,
    read_contact_npy,
    read_contact_ply,
    scan_contact_data,
    undo_translation,
)
from contacthandover.contacts.maps import load_mesh, load_object_maps
from contacthandover.contacts.voxelize import surface_samples, voxelize_mesh
from contacthandover.errors import InputError, UnknownObjectError
from contacthandover.voxelgrid import frame_cube

OBJ = "hammer"
SPLIT_X_M = 0.05  # fixture contact: the handle beyond x = 5 cm (hammer mesh frame)


@pytest.fixture(scope="module")
def hammer():
    mesh, source, _ = load_mesh(OBJ)
    return mesh, source, voxelize_mesh(mesh, name=OBJ)


def contact_value(points_obj: np.ndarray) -> np.ndarray:
    """Fixture values in (0, 1]: hot (0.9) on the handle end, cool (0.1) elsewhere."""
    return np.where(points_obj[:, 0] > SPLIT_X_M, 0.9, 0.1)


def expected_ok(vox, labels) -> None:
    """Surface voxels clearly on either side of the split carry the fixture's label."""
    p = vox.frame.voxel_size_m
    ijk = np.argwhere(vox.surface)
    x = vox.frame.indices_to_points(ijk)[:, 0]
    lab = labels[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    assert np.all(lab[x > SPLIT_X_M + 1.5 * p] == 1)
    assert np.all(lab[x < SPLIT_X_M - 1.5 * p] == 0)
    assert np.all(labels[~vox.surface] == 2)


def dense(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh with edges under 2 mm, like ContactDB's dense scanned meshes."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=0.002)
    return trimesh.Trimesh(v, f, process=False)


def write_hammer_ply(path, mesh, shift, red=None):
    mesh = dense(mesh)
    verts = mesh.vertices + shift
    red = (255 * contact_value(mesh.vertices)).astype(np.uint8) if red is None else red
    return write_contactdb_ply(path, verts, mesh.vertex_normals, red, mesh.faces)


def test_ply_round_trip(tmp_path, hammer):
    mesh, _, _ = hammer
    path = write_hammer_ply(tmp_path / "full3_use" / f"{OBJ}.ply", mesh, undo_translation(OBJ))
    vmap = read_contact_ply(path)
    d = dense(mesh)
    np.testing.assert_array_equal(vmap.vertices, d.vertices + undo_translation(OBJ))
    np.testing.assert_array_equal(vmap.faces, d.faces)
    np.testing.assert_allclose(
        vmap.values, (255 * contact_value(d.vertices)).astype(np.uint8) / 255
    )


def test_ply_map_lands_on_the_centred_mesh(tmp_path, hammer):
    mesh, source, vox = hammer
    path = write_hammer_ply(tmp_path / "full3_use" / f"{OBJ}.ply", mesh, undo_translation(OBJ))
    expected_ok(vox, ply_map_to_labels(path, OBJ, mesh, source, vox))
    # A file already in the centred frame is recognised too.
    centred = write_hammer_ply(tmp_path / "c" / "full4_use" / f"{OBJ}.ply", mesh, np.zeros(3))
    expected_ok(vox, ply_map_to_labels(centred, OBJ, mesh, source, vox))


def test_unobserved_vertices_become_ignore(tmp_path, hammer):
    mesh, source, vox = hammer
    d = dense(mesh)
    red = (255 * contact_value(d.vertices)).astype(np.uint8)
    red[d.vertices[:, 0] < -0.03] = 0  # the head is not observed
    path = write_hammer_ply(tmp_path / "full3_use" / f"{OBJ}.ply", mesh, undo_translation(OBJ), red)
    labels = ply_map_to_labels(path, OBJ, mesh, source, vox)
    ijk = np.argwhere(vox.surface)
    x = vox.frame.indices_to_points(ijk)[:, 0]
    lab = labels[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    p = vox.frame.voxel_size_m
    assert np.all(lab[x < -0.03 - 1.5 * p] == 2)
    assert np.all(lab[x > SPLIT_X_M + 1.5 * p] == 1)


def write_hammer_npy(path, mesh, shift):
    """Rows x, y, z, c, X, Y, Z of a 64^3 voxelization in ContactDB's frame (its own framing:
    a cube on the shifted vertices with one voxel of margin): the voxels the surface crosses
    carry the value at their centre, a block of interior voxels c = 0."""
    shifted = mesh.copy()
    shifted.apply_translation(shift)
    frame = frame_cube(shifted.vertices, pad_voxels=1)
    samples = surface_samples(shifted, 0.3 * frame.voxel_size_m)
    ijk = np.unique(frame.points_to_indices(samples), axis=0)
    ijk = ijk[frame.inside(ijk)]
    pts = frame.indices_to_points(ijk)
    c = contact_value(pts - shift)
    interior = np.argwhere(np.ones((4, 4, 4), bool)) + 30
    rows = np.vstack(
        [
            np.column_stack([ijk, c, pts]),
            np.column_stack([interior, np.zeros(len(interior)), frame.indices_to_points(interior)]),
        ]
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, rows.astype(np.float64))
    return path, rows


def test_npy_round_trip_and_map(tmp_path, hammer):
    mesh, source, vox = hammer
    path, rows = write_hammer_npy(
        tmp_path / f"full5_use_{OBJ}_solid.npy", mesh, undo_translation(OBJ)
    )
    back = read_contact_npy(path)
    np.testing.assert_array_equal(back.ijk, rows[:, :3].astype(int))
    np.testing.assert_array_equal(back.values, rows[:, 3])
    np.testing.assert_array_equal(back.points, rows[:, 4:])
    expected_ok(vox, npy_map_to_labels(path, OBJ, mesh, source, vox))


def test_scan_and_load_real_maps(tmp_path, hammer):
    mesh, _, vox = hammer
    write_hammer_ply(tmp_path / "full3_use" / f"{OBJ}.ply", mesh, undo_translation(OBJ))
    write_hammer_ply(tmp_path / "full3_handoff" / f"{OBJ}.ply", mesh, undo_translation(OBJ))
    write_hammer_npy(tmp_path / f"full5_use_{OBJ}_solid.npy", mesh, undo_translation(OBJ))
    found = scan_contact_data(tmp_path)
    assert sorted(found) == [OBJ] and sorted(found[OBJ]) == [3, 5]
    maps = load_object_maps(OBJ, contact_data=tmp_path)
    assert maps.contact_source == "contactdb"
    assert maps.participants.tolist() == [3, 5]
    for labels in maps.labels:
        expected_ok(vox, labels)
    with pytest.raises(InputError, match="no map of 'mug'"):
        load_object_maps("mug", contact_data=tmp_path)


def test_bad_files_give_one_line_errors(tmp_path, hammer):
    mesh, source, vox = hammer
    # PLY without colours
    no_colour = tmp_path / "full1_use" / f"{OBJ}.ply"
    no_colour.parent.mkdir(parents=True)
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(mesh.vertices)}\n"
        "property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    no_colour.write_bytes(header.encode() + mesh.vertices.astype("<f8").tobytes())
    with pytest.raises(InputError, match="no 'red' colour"):
        read_contact_ply(no_colour)
    ascii_ply = tmp_path / "a.ply"
    ascii_ply.write_text("ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
    with pytest.raises(InputError, match="binary_little_endian"):
        read_contact_ply(ascii_ply)
    bad_npy = tmp_path / f"full1_use_{OBJ}_solid.npy"
    np.save(bad_npy, np.zeros((10, 6)))
    with pytest.raises(InputError, match=r"expected \(N, 7\)"):
        read_contact_npy(bad_npy)
    # Another object's map for the hammer does not fit its mesh: a 6 cm ball seen on some of
    # its vertices (no face fully observed, so no face samples: the refusal's ICP runs on the
    # vertices, seconds instead of minutes for 5000 samples far from the hammer's surface).
    other = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    red = np.where(np.arange(len(other.vertices)) % 2 == 0, 100, 200).astype(np.uint8)
    for face in other.faces:
        if red[face].all():
            red[face[0]] = 0
    wrong = write_contactdb_ply(
        tmp_path / "w" / "full2_use" / f"{OBJ}.ply",
        other.vertices,
        other.vertex_normals,
        red,
        other.faces,
    )
    with pytest.raises(InputError, match="do not fit"):
        ply_map_to_labels(wrong, OBJ, mesh, source, vox)
    unknown = tmp_path / "u" / "full2_use" / "spaceship.ply"
    write_hammer_ply(unknown, mesh, np.zeros(3))
    with pytest.raises(UnknownObjectError, match="spaceship"):
        scan_contact_data(tmp_path / "u")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no ContactDB map"):
        scan_contact_data(tmp_path / "empty")
