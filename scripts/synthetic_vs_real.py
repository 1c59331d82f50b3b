"""Compare the synthetic `use` maps with the real ContactDB maps, one per object.

Per object with a real map: the real map's contact share (contact voxels / observed surface
voxels) against the synthetic maps' shares (10th, 50th, 90th percentile), the share of the
real contact voxels inside the synthetic frequency > 0.2 region, the IoU of the synthetic
majority (frequency > 0.5) with the real contacts, and the distance between the contact
centroids. Checks the calibration targets of issue 15 over the objects and writes a markdown
table (``--out``, default ``docs/contacts/synthetic_vs_real.md``, replacing the section named
by ``--label``).

The real maps are evaluation data: this script only reports, it never feeds them back.

Usage: nice -n 10 .venv/bin/python scripts/synthetic_vs_real.py --label after [--contact-data
real] [--out docs/contacts/synthetic_vs_real.md] [objects ...]
"""

from __future__ import annotations

import argparse
import logging
import re
import time
from pathlib import Path

import numpy as np

from contacthandover.contacts.data import is_manifest_folder, read_manifest
from contacthandover.contacts.maps import load_object_maps, real_map_objects, resolve_contact_data
from contacthandover.contacts.stats import compare_to_real
from contacthandover.contacts.synthetic import GENERATOR_VERSION
from contacthandover.errors import ContactHandoverError

TARGET_REGION = 0.70
TARGET_MEDIAN_GAP = 0.05


def compare(name: str, contact_data: str) -> dict:
    real = load_object_maps(name, contact_data)
    synth = load_object_maps(name)
    if not np.array_equal(real.surface, synth.surface):
        raise RuntimeError(f"{name}: real and synthetic maps are on different grids")
    ijk = np.argwhere(real.surface)
    centres = real.frame.indices_to_points(ijk)
    s_lab = synth.labels[:, ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    r_lab = real.labels[0, ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    row = compare_to_real(s_lab, r_lab, centres)
    row["object"] = name
    row["n_synthetic"] = len(s_lab)
    row["registered"] = real.provenance[0].get("frame") == "registered"
    root = resolve_contact_data(contact_data)
    row["fits"] = not is_manifest_folder(root) or read_manifest(root)[name].fits_asset_mesh
    return row


def table(rows: list[dict], label: str) -> str:
    lines = [
        f"## {label} ({GENERATOR_VERSION})",
        "",
        "| object | real share | synthetic share p10 / p50 / p90 | real in p10-p90 | real contacts "
        "in synthetic freq > 0.2 | IoU synthetic majority vs real | centroid distance mm |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        inside = r["synthetic_p10"] <= r["real_share"] <= r["synthetic_p90"]
        name = r["object"] + (" (registered)" if r["registered"] else "")
        lines.append(
            f"| {name} | {r['real_share']:.2f} | {r['synthetic_p10']:.2f} / "
            f"{r['synthetic_p50']:.2f} / {r['synthetic_p90']:.2f} | {'yes' if inside else 'no'} | "
            f"{100 * r['real_in_region']:.0f}% | {r['majority_iou']:.2f} | "
            f"{1000 * r['centroid_m']:.0f} |"
        )
    lines.append("")
    sets = [
        ("all", rows),
        ("that the manifest says fit their mesh", [r for r in rows if r["fits"]]),
    ]
    for what, sub in sets:
        if not sub or (what != "all" and len(sub) == len(rows)):
            continue
        real_med = float(np.median([r["real_share"] for r in sub]))
        synth_med = float(np.median([r["synthetic_p50"] for r in sub]))
        gap = abs(real_med - synth_med)
        n_inside = sum(r["synthetic_p10"] <= r["real_share"] <= r["synthetic_p90"] for r in sub)
        n_region = sum(r["real_in_region"] >= TARGET_REGION for r in sub)
        lines.append(
            f"Targets over the {len(sub)} objects ({what}): real share inside the synthetic "
            f"p10-p90: **{n_inside}/{len(sub)}**; real contacts >= {100 * TARGET_REGION:.0f}% "
            f"inside the synthetic frequency > 0.2 region: **{n_region}/{len(sub)}**; median "
            f"share real {real_med:.3f} vs synthetic {synth_med:.3f} (gap {gap:.3f}, target <= "
            f"{TARGET_MEDIAN_GAP}): **{'met' if gap <= TARGET_MEDIAN_GAP else 'not met'}**."
        )
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("objects", nargs="*")
    parser.add_argument("--contact-data", default="real")
    parser.add_argument("--label", default="current")
    parser.add_argument("--out", type=Path, default=Path("docs/contacts/synthetic_vs_real.md"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    names = args.objects or list(real_map_objects(args.contact_data))
    rows = []
    for name in names:
        t0 = time.perf_counter()
        try:
            rows.append(compare(name, args.contact_data))
        except ContactHandoverError as exc:
            print(f"{name}: skipped ({exc})")
            continue
        print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
    text = table(rows, args.label)
    print(text)
    header = (
        "# Synthetic vs real contact maps\n\n"
        "Written by `scripts/synthetic_vs_real.py`: per object with a real ContactDB map "
        "(`../shared/contact_real/contactdb`, one participant per object), the real map's share "
        "of observed surface voxels in contact against the synthetic maps of the same object "
        "(one per ContactDB `use` participant id), the share of the real contact voxels where "
        "the synthetic contact frequency exceeds 0.2, the IoU of the synthetic majority "
        "(frequency > 0.5) with the real contacts, and the distance of the contact centroids. "
        "Each real map is one person: the synthetic maps model how people hold an object, "
        "not this one map.\n\n"
    )
    old = args.out.read_text() if args.out.is_file() else header
    pattern = re.compile(rf"^## {re.escape(args.label)} \(.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(old):
        new = pattern.sub(lambda _: text + "\n", old)
    else:
        new = old.rstrip("\n") + "\n\n" + text + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(new)


if __name__ == "__main__":
    main()
