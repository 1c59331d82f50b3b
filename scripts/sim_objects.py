"""Build every benchmark object (plus a few YCB ones) on the table: convex-decomposition time,
mass, whether it comes to rest on the table per seed, its tilt, and a contact sheet of head
camera views. Usage: python scripts/sim_objects.py [--out DIR] [--seeds N] [names...]"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from PIL import Image

from contacthandover import assets
from contacthandover.sim.objects import convex_decomposition
from contacthandover.sim.scene import contact_sheet
from contacthandover.sim.world import HandoverWorld


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*")
    ap.add_argument("--out", default="runs/sim_objects")
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    names = args.names or [*assets.benchmark_objects(), "ycb:hammer", "ycb:mug", "ycb:scissors"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, images = [], []
    for name in names:
        asset = assets.resolve_object(name)
        t0 = time.perf_counter()
        deco = convex_decomposition(asset.mesh_path) if asset.source == "contactdb" else None
        t_deco = time.perf_counter() - t0
        with HandoverWorld(name, seed=0) as world:
            for seed in range(args.seeds):
                t1 = time.perf_counter()
                p = world.place_object(seed) if seed else world.placement
                T = world.T_world_obj()
                # tilt: angle between the mesh's z axis and the world's z axis
                tilt = np.rad2deg(np.arccos(np.clip(T[2, 2], -1, 1)))
                rows.append(
                    {
                        "object": name,
                        "seed": seed,
                        "hulls": len(deco.hulls) if deco else None,
                        "decomposition_s": deco.seconds if deco else None,
                        "decomposition_cpu_s": deco.cpu_seconds if deco else None,
                        "this_call_s": round(t_deco, 3),
                        "mass_kg": round(world.obj.mass_kg, 3),
                        "settled": p.settled,
                        "on_table": p.on_table,
                        "settle_s": p.settle_s,
                        "tilt_deg": round(float(tilt), 1),
                        "place_s": round(time.perf_counter() - t1, 3),
                    }
                )
                print(json.dumps(rows[-1]))
            world.place_object(0)
            images.append(world.head_camera_view(320, 240).rgb)
    Image.fromarray(contact_sheet(images, columns=6)).save(out / "objects_head_camera.png")
    (out / "objects.json").write_text(json.dumps(rows, indent=1))
    for key in ("decomposition_s", "decomposition_cpu_s"):
        vals = [r[key] for r in rows if r[key] is not None and r["seed"] == 0]
        vals = [v for v in vals if np.isfinite(v)]
        if vals:
            print(
                f"{key} per object (when first computed): median {np.median(vals):.2f}, "
                f"max {np.max(vals):.2f} over {len(vals)} meshes"
            )
    print(f"rested on the table: {sum(r['settled'] and r['on_table'] for r in rows)}/{len(rows)}")


if __name__ == "__main__":
    main()
