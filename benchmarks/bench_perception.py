"""Perception benchmark: fused object grids against the posed meshes, and the capture time.

For every benchmark object (the ContactDB `use` objects available here) the world is built
at `--seed`, the 16 capture views are rendered and fused, and the occupancy is compared with
the ground-truth solid voxelization of the object's mesh, posed by the simulator, in the same
grid: IoU against the conservative voxelization (voxels the surface passes through, plus the
enclosed interior: ContactDB's solid-grid convention) and against voxel-centres-inside-mesh,
and the symmetric surface Chamfer distance in voxels. Timing: the 16 renders plus the fusion,
repeated `--repeats` times per object; medians are reported.

Run:  .venv/bin/python -m benchmarks.bench_perception [--objects mug knife] [--seed 0]
      [--repeats 3] [--out runs/bench_perception]
Writes ``perception.csv``, ``perception.md`` (table + summary) and ``result.json`` to OUT.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

log = logging.getLogger("bench_perception")


def run_object(name: str, seed: int, repeats: int) -> dict:
    import trimesh

    from contacthandover import assets
    from contacthandover.perception.grid import (
        iou,
        mesh_centres_inside,
        mesh_solid_in_grid,
        surface_chamfer_voxels,
    )
    from contacthandover.perception.tsdf import fuse_object
    from contacthandover.sim.capture import capture_views
    from contacthandover.sim.world import HandoverWorld
    from contacthandover.transforms import apply

    t0 = time.perf_counter()
    with HandoverWorld(name, seed=seed) as world:
        build_s = time.perf_counter() - t0
        render_s, fuse_s, cpu_s = [], [], []
        for _ in range(max(1, repeats)):
            c0 = time.process_time()
            cap = capture_views(world)
            t1 = time.perf_counter()
            grid = fuse_object(cap.views, cap.object_id)
            fuse_s.append(time.perf_counter() - t1)
            render_s.append(cap.seconds)
            cpu_s.append(time.process_time() - c0)
        T_world_obj = world.T_world_obj()
        settled = bool(world.placement.settled and world.placement.on_table)
    mesh = trimesh.load(assets.resolve_object(name).mesh_path, force="mesh")
    vertices_world = apply(T_world_obj, mesh.vertices)
    gt = mesh_solid_in_grid(vertices_world, mesh.faces, grid.frame)
    gt_centres = mesh_centres_inside(vertices_world, mesh.faces, grid.frame)
    total = [r + f for r, f in zip(render_s, fuse_s, strict=True)]
    return {
        "object": name,
        "seed": seed,
        "iou": iou(grid.occupancy, gt),
        "iou_centres": iou(grid.occupancy, gt_centres),
        "chamfer_vox": surface_chamfer_voxels(grid.occupancy, gt),
        "occupied": int(grid.occupancy.sum()),
        "gt_voxels": int(gt.sum()),
        "voxel_mm": 1000 * grid.voxel_size_m,
        "views_used": len(grid.views_used),
        "watertight_mesh": bool(mesh.is_watertight),
        "settled": settled,
        "render_s": statistics.median(render_s),
        "fuse_s": statistics.median(fuse_s),
        "capture_fuse_s": statistics.median(total),
        "capture_fuse_cpu_s": statistics.median(cpu_s),
        "build_s": build_s,
    }


def _git_revision() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_report(rows: list[dict], out: Path, meta: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "perception.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    ious = [r["iou"] for r in rows]
    summary = {
        "objects": len(rows),
        "median_iou": float(np.median(ious)),
        "min_iou": float(np.min(ious)),
        "min_iou_object": rows[int(np.argmin(ious))]["object"],
        "objects_under_0.5": [r["object"] for r in rows if r["iou"] < 0.5],
        "median_iou_centres": float(np.median([r["iou_centres"] for r in rows])),
        "median_chamfer_vox": float(np.median([r["chamfer_vox"] for r in rows])),
        "median_render_s": float(np.median([r["render_s"] for r in rows])),
        "median_fuse_s": float(np.median([r["fuse_s"] for r in rows])),
        "median_capture_fuse_s": float(np.median([r["capture_fuse_s"] for r in rows])),
        "median_capture_fuse_cpu_s": float(np.median([r["capture_fuse_cpu_s"] for r in rows])),
        **meta,
    }
    lines = [
        "| object | IoU | IoU (centres) | Chamfer (vox) | voxel (mm) | renders (s) | fusion (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        flag = "" if r["settled"] else " (not at rest)"
        lines.append(
            f"| {r['object']}{flag} | {r['iou']:.3f} | {r['iou_centres']:.3f} | "
            f"{r['chamfer_vox']:.2f} | {r['voxel_mm']:.2f} | {r['render_s']:.2f} | "
            f"{r['fuse_s']:.2f} |"
        )
    lines += [
        "",
        f"median IoU {summary['median_iou']:.3f}, min {summary['min_iou']:.3f} "
        f"({summary['min_iou_object']}), under 0.5: {summary['objects_under_0.5'] or 'none'}; "
        f"median IoU vs centres-inside {summary['median_iou_centres']:.3f}; median Chamfer "
        f"{summary['median_chamfer_vox']:.2f} voxels",
        f"median time: 16 renders {summary['median_render_s']:.2f} s + fusion "
        f"{summary['median_fuse_s']:.2f} s = {summary['median_capture_fuse_s']:.2f} s wall, "
        f"{summary['median_capture_fuse_cpu_s']:.2f} s CPU time of this process "
        f"({meta['cpu_count']} CPUs, load average at start {meta['load_average']})",
    ]
    (out / "perception.md").write_text("\n".join(lines) + "\n")
    (out / "result.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    print("\n".join(lines))
    return summary


def main(argv: list[str] | None = None) -> int:
    from contacthandover import assets
    from contacthandover.runtime import setup_logging

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--objects", nargs="*", default=None, help="object names (default: all benchmark objects)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="capture + fusion repetitions per object for the timing",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/bench_perception"))
    args = parser.parse_args(argv)
    setup_logging("WARNING")
    names = args.objects or list(assets.benchmark_objects())
    meta = {
        "seed": args.seed,
        "repeats": args.repeats,
        "git": _git_revision(),
        "cpu_count": os.cpu_count(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }
    rows = []
    for name in names:
        row = run_object(name, args.seed, args.repeats)
        print(
            f"{name:14s} IoU {row['iou']:.3f}  IoU(centres) {row['iou_centres']:.3f}  "
            f"Chamfer {row['chamfer_vox']:.2f} vox  renders {row['render_s']:.2f} s  "
            f"fusion {row['fuse_s']:.2f} s",
            flush=True,
        )
        rows.append(row)
    write_report(rows, args.out, meta)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
