"""`contacthandover assets --download` against a local file:// mirror built from the assets."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from contacthandover import assets, download
from contacthandover.errors import AssetError


@pytest.fixture(scope="module")
def mirror(tmp_path_factory) -> Path:
    return download.build_mirror(assets.assets_root(), tmp_path_factory.mktemp("mirror"))


def test_manifest_covers_required_files():
    paths = {e["path"] for e in download.load_manifest()["files"]}
    assert set(assets.REQUIRED_FILES) <= paths
    for entry in download.load_manifest()["files"]:
        assert ("derived_from" in entry) != ("upstream_path" in entry)


def test_upstream_urls_are_pinned():
    manifest = download.load_manifest()
    entry = next(e for e in manifest["files"] if e["path"] == "fetch/robots/fetch.urdf")
    url = download.file_url(entry, manifest, mirror=None)
    assert url == (
        "https://raw.githubusercontent.com/ZebraDevs/fetch_ros/9c38de6/"
        "fetch_description/robots/fetch.urdf"
    )


def test_derived_fetch_urdf_matches_the_edited_file():
    root = assets.assets_root()
    derived = download.derive_fetch_pybullet_urdf((root / "fetch/robots/fetch.urdf").read_text())
    assert derived == (root / "fetch/robots/fetch_pybullet.urdf").read_text()


def test_download_from_file_mirror_verifies_and_is_found(mirror, tmp_path, monkeypatch):
    dest = tmp_path / "cache" / "contacthandover" / "assets"
    download.download_assets(dest=dest, mirror=mirror.as_uri(), progress=False)
    for entry in download.load_manifest()["files"]:
        assert download.sha256_of(dest / entry["path"]) == entry["sha256"]
    # the locator finds the cache when nothing else is there
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(assets, "REPO_ROOT", tmp_path / "nowhere" / "repo")
    assert assets.assets_root() == dest
    # a second run fetches nothing and still verifies
    download.download_assets(dest=dest, mirror=mirror.as_uri(), progress=False)


def test_corrupt_mirror_file_is_rejected(mirror, tmp_path):
    bad = tmp_path / "bad_mirror"
    download.build_mirror(mirror, bad)
    (bad / "human/human.urdf").write_text("<robot/>")
    with pytest.raises(AssetError, match="checksum mismatch for human/human.urdf"):
        download.download_assets(dest=tmp_path / "dest", mirror=bad.as_uri(), progress=False)
    assert not (tmp_path / "dest/human/human.urdf").exists()


def test_unreachable_mirror_gives_one_line_error(tmp_path):
    with pytest.raises(AssetError, match="download failed"):
        download.download_assets(
            dest=tmp_path / "d", mirror=(tmp_path / "none").as_uri(), progress=False
        )


def test_cli_download_exit_status(mirror, tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "c"))
    cmd = [
        sys.executable,
        "-m",
        "contacthandover.cli",
        "assets",
        "--download",
        "--mirror",
        (tmp_path / "missing").as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith("error: download failed")
    assert "Traceback" not in proc.stderr
