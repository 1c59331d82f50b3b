"""The take's kinematic search (`metrics.take.search_maps`) on stored delivered states: time
and graspable share of search settings side by side, in one process.

1. ``collect``: for every object at the seed, ``pipeline.prepare`` and
   ``pipeline.episode.run_method``; the take step's search is
   wrapped so that its `TakeScene` and the participant maps' world contacts are stored under
   ``--out`` (``<object>-s<seed>-<method>.pkl``, with the pipeline's own per-map coverage).
2. ``compare``: every stored scene searched with each ``--offsets`` lattice (a ``;``-list
   of comma lists), the variants alternating per scene; prints per scene the wall seconds
   for all its maps and the graspable share, then the medians and means.
3. ``cover``: every stored scene searched once; for each map's chosen pose (the first
   ``--maps``) the coverage the search measured, the share read from the hand's sparse
   samples (16 per link) and the exact share against the posed link meshes
   (`metrics.take.hand_mesh_world`, trimesh closest points), contacts inside the gripper
   excluded as the reading excludes them (docs/take.md, "Measuring the cover").
4. ``stage``: the take step's whole search stage (`pipeline.take_step._search_all`: the
   scene, every map's search and the executed pose's way in) on live episodes, each call
   repeated ``--repeat`` more times (the first call, which also fills caches, is not
   timed); prints per object the seconds of the repeats and their median over objects, and
   stores every call's result (``--out``/stage.pkl: the hand poses, graspable share, chosen
   participants and way-in checks, as their repr) so that ``--against`` another version's
   file checks that both return the same.

Usage: .venv/bin/python -m benchmarks.take_search collect [--objects mug,...] [--seed 0]
    [--method ours+] [--out runs/take_search]
    .venv/bin/python -m benchmarks.take_search compare [--offsets "0,0.5,1;0,0.25,0.5,0.75,1"]
    [--out runs/take_search]
    .venv/bin/python -m benchmarks.take_search cover [--maps 12] [--out runs/take_search]
    .venv/bin/python -m benchmarks.take_search stage [--objects ...] [--repeat 2]
    [--out runs/take_search] [--against OTHER/stage.pkl]
"""

from __future__ import annotations

import argparse
import dataclasses
import pickle
import time
from pathlib import Path

import numpy as np


def collect(objects: list[str], seed: int, method: str, out: Path) -> None:
    from contacthandover.config import PipelineConfig
    from contacthandover.pipeline import take_step
    from contacthandover.pipeline.episode import run_method
    from contacthandover.pipeline.prepare import prepare, release

    out.mkdir(parents=True, exist_ok=True)
    search, caught = take_step._search, {}

    def keep(ep):
        poses, scene, maps = search(ep)
        caught["scene"] = (scene, maps, [p.coverage for p in poses])
        return poses, scene, maps

    take_step._search = keep
    base = PipelineConfig(save_pictures=False)
    for name in objects:
        prepared = prepare(name, seed, base)
        try:
            caught.clear()
            run_method(prepared, method)
            if "scene" in caught:
                with open(out / f"{name}-s{seed}-{method}.pkl", "wb") as f:
                    pickle.dump(caught["scene"], f)
                print(f"{name}: {len(caught['scene'][1])} maps stored", flush=True)
            else:
                print(f"{name}: no take search (the episode failed before it)", flush=True)
        finally:
            release(prepared)


def _stored(path: Path):
    """(scene, maps) of a stored scene, its measure cache empty (scenes stored before the
    cache existed load too)."""
    from contacthandover.metrics.take import TakeScene

    with open(path, "rb") as f:
        scene, maps = pickle.load(f)[:2]
    parts = {f.name: getattr(scene, f.name, None) for f in dataclasses.fields(TakeScene)}
    return TakeScene(**{**parts, "dense": {}}), maps


def cover(out: Path, n_maps: int) -> None:
    import trimesh
    from scipy.spatial import cKDTree

    from contacthandover.errors import InputError
    from contacthandover.metrics.take import hand_mesh_world, hand_points_world, search_maps

    paths = sorted(out.glob("*.pkl"))
    if not paths:
        raise InputError(f"no stored scenes (*.pkl) in {out}: run `collect` first")
    for path in paths:
        scene, maps = _stored(path)
        r = scene.config.coverage_radius_m
        rows = []
        for pose, c in list(zip(search_maps(scene, maps), maps, strict=True))[:n_maps]:
            if len(c) == 0 or not np.all(np.isfinite(pose.T_world_hand)):
                continue
            ok = np.ones(len(c), bool)
            for box in scene.robot_boxes + scene.closing_volumes:
                ok &= ~box.contains(c)
            sparse = cKDTree(hand_points_world(pose, scene.model, 16)).query(c)[0] <= r
            _, d, _ = trimesh.proximity.closest_point(hand_mesh_world(pose, scene.model), c)
            rows.append((pose.coverage, (sparse & ok).mean(), ((d <= r) & ok).mean()))
        a = np.array(rows)
        diff = np.abs(a[:, 0] - a[:, 2])
        print(
            f"{path.stem:32s} measured {a[:, 0].mean():.3f}  sparse {a[:, 1].mean():.3f}  "
            f"meshes {a[:, 2].mean():.3f}  |measured - meshes| mean {diff.mean():.3f} "
            f"max {diff.max():.3f}  ({len(a)} maps)",
            flush=True,
        )


