"""Download the assets from their upstream repositories (or a mirror) and verify them.

`assets_manifest.json` (made by ``scripts/make_asset_manifest.py``) lists every file with its
sha256, size and upstream location (repository, pinned commit, path). Files that exist in no
upstream repository (``derived_from``) are rebuilt from their source file here, by the same
edits that were made by hand, and verified like the rest.
"""

from __future__ import annotations

import json
import logging
import re
import shutil
import tempfile
import urllib.error
import urllib.request
from pathlib import Path

from contacthandover.assets import cache_dir
from contacthandover.assets import file_sha256 as sha256_of
from contacthandover.errors import AssetError

log = logging.getLogger(__name__)
MANIFEST = Path(__file__).with_name("assets_manifest.json")


def load_manifest() -> dict:
    """The asset manifest shipped with the package."""
    try:
        return json.loads(MANIFEST.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise AssetError(f"asset manifest unreadable ({MANIFEST}): {exc}") from exc


def derive_fetch_pybullet_urdf(fetch_urdf: str) -> str:
    """``fetch_pybullet.urdf`` from upstream ``fetch.urdf``: relative mesh paths, the base's
    collision STL as its visual (``base_link.dae`` is not distributed), a unique name for every
    material (PyBullet merges unnamed ones), non-zero finger inertias."""
    text = fetch_urdf.replace("package://fetch_description/meshes/", "../meshes/")
    text = text.replace("../meshes/base_link.dae", "../meshes/base_link_collision.STL")
    counter = iter(range(1, 10_000))
    text = re.sub(
        r'<material name="">', lambda _: f'<material name="fetch_mat{next(counter)}">', text
    )
    text = text.replace(
        '<inertia ixx="0.002" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />',
        '<inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002" />',
    )
    return text


DERIVERS = {"fetch/robots/fetch_pybullet.urdf": derive_fetch_pybullet_urdf}


def file_url(entry: dict, manifest: dict, mirror: str | None) -> str:
    """Where one manifest entry is fetched from: the mirror (assets layout) or upstream."""
    if mirror:
        return mirror.rstrip("/") + "/" + entry["path"]
    src = manifest["sources"][entry["source"]]
    return manifest["url_template"].format(
        repo=src["repo"], commit=src["commit"], upstream_path=entry["upstream_path"]
    )


def _fetch(url: str, dest: Path, timeout_s: float) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(dest.suffix + ".part")
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp, open(tmp, "wb") as out:
            shutil.copyfileobj(resp, out)
    except (urllib.error.URLError, OSError, ValueError) as exc:
        tmp.unlink(missing_ok=True)
        reason = getattr(exc, "reason", exc)
        raise AssetError(
            f"download failed for {url}: {reason}; check the network or use --mirror"
        ) from exc
    tmp.replace(dest)


def download_assets(
    dest: Path | None = None,
    mirror: str | None = None,
    timeout_s: float = 60.0,
    progress: bool = True,
) -> Path:
    """Fetch every manifest file into `dest` (default: the user cache's ``assets``), skip
    files already present with the right sha256, rebuild derived files, verify all.

    Returns the destination folder; raises `AssetError` on a failed download or a checksum
    mismatch (the bad file is removed so a retry fetches it again)."""
    manifest = load_manifest()
    dest = Path(dest) if dest else cache_dir() / "assets"
    dest.mkdir(parents=True, exist_ok=True)
    entries = manifest["files"]
    plain = [e for e in entries if "derived_from" not in e]
    derived = [e for e in entries if "derived_from" in e]
    try:
        from tqdm import tqdm

        iterator = tqdm(plain, desc="assets", unit="file", disable=not progress)
    except ImportError:  # pragma: no cover
        iterator = plain
    fetched = 0
    for entry in iterator:
        target = dest / entry["path"]
        if target.is_file() and sha256_of(target) == entry["sha256"]:
            continue
        _fetch(file_url(entry, manifest, mirror), target, timeout_s)
        fetched += 1
        _verify(target, entry)
    for entry in derived:
        target = dest / entry["path"]
        source = dest / entry["derived_from"]
        target.write_text(DERIVERS[entry["path"]](source.read_text()))
        _verify(target, entry)
    log.info(
        "assets in %s: %d fetched, %d already present, %d derived",
        dest,
        fetched,
        len(plain) - fetched,
        len(derived),
    )
    return dest


def _verify(path: Path, entry: dict) -> None:
    digest = sha256_of(path)
    if digest != entry["sha256"]:
        path.unlink(missing_ok=True)
        raise AssetError(
            f"checksum mismatch for {entry['path']} (got {digest[:12]}, expected "
            f"{entry['sha256'][:12]}); the upstream file changed or the download "
            "was corrupted"
        )


def build_mirror(assets: Path, mirror_dir: Path | None = None) -> Path:
    """Copy an assets folder into a mirror folder laid out as the manifest expects (for tests
    and for hosting a mirror); returns the folder."""
    mirror_dir = Path(mirror_dir or tempfile.mkdtemp(prefix="contacthandover-mirror-"))
    for entry in load_manifest()["files"]:
        if "derived_from" in entry:
            continue
        out = mirror_dir / entry["path"]
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(Path(assets) / entry["path"], out)
    return mirror_dir
