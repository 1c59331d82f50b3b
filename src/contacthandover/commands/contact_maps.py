"""``contacthandover contact-maps``: build the `use` contact maps of one object or all."""

from __future__ import annotations

import json
from pathlib import Path

from contacthandover.commands._flags import output_folder

NAME = "contact-maps"


def main(
    object: str | None = None,
    all: bool = False,
    contact_data: Path | None = None,
    out: Path = Path("contact_maps"),
    no_cache: bool = False,
) -> int:
    """Write ``maps.npz`` (labels (P,64,64,64) uint8, participants, T_obj_grid, voxel_size_m,
    contact_source) and a PNG sheet per object.

    Args:
        object: object name (a ContactDB `use` object, e.g. mug).
        all: build every available `use` object (one folder per object under OUT).
        contact_data: real ContactDB maps: "real" (the shared maps, one per object, found
            by the asset locator), a folder with a manifest.json, or a ContactDB folder
            (full<N>_use/<object>.ply or full<N>_use_<object>_solid.npy); default: the
            synthetic stand-in.
        out: output folder.
        no_cache: rebuild instead of reading the cache under the user cache folder.
    """
    import logging
    import time

    from tqdm import tqdm

    from contacthandover import assets
    from contacthandover.contacts.maps import draw_sheet, load_object_maps
    from contacthandover.errors import InputError

    log = logging.getLogger(__name__)
    if all == (object is not None):
        raise InputError("give either --object NAME or --all")
    names = list(assets.benchmark_objects()) if all else [object]
    if all and contact_data is not None:
        from contacthandover.contacts.maps import real_map_objects

        found = real_map_objects(contact_data)
        names = [n for n in names if n in found]
    out = output_folder(out)
    rows = []
    for name in tqdm(names, desc="contact maps", unit="object", disable=len(names) == 1):
        t0 = time.perf_counter()
        maps = load_object_maps(name, contact_data, cache=not no_cache)
        folder = out / maps.object_name if all else out
        maps.save_npz(folder / "maps.npz")
        draw_sheet(maps, folder / "maps.png")
        seconds = time.perf_counter() - t0
        rows.append(
            {
                "object": maps.object_name,
                "maps": int(len(maps.labels)),
                "contact_source": maps.contact_source,
                "provenance": maps.provenance if maps.contact_source != "synthetic" else None,
                "seconds": round(seconds, 2),
            }
        )
        log.info(
            "%s: %d maps (%s) in %.1f s -> %s",
            maps.object_name,
            len(maps.labels),
            maps.contact_source,
            seconds,
            folder,
        )
    (out / "contact_maps.json").write_text(json.dumps(rows, indent=1))
    for row in rows:
        print(f"{row['object']}: {row['maps']} maps, {row['contact_source']}, {row['seconds']} s")
    return 0
