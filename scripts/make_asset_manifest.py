"""Regenerate `src/contacthandover/assets_manifest.json` from an assets folder.

Usage: python scripts/make_asset_manifest.py [ASSETS_DIR]   (default: ../shared/assets)

Every file gets its sha256, its size and the upstream source it comes from (repository,
pinned commit, path inside the repository); `contacthandover assets --download` reads it.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

# Assets-relative prefix -> upstream repository, commit and the matching prefix upstream.
SOURCES = {
    "fetch/": {
        "repo": "ZebraDevs/fetch_ros",
        "commit": "9c38de6",
        "upstream_prefix": "fetch_description/",
    },
    "human/": {
        "repo": "tomsilver/pybullet-helpers",
        "commit": "9b26a42cc3b5fe24e3807cabe80761b589853a4c",
        "upstream_prefix": "src/pybullet_helpers/assets/urdf/human_description/",
    },
    "ycb/": {
        "repo": "elpis-lab/ycb_dataset",
        "commit": "de71485f9d582d8d59fd8721442260ead15729b4",
        "upstream_prefix": "ycb/",
    },
    "mpl_hand/": {
        "repo": "bulletphysics/bullet3",
        "commit": "6c888f4",
        "upstream_prefix": "data/MPL/",
    },
    "contactdb/meshes/": {
        "repo": "KKXiaoKang/Gendexgrasp_ros_ok",
        "commit": "280e814647dd7ab73dea677a2cc67d5bc9bd13d5",
        "upstream_prefix": "src/ros_gendexgrasp/data/object/contactdb/",
    },
    "contactdb/undo_translation.json": {
        "repo": "KKXiaoKang/Gendexgrasp_ros_ok",
        "commit": "280e814647dd7ab73dea677a2cc67d5bc9bd13d5",
        "upstream_prefix": "src/ros_gendexgrasp/data/object/contactdb/undo_translation.json",
    },
    "contactdb/datapoints.json": {
        "repo": "samarth-robo/contactdb_website",
        "commit": "master",
        "upstream_prefix": "data/datapoints.json",
    },
    "contactdb/handoff_object_names.txt": {
        "repo": "samarth-robo/contactdb_explorer",
        "commit": "master",
        "upstream_prefix": "handoff_object_names.txt",
    },
    "contactdb/use_object_names.txt": {
        "repo": "samarth-robo/contactdb_explorer",
        "commit": "master",
        "upstream_prefix": "use_object_names.txt",
    },
}
# Files not in any upstream repository: made from another file by `contacthandover.download`.
DERIVED = {"fetch/robots/fetch_pybullet.urdf": "fetch/robots/fetch.urdf"}
SKIP_SUFFIXES = (".md",)


def source_for(rel: str) -> tuple[str, dict]:
    for prefix, src in sorted(SOURCES.items(), key=lambda kv: -len(kv[0])):
        if rel == prefix or rel.startswith(prefix):
            return prefix, src
    raise SystemExit(f"no upstream source known for {rel}")


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/assets").resolve()
    files = []
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        if rel.endswith(SKIP_SUFFIXES):
            continue
        entry = {
            "path": rel,
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "size": path.stat().st_size,
        }
        if rel in DERIVED:
            entry["derived_from"] = DERIVED[rel]
        else:
            prefix, src = source_for(rel)
            upstream = src["upstream_prefix"]
            entry["source"] = prefix
            entry["upstream_path"] = (
                upstream + rel[len(prefix) :] if upstream.endswith("/") else upstream
            )
        files.append(entry)
    manifest = {
        "version": 1,
        "sources": {k: {"repo": v["repo"], "commit": v["commit"]} for k, v in SOURCES.items()},
        "url_template": "https://raw.githubusercontent.com/{repo}/{commit}/{upstream_path}",
        "files": files,
    }
    out = Path(__file__).resolve().parents[1] / "src/contacthandover/assets_manifest.json"
    out.write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"wrote {out} ({len(files)} files, {sum(f['size'] for f in files) / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
