"""A URDF whose COLLADA (``.dae``) visual meshes are replaced by Wavefront OBJ copies of the
same triangles, written once into a cache folder.

PyBullet parses a ``.dae`` visual in about ten times the time of the same mesh as OBJ (the
Fetch: 1.04 s -> 0.30 s per ``loadURDF``, load 8), and every episode builds its world afresh.
The OBJ holds the very position and normal tokens of the COLLADA file and its triangles in
the same order, so PyBullet ends up with the same floats: the renders (colour, depth,
segmentation) are bit for bit the same (``tests/sim/test_visual_cache.py``). PyBullet draws
a ``.dae`` visual without its texture, so nothing is lost by leaving the texture out.

Only the simple files are converted: one geometry, one triangle list (``<triangles>`` or a
``<polylist>`` of triangles), node transforms the identity, metres, z up. Any other file keeps
its ``.dae`` (the caller gets the URDF with the files that converted; none: the original).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

_NS = {"c": "http://www.collada.org/2005/11/COLLADASchema"}
_IDENTITY = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
_FILENAME = re.compile(r'filename="([^"]+)"')
VERSION = 1  # bump when the conversion changes: a new cache folder


def collada_to_obj(dae_text: str) -> str | None:
    """The OBJ text of a simple COLLADA mesh (see the module doc), or None with the reason
    logged at debug level when the file is not one."""
    try:
        root = ET.fromstring(dae_text)
    except ET.ParseError as exc:
        log.debug("not converted: %s", exc)
        return None
    unit = root.find("c:asset/c:unit", _NS)
    up = root.find("c:asset/c:up_axis", _NS)
    if (unit is not None and float(unit.get("meter", "1")) != 1.0) or (
        up is not None and (up.text or "").strip() != "Z_UP"
    ):
        return _skip("unit or up axis")
    geometries = root.findall(".//c:library_geometries/c:geometry", _NS)
    nodes = [
        n
        for n in root.iter(f"{{{_NS['c']}}}node")
        if n.find("c:instance_geometry", _NS) is not None
    ]
    if len(geometries) != 1 or len(nodes) != 1:
        return _skip("not one geometry in one node")
    for child in nodes[0]:
        tag = child.tag.split("}")[-1]
        if tag in ("translate", "rotate", "scale", "lookat", "skew"):
            return _skip("node transform")
        if tag == "matrix" and [float(v) for v in child.text.split()] != _IDENTITY:
            return _skip("node transform")
    mesh = geometries[0].find("c:mesh", _NS)
    prims = [p for p in mesh if p.tag.split("}")[-1] not in ("source", "vertices", "extra")]
    if len(prims) != 1 or prims[0].tag.split("}")[-1] not in ("triangles", "polylist"):
        return _skip("not one triangle list")
    prim = prims[0]
    count = prim.find("c:vcount", _NS)
    if count is not None and set(count.text.split()) != {"3"}:
        return _skip("polygons other than triangles")
    inputs = {i.get("semantic"): i for i in prim.findall("c:input", _NS)}
    if "VERTEX" not in inputs or "NORMAL" not in inputs:
        return _skip("no vertex or normal input")
    stride = 1 + max(int(i.get("offset", "0")) for i in inputs.values())
    sources = {s.get("id"): s for s in mesh.findall("c:source", _NS)}
    vertices = mesh.find("c:vertices", _NS)
    position = vertices.find("c:input[@semantic='POSITION']", _NS)
    pos = _floats(sources.get(position.get("source", "")[1:]) if position is not None else None)
    nor = _floats(sources.get(inputs["NORMAL"].get("source", "")[1:]))
    if pos is None or nor is None:
        return _skip("missing float arrays")
    p = np.array(prim.find("c:p", _NS).text.split(), dtype=np.int64)
    if p.size % (3 * stride):
        return _skip("index list not whole triangles")
    p = p.reshape(-1, 3, stride)
    vi = p[:, :, int(inputs["VERTEX"].get("offset", "0"))] + 1
    ni = p[:, :, int(inputs["NORMAL"].get("offset", "0"))] + 1
    if vi.max(initial=0) > len(pos) // 3 or ni.max(initial=0) > len(nor) // 3:
        return _skip("index out of range")
    lines = [f"v {pos[k]} {pos[k + 1]} {pos[k + 2]}" for k in range(0, len(pos) - 2, 3)]
    lines += [f"vn {nor[k]} {nor[k + 1]} {nor[k + 2]}" for k in range(0, len(nor) - 2, 3)]
    lines += [f"f {a}//{d} {b}//{e} {c}//{f}" for (a, b, c), (d, e, f) in zip(vi, ni, strict=True)]
    return "\n".join(lines) + "\n"


def _skip(reason: str) -> None:
    log.debug("not converted: %s", reason)
    return None


def _floats(source) -> list[str] | None:
    """The tokens of a source's float array (kept as text: the OBJ gets the same digits)."""
    if source is None or source.find("c:float_array", _NS) is None:
        return None
    return source.find("c:float_array", _NS).text.split()


@functools.lru_cache(maxsize=8)
def _inputs(urdf_path: Path) -> tuple[str, dict[str, Path], tuple[Path, ...], str]:
    """The URDF's text, its mesh paths (as written -> absolute), its ``.dae`` files and the
    hash naming its cache folder (of the URDF and the ``.dae`` files; once per process)."""
    text = urdf_path.read_text()
    files = {m: (urdf_path.parent / m).resolve() for m in _FILENAME.findall(text)}
    daes = tuple(sorted({p for p in files.values() if p.suffix.lower() == ".dae" and p.is_file()}))
    digest = hashlib.sha256(f"v{VERSION}\n{text}".encode())
    for dae in daes:
        digest.update(dae.name.encode() + dae.read_bytes())
    return text, files, daes, digest.hexdigest()[:16]


def urdf_with_obj_visuals(urdf_path: Path, cache_dir: Path) -> Path:
    """A copy of the URDF, in ``cache_dir``, with every mesh path absolute and the convertible
    ``.dae`` visuals as OBJ files beside it; the original URDF when none converts. The folder
    is named by a hash of the URDF and its ``.dae`` files (a changed asset gets a new one);
    written atomically (parallel workers may build it at once). Collision meshes keep their
    files."""
    urdf_path = Path(urdf_path).resolve()
    text, files, daes, digest = _inputs(urdf_path)
    if not daes:
        return urdf_path
    folder = Path(cache_dir) / "urdf_obj_visuals" / f"{urdf_path.stem}-{digest}"
    out = folder / urdf_path.name
    if out.is_file():
        return out
    folder.mkdir(parents=True, exist_ok=True)
    converted: dict[Path, Path] = {}
    for dae in daes:
        obj = collada_to_obj(dae.read_text())
        if obj is None:
            log.info("%s keeps its COLLADA visual (not a simple triangle mesh)", dae.name)
            continue
        converted[dae] = folder / f"{dae.stem}.obj"
        _write_atomic(converted[dae], obj)
    if not converted:
        return urdf_path

    def swap(m: re.Match) -> str:
        path = files[m.group(1)]
        return f'filename="{converted.get(path, path)}"'

    # only <visual> meshes are swapped; collision meshes get their absolute path
    def visual_block(m: re.Match) -> str:
        return _FILENAME.sub(swap, m.group(0))

    new = re.sub(r"<visual\b.*?</visual>", visual_block, text, flags=re.S)
    new = _FILENAME.sub(lambda m: f'filename="{files.get(m.group(1), m.group(1))}"', new)
    _write_atomic(out, new)
    return out


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
