"""``--object PATH``: a user's mesh file checked, scaled, repaired and cached by its sha256;
each bad input is one line, exit 2, nothing written. The generated mug's end-to-end handover
is tests/test_examples.py::test_own_object (the example a user runs)."""

from __future__ import annotations

import json
import re
import struct

import numpy as np
import pytest
import trimesh

from contacthandover import assets, cli, user_mesh
from contacthandover.contacts.user_maps import load_user_maps
from contacthandover.errors import InputError, UnknownObjectError


def register(path, scale=1.0):
    return user_mesh.register_mesh(path, scale, assets.cache_dir())


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """``assets.cache_dir()`` under ``tmp_path``: the user's cache is never touched."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    return assets.cache_dir()


@pytest.fixture
def mug_file(tmp_path):
    folder = tmp_path / "user"
    folder.mkdir()
    path = folder / "my mug.obj"
    user_mesh.mug_like_mesh().export(str(path))
    return path


def test_mug_like_mesh_is_a_closed_mug():
    mug = user_mesh.mug_like_mesh()
    assert mug.is_watertight and mug.volume > 0
    assert np.allclose(mug.extents, [0.115, 0.08, 0.095], atol=2e-3)
    # open top: a ray down the axis enters at the inner floor, not at the rim height
    hit, _, _ = mug.ray.intersects_location([[0, 0, 0.2]], [[0, 0, -1]])
    assert np.isclose(hit[:, 2].max(), 0.006, atol=1e-4)


def test_register_caches_by_sha256_not_beside_the_file(cache, mug_file):
    entry = register(mug_file)
    sha = assets.file_sha256(mug_file)
    assert entry.name == f"mesh:my_mug-{sha[:12]}"
    assert entry.folder.parent == cache / "user_meshes"
    assert sorted(p.name for p in mug_file.parent.iterdir()) == ["my mug.obj"]
    meta = json.loads((entry.folder / "meta.json").read_text())
    assert meta["source_sha256"] == sha and meta["scale"] == 1.0
    asset = assets.resolve_object(entry.name)
    assert asset.source == "mesh" and asset.mesh_path == entry.mesh_path
    assert trimesh.load(asset.mesh_path).is_watertight
    again = register(mug_file)
    assert again == entry  # reused, not rebuilt


def test_damaged_entry_is_rebuilt(cache, mug_file, caplog):
    entry = register(mug_file)
    entry.mesh_path.write_bytes(entry.mesh_path.read_bytes()[:200])  # cut short
    rebuilt = register(mug_file)
    assert trimesh.load(rebuilt.mesh_path).is_watertight
    assert any("rebuilding" in r.getMessage() for r in caplog.records)


def test_millimetres_refused_with_the_scale_hint_then_scaled(cache, tmp_path):
    path = tmp_path / "mug_mm.stl"
    user_mesh.mug_like_mesh().apply_scale(1000.0).export(str(path))
    with pytest.raises(InputError, match=r"--object-scale 0\.001") as info:
        register(path)
    assert "\n" not in str(info.value)
    entry = register(path, scale=0.001)
    assert entry.name.endswith("-x0.001") and entry.scale == 0.001
    assert np.allclose(trimesh.load(entry.mesh_path).extents, [0.115, 0.08, 0.095], atol=2e-3)


def test_too_small_refused_with_a_factor(cache, tmp_path):
    path = tmp_path / "tiny.ply"
    trimesh.creation.box([0.01, 0.01, 0.005]).export(str(path))
    with pytest.raises(InputError, match=r"below 2 cm.*--object-scale"):
        register(path)
    assert register(path, scale=5.0).extents_m == pytest.approx((0.05, 0.05, 0.025))


def test_hole_is_filled_open_surface_refused(cache, tmp_path):
    box = trimesh.creation.box([0.05, 0.05, 0.05])
    holed = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)  # one triangle off
    path = tmp_path / "holed.stl"
    holed.export(str(path))
    entry = register(path)
    assert "filled holes" in entry.repairs
    assert trimesh.load(entry.mesh_path).volume == pytest.approx(0.05**3, rel=1e-6)
    tube = trimesh.creation.cylinder(0.03, 0.1, sections=24)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5  # the side only: both ends open
    path = tmp_path / "tube.stl"
    trimesh.Trimesh(tube.vertices, tube.faces[keep]).export(str(path))
    with pytest.raises(InputError, match="not watertight"):
        register(path)


def test_inside_out_mesh_turned_outward(cache, tmp_path):
    box = trimesh.creation.box([0.05, 0.04, 0.03])
    box.invert()
    path = tmp_path / "inverted.obj"
    box.export(str(path))
    entry = register(path)
    assert trimesh.load(entry.mesh_path).volume == pytest.approx(0.05 * 0.04 * 0.03)


def test_unregistered_name_and_scale_on_a_catalogue_name():
    with pytest.raises(UnknownObjectError, match="--object PATH"):
        assets.resolve_object("mesh:nothing-000000000000")
    with pytest.raises(InputError, match="mesh file only"):
        user_mesh.object_name("mug", 0.5, assets.cache_dir())


def _bad_files(tmp_path):
    text = tmp_path / "notes.obj"
    text.write_text("this is not a mesh\nat all\n")
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\x00\x01")
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"\0" * 80 + struct.pack("<I", 0))
    cloud = tmp_path / "scan.ply"
    trimesh.PointCloud(np.random.default_rng(0).uniform(0, 0.1, (200, 3))).export(str(cloud))
    return {
        "missing": (tmp_path / "nowhere" / "mug.obj", "no such file"),
        "not a mesh": (text, "no triangles"),
        "garbage": (garbage, "not a readable mesh"),
        "empty": (empty, "no triangles|not a readable mesh"),
        "point cloud": (cloud, "point cloud without faces"),
    }


@pytest.mark.parametrize(
    "case", ["missing", "not a mesh", "garbage", "empty", "point cloud", "wrong suffix", "scale"]
)
@pytest.mark.parametrize("command", ["handover", "perceive", "predict-contacts", "grasps"])
def test_bad_input_one_line_exit_2_nothing_written(case, command, cache, tmp_path, capsys):
    files = _bad_files(tmp_path)
    if case == "wrong suffix":
        path, pattern = tmp_path / "mug.step", "unknown mesh format"
        path.write_text("ISO-10303-21;\n")
    elif case == "scale":
        path, pattern = tmp_path / "mug.obj", "--object-scale must be"
        user_mesh.mug_like_mesh().export(str(path))
    else:
        path, pattern = files[case]
    out = tmp_path / "out"
    argv = [command, "--object", str(path), "--out", str(out)]
    if case == "scale":
        argv += ["--object-scale", "-1"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert re.search(pattern, err), err
    assert not out.exists()
    assert not (cache / "user_meshes").exists() or not any((cache / "user_meshes").iterdir())


def test_benchmark_bad_mesh_exit_2(cache, tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["benchmark", "--objects", f"mug,{tmp_path / 'none.obj'}", "--out", str(out)]
    assert cli.main(argv) == 2
    assert "no such file" in capsys.readouterr().err
    assert not out.exists()


def write_map_ply(path, mesh, red):
    """A per-vertex contact map in ContactDB's PLY layout (binary little-endian; x y z nx ny
    nz doubles, red green blue uchar, the raw value in all three; uchar-count face lists)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"]
    vdt = np.dtype([(n, "<f8") for n in names[:6]] + [(n, "u1") for n in names[6:]])
    v = np.zeros(len(mesh.vertices), vdt)
    for i, n in enumerate(names[:3]):
        v[n] = mesh.vertices[:, i]
        v[names[3 + i]] = mesh.vertex_normals[:, i]
    v["red"] = v["green"] = v["blue"] = red
    f = np.zeros(len(mesh.faces), np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    f["n"], f["i"] = 3, mesh.faces
    props = "".join(f"property double {n}\n" for n in names[:6])
    props += "".join(f"property uchar {n}\n" for n in names[6:])
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n{props}"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    path.write_bytes(header.encode() + v.tobytes() + f.tobytes())
    return path


def handle_map(folder, mesh, stem="my_mug", participant=1):
    """A map of the mug's handle (x > 0.045 m in the mesh frame at 1:1) as `stem`'s."""
    mesh = mesh.subdivide().subdivide()  # denser vertices: the map covers the surface
    handle = mesh.vertices[:, 0] > 0.045 * (mesh.extents[0] / 0.115)
    red = np.where(handle, 250, 20).astype(np.uint8)
    return write_map_ply(folder / f"full{participant}_use" / f"{stem}.ply", mesh, red), mesh


def test_user_contact_maps_in_the_mesh_files_frame_and_units(cache, tmp_path):
    """The user's own map of their mesh (``--contact-data``), given in the file's own units
    (millimetres here, with --object-scale 0.001): labels on the handle, cached."""
    mm = user_mesh.mug_like_mesh()
    mm.apply_scale(1000.0)
    path = tmp_path / "my_mug.stl"
    mm.export(str(path))
    name = register(path, 0.001).name
    data = tmp_path / "maps"
    handle_map(data, mm)
    maps = load_user_maps(name, data, cache)
    assert maps.contact_source == "user" and maps.labels.shape == (1, 64, 64, 64)
    assert maps.provenance[0]["source"] == "user map" and maps.provenance[0]["participant"] == 1
    contacts = maps.contact_points_obj(0)
    assert len(contacts) > 20 and contacts[:, 0].min() > 0.035  # on the handle side, metres
    assert (maps.labels[0][maps.surface] == 0).sum() > 5 * len(contacts)  # the cup: no contact
    assert len(list((cache / "contact_maps").glob("*-user-*.npz"))) == 1
    again = load_user_maps(name, data, cache)  # from the cache
    assert np.array_equal(again.labels, maps.labels)


def test_user_contact_maps_bad_input_one_line_exit_2(cache, tmp_path, capsys):
    path = tmp_path / "my_mug.obj"
    user_mesh.mug_like_mesh().export(str(path))
    name = register(path).name
    other = tmp_path / "other"
    handle_map(other, user_mesh.mug_like_mesh(), stem="your_mug")
    mm = tmp_path / "mm"
    big = user_mesh.mug_like_mesh()
    big.apply_scale(1000.0)
    handle_map(mm, big)  # millimetres for a mesh in metres
    garbled = tmp_path / "garbled"
    (garbled / "full1_use").mkdir(parents=True)
    (garbled / "full1_use" / "my_mug.ply").write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    cases = [
        (other, "no map of 'my_mug' (the mesh file's name)"),
        (mm, "mm from the mesh (median); give them in the mesh file's own frame and units"),
        (garbled, "my_mug.ply"),
    ]
    for folder, pattern in cases:
        with pytest.raises(InputError, match=re.escape(pattern)) as info:
            load_user_maps(name, folder, cache)
        assert "\n" not in str(info.value)
        out = tmp_path / "out"
        for argv in (
            ["handover", "--object", str(path), "--contact-data", str(folder)],
            ["benchmark", "--objects", str(path), "--seeds", "0", "--methods", "ours"]
            + ["--contact-data", str(folder)],
        ):
            assert cli.main([*argv, "--out", str(out)]) == 2, argv[0]
            err = capsys.readouterr().err.strip()
            assert err.startswith("error: ") and "\n" not in err and pattern in err, err
            assert not out.exists()


def test_handover_scored_on_the_users_own_map(cache, tmp_path):
    """The generated mug handed over with the user's map of its handle: the metrics are
    read against that map (``contact_source: user``, its file in the provenance)."""
    path = tmp_path / "my_mug.obj"
    user_mesh.mug_like_mesh().export(str(path))
    ply, _ = handle_map(tmp_path / "maps", user_mesh.mug_like_mesh())
    out = tmp_path / "out"
    argv = ["handover", "--object", str(path), "--contact-data", str(tmp_path / "maps")]
    argv += ["--method", "ours", "--pipeline.take.no-enabled", "--pipeline.no-save-pictures"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["contact_source"] == "user"
    truth = result["ground_truth_maps"]
    assert truth["source"] == "user" and truth["maps"] == 1
    assert truth["provenance"][0]["file"] == str(ply)
    assert result["visibility"] is not None and result["reachability"] is not None
