"""Render and fuse objects at many table poses with the project's own perception (the 16
capture views + TSDF fusion), and cache each fused grid to disk for training and evaluating
the contact model on the inputs it meets in the pipeline.

    .venv/bin/python scripts/cache_fused_grids.py --objects mug pan --seeds 1000-1011 \
        [--out ~/.cache/contacthandover/fused_grids] [--fresh-world]

One file per (object, seed): ``OUT/<object>/seed<NNNN>.npz`` (`contacts.fused.FusedGrid`:
occupancy, surface indices, grid frame, the object's true pose and yaw). Existing files are
kept. Seeds 0, 1, 2 are the benchmark's poses (use them for evaluation, never for
training); the training seeds are drawn from 1000 up. ``--fresh-world`` builds a new world
for every seed (exactly the benchmark's construction) instead of re-placing the object.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from contacthandover.contacts.fused import FusedGrid, default_cache_dir, fused_path
from contacthandover.perception.tsdf import fuse_object
from contacthandover.runtime import setup_logging
from contacthandover.sim.capture import capture_views
from contacthandover.sim.world import HandoverWorld

log = logging.getLogger("cache_fused_grids")


def parse_seeds(items: list[str]) -> list[int]:
    out: list[int] = []
    for it in items:
        if "-" in it:
            a, b = it.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(it))
    return out


def fuse_here(world: HandoverWorld, name: str, seed: int) -> FusedGrid:
    cap = capture_views(world)
    grid = fuse_object(cap.views, cap.object_id)
    return FusedGrid.from_object_grid(
        name, seed, grid, world.T_world_obj(), world.placement.yaw_rad
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", required=True)
    ap.add_argument("--seeds", nargs="+", default=["1000-1011"])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--fresh-world", action="store_true")
    args = ap.parse_args()
    setup_logging()
    logging.getLogger("contacthandover.sim").setLevel(logging.ERROR)
    root = default_cache_dir() if args.out is None else args.out
    seeds = parse_seeds(args.seeds)
    for name in args.objects:
        todo = [s for s in seeds if not fused_path(root, name, s).is_file()]
        if not todo:
            continue
        t0 = time.perf_counter()
        if args.fresh_world:
            for s in todo:
                with HandoverWorld(name, seed=s) as world:
                    fuse_here(world, name, s).save(fused_path(root, name, s))
        else:
            with HandoverWorld(name, seed=todo[0]) as world:
                for i, s in enumerate(todo):
                    if i:
                        world.place_object(s)
                    fuse_here(world, name, s).save(fused_path(root, name, s))
        log.info("%s: %d grids in %.1f s", name, len(todo), time.perf_counter() - t0)


if __name__ == "__main__":
    main()
