"""The real ContactDB maps of ../shared/contact_real: manifest loader, shares against the
README's figures, provenance, refusals (colour-mapped, truncated, unobserved, sha256, missing
file, a map of another object), and ICP registration (a moved copy, the cell_phone map)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from contactdb_files import write_contactdb_ply
from scipy.spatial.transform import Rotation

from contacthandover import assets
from contacthandover.cli import main as cli_main
from contacthandover.contacts import data
from contacthandover.contacts.maps import ContactMaps, load_mesh, load_object_maps, real_map_objects
from contacthandover.contacts.stats import contact_share
from contacthandover.contacts.voxelize import voxelize_mesh
from contacthandover.errors import InputError

# ../shared/contact_real/README.md: share of observed surface voxels in contact (64^3 voxels).
# Not apple (README 0.27): its map sits 3.6 mm off the mesh after the undo translation, so the
# README's loader gave a value to only 37 % of the surface voxels; registered (0.15 mm), 90 %
# are observed and the share is 0.19 (`test_apple_is_refined_by_registration`).
README_SHARES = {
    "cup": 0.12,
    "door_knob": 0.12,
    "flashlight": 0.35,
    "light_bulb": 0.11,
    "mouse": 0.16,
    "scissors": 0.10,
    "stapler": 0.09,
    "toothpaste": 0.33,
}
SMALL = "stapler"  # the smallest file (0.56 MB)


@pytest.fixture(scope="module")
def real_dir():
    try:
        return assets.real_contact_dir()
    except Exception as exc:  # pragma: no cover - only without the shared folder
        pytest.skip(f"no real maps here: {exc}")


def share_of(maps: ContactMaps) -> float:
    return float(contact_share(maps.labels[0][maps.surface]))


def test_manifest_lists_ten_maps_with_their_files(real_dir):
    entries = data.read_manifest(real_dir)
    manifest = json.loads((real_dir / "manifest.json").read_text())
    assert sorted(entries) == sorted(m["object"] for m in manifest["maps"])
    assert len(entries) == 10 and real_map_objects("real") == tuple(sorted(entries))
    for m in manifest["maps"]:
        e = entries[m["object"]]
        assert e.path.stat().st_size == m["bytes"] and e.participant is None
        assert e.fits_asset_mesh == m["fits_asset_mesh"]
        assert "graff" in e.source and "ContactDB" in e.source


def test_real_shares_match_the_readme(real_dir):
    for name, expected in README_SHARES.items():
        maps = load_object_maps(name, "real", cache=False)
        assert maps.contact_source == "contactdb" and len(maps.labels) == 1
        assert maps.participants.tolist() == [-1]
        # README figures are rounded; cup moves 0.8 mm by the ICP refinement (0.112)
        assert abs(share_of(maps) - expected) <= 0.01, (name, share_of(maps))
        prov = maps.provenance[0]
        assert prov["participant"] is None and prov["fit_residual_m"] < 0.001
        assert prov["sha256"] == assets.file_sha256(real_dir / f"{name}.ply")
        assert (prov["T_mesh_file"] is None) == (prov["frame"] == "undo_translation")


def test_apple_is_refined_by_registration(real_dir):
    maps = load_object_maps("apple", "real", cache=False)
    prov = maps.provenance[0]
    assert prov["frame"] == "registered" and prov["fit_residual_m"] < 0.0002
    observed = maps.labels[0][maps.surface] != 2
    assert observed.mean() > 0.85
    assert abs(share_of(maps) - 0.19) <= 0.006


def test_provenance_travels_into_maps_npz(real_dir, tmp_path):
    assert cli_main(["contact-maps", "--object", SMALL, "--contact-data", "real",
                     "--out", str(tmp_path)]) == 0  # fmt: skip
    maps = ContactMaps.load_npz(tmp_path / "maps.npz")
    prov = maps.provenance
    assert len(prov) == 1 and prov[0]["file"].endswith(f"{SMALL}.ply")
    assert prov[0]["source"].startswith("ContactDB") and prov[0]["participant"] is None
    rows = json.loads((tmp_path / "contact_maps.json").read_text())
    assert rows[0]["provenance"][0]["sha256"] == prov[0]["sha256"]


def test_cell_phone_is_registered_and_the_transform_recorded(real_dir):
    maps = load_object_maps("cell_phone", "real", cache=False)
    prov = maps.provenance[0]
    assert prov["frame"] == "registered"
    assert prov["fit_residual_m"] < data.REGISTRATION_MAX_RESIDUAL_M
    T = np.asarray(prov["T_mesh_file"])
    assert T.shape == (4, 4) and np.linalg.norm(T[:3, 3]) > 0.005  # it really moved
    assert 0.1 < share_of(maps) < 0.3


def _manifest_folder(tmp_path, real_dir, objects, edit=None):
    """A manifest folder in tmp_path linking (not copying) the real files."""
    manifest = json.loads((real_dir / "manifest.json").read_text())
    manifest["maps"] = [m for m in manifest["maps"] if m["object"] in objects]
    for m in manifest["maps"]:
        link = tmp_path / m["file"]
        if not link.exists():
            os.symlink(real_dir / m["file"], link)
    if edit:
        edit(manifest)
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    return tmp_path


def _written(tmp_path, name, vmap, rgb=None, red=None, vertices=None):
    red = np.round(255 * vmap.values).astype(np.uint8) if red is None else red
    verts = vmap.vertices if vertices is None else vertices
    return write_contactdb_ply(
        tmp_path / name, verts, np.zeros_like(verts), red, vmap.faces, rgb=rgb
    )


def test_refusals_are_one_line(real_dir, tmp_path, capsys):
    src = real_dir / f"{SMALL}.ply"
    vmap = data.read_contact_ply(src)
    mesh, source, _ = load_mesh(SMALL)
    # colour-mapped render (red, green, blue differ)
    from matplotlib import colormaps

    rgb = np.round(255 * colormaps["inferno"](vmap.values)[:, :3]).astype(np.uint8)
    cmapped = _written(tmp_path, "cmapped.ply", vmap, rgb=rgb)
    with pytest.raises(InputError, match="colour-mapped") as exc:
        data.read_contact_ply(cmapped)
    assert "\n" not in str(exc.value)
    # truncated
    trunc = tmp_path / "trunc.ply"
    trunc.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    with pytest.raises(InputError, match="truncated"):
        data.read_contact_ply(trunc)
    # nothing observed
    dark = _written(tmp_path, "dark.ply", vmap, red=np.zeros(len(vmap.values), np.uint8))
    vox = voxelize_mesh(mesh, name=SMALL)
    with pytest.raises(InputError, match="dark.ply: .*no observed value"):
        data.read_real_map(dark, SMALL, mesh, source, vox)

    # wrong sha256, missing file: at the CLI, exit 2 with one line
    def wrong_sha(m):
        m["maps"][0]["sha256"] = "0" * 64

    bad = _manifest_folder(tmp_path / "sha", real_dir, [SMALL], wrong_sha) if (
        (tmp_path / "sha").mkdir() or True) else None  # fmt: skip
    args = ["contact-maps", "--object", SMALL, "--contact-data", str(bad), "--no-cache",
            "--out", str(tmp_path / "o")]  # fmt: skip
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "sha256" in err and "differs" in err and len(err.splitlines()) == 1

    def missing(m):
        m["maps"][0]["file"] = "gone.ply"

    (tmp_path / "miss").mkdir()
    gone = _manifest_folder(tmp_path / "miss", real_dir, [SMALL], missing)
    args[4] = str(gone)
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "gone.ply" in err and "missing" in err and len(err.splitlines()) == 1

    # another object's map does not register onto this mesh: refused
    def as_scissors(m):
        m["maps"][0]["object"] = "scissors"

    (tmp_path / "other").mkdir()
    other = _manifest_folder(tmp_path / "other", real_dir, [SMALL], as_scissors)
    with pytest.raises(InputError, match="do not fit the 'scissors' mesh"):
        load_object_maps("scissors", other, cache=False)


def test_inferno_decoder_is_a_labelled_approximation(real_dir, tmp_path):
    vmap = data.read_contact_ply(real_dir / f"{SMALL}.ply")
    processed = np.nan_to_num(data.contactdb_sigmoid(vmap.values), nan=0.0)
    from matplotlib import colormaps

    rgb = np.round(255 * colormaps["inferno"](processed)[:, :3]).astype(np.uint8)
    path = _written(tmp_path, "render.ply", vmap, rgb=rgb)
    decoded = data.read_contact_ply(path, colour_map="inferno")
    assert decoded.kind == "inferno_approx"
    assert np.abs(decoded.values - processed).max() < 0.01
    raw_grey = data.read_contact_ply(real_dir / f"{SMALL}.ply")
    with pytest.raises(InputError, match="not matplotlib's inferno"):
        data.read_contact_ply(
            _written(tmp_path, "rgb.ply", raw_grey, rgb=np.tile([[0, 200, 0]], (len(rgb), 1))),
            colour_map="inferno",
        )


def test_registration_recovers_a_known_move(real_dir, tmp_path):
    vmap = data.read_contact_ply(real_dir / f"{SMALL}.ply")
    undo = data.undo_translation(SMALL)
    R_true = Rotation.from_rotvec(np.deg2rad(7.0) * np.array([1.0, 2.0, 3.0]) / np.sqrt(14))
    t_true = np.array([0.008, -0.005, 0.004])
    moved = R_true.apply(vmap.vertices - undo) + t_true + undo
    (tmp_path / "m").mkdir()
    path = _written(tmp_path / "m", f"{SMALL}.ply", vmap, vertices=moved)
    mesh, source, _ = load_mesh(SMALL)
    vox = voxelize_mesh(mesh, name=SMALL)
    real = data.read_real_map(path, SMALL, mesh, source, vox)
    assert real.frame_note == "registered" and real.residual_m < 0.002
    T = real.T_mesh_file  # mesh <- moved: should be the inverse of the move
    R_err = Rotation.from_matrix(T[:3, :3]) * R_true
    assert np.degrees(R_err.magnitude()) < 1.0
    t_inv = -R_true.inv().apply(t_true)
    assert np.linalg.norm(T[:3, 3] - t_inv) < 0.001
    # and the labels are those of the unmoved map
    ref = data.read_real_map(real_dir / f"{SMALL}.ply", SMALL, mesh, source, vox)
    s = vox.surface
    assert np.mean(real.labels[s] == ref.labels[s]) > 0.97


def test_training_on_the_shared_real_maps_is_refused(tmp_path):
    from contacthandover.commands import train_contacts
    from contacthandover.contacts.maps import resolve_contact_data

    for folder in ("real", resolve_contact_data("real")):
        with pytest.raises(InputError, match="evaluation data"):
            train_contacts.main(out=tmp_path / "m.pt", epochs=1, contact_data=folder)