def compare(lattices: list[tuple[float, ...]], out: Path) -> None:
    from contacthandover.errors import InputError
    from contacthandover.metrics.take import search_maps

    rows, paths = [], sorted(out.glob("*.pkl"))
    if not paths:
        raise InputError(f"no stored scenes (*.pkl) in {out}: run `collect` first")
    for path in paths:
        scene, maps = _stored(path)
        row = {}
        for k in range(len(lattices)):
            offsets = lattices[(k + len(rows)) % len(lattices)]  # alternate the order
            cfg = dataclasses.replace(scene.config, offsets=offsets)
            t = time.perf_counter()
            poses = search_maps(dataclasses.replace(scene, config=cfg), maps)
            row[offsets] = (time.perf_counter() - t, float(np.mean([p.success for p in poses])))
        rows.append(row)
        cells = "  ".join(f"{row[o][0]:.2f} s g={row[o][1]:.2f}" for o in lattices)
        print(f"{path.stem:32s} {cells}", flush=True)
    for o in lattices:
        t = np.median([r[o][0] for r in rows])
        g = np.mean([r[o][1] for r in rows])
        print(f"offsets {o}: median {t:.2f} s per episode's maps, mean graspable {g:.3f}")


def stage(objects: list[str], seed: int, method: str, repeat: int, out: Path, against) -> None:
    from contacthandover.config import PipelineConfig
    from contacthandover.errors import InputError
    from contacthandover.pipeline import take_step
    from contacthandover.pipeline.episode import run_method
    from contacthandover.pipeline.prepare import prepare, release

    search = take_step._search_all
    results, times, current = {}, {}, {}

    def timed(*a, **k):
        first = search(*a, **k)
        ts = []
        for _ in range(repeat):
            t = time.perf_counter()
            search(*a, **k)
            ts.append(time.perf_counter() - t)
        key = current["key"]
        times.setdefault(key, []).extend(ts)
        poses, _scene, _maps, graspable, chosen, checks = first  # the scene and maps: inputs
        results.setdefault(key, []).append(repr((poses, graspable, chosen, checks)))
        return first

    take_step._search_all = timed
    try:
        for name in objects:
            p = prepare(name, seed, PipelineConfig(save_pictures=False))
            try:
                current["key"] = name
                run_method(p, method)
            finally:
                release(p)
            print(f"{name:16s} {' '.join(f'{t:.3f}' for t in times.get(name, []))} s", flush=True)
    finally:
        take_step._search_all = search
    if times:
        med = np.median([np.median(v) for v in times.values()])
        print(f"median over objects of each one's median: {med:.3f} s ({method}, seed {seed})")
    out.mkdir(parents=True, exist_ok=True)
    (out / "stage.pkl").write_bytes(pickle.dumps(results))
    if against is not None:
        if not Path(against).is_file():
            raise InputError(f"--against: no such file {against}")
        other = pickle.loads(Path(against).read_bytes())
        same = [k for k in results if other.get(k) == results[k]]
        print(f"same results as {against}: {len(same)} of {len(results)} objects")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=("collect", "compare", "cover", "stage"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--against", type=Path, default=None)
    ap.add_argument("--maps", type=int, default=12)
    ap.add_argument("--objects", default="mug,apple,cell_phone,door_knob,wine_glass")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", default="ours+")
    ap.add_argument("--offsets", default="0,0.5,1;0,0.25,0.5,0.75,1")
    ap.add_argument("--out", type=Path, default=Path("runs/take_search"))
    args = ap.parse_args()
    if args.step == "collect":
        collect(args.objects.split(","), args.seed, args.method, args.out)
    elif args.step == "cover":
        cover(args.out, args.maps)
    elif args.step == "stage":
        stage(args.objects.split(","), args.seed, args.method, args.repeat, args.out, args.against)
    else:
        lattices = [tuple(float(v) for v in s.split(",")) for s in args.offsets.split(";")]
        compare(lattices, args.out)


if __name__ == "__main__":
    import sys

    from contacthandover.errors import ContactHandoverError

    try:
        main()
    except ContactHandoverError as exc:
        sys.exit(f"take_search: {exc}")
