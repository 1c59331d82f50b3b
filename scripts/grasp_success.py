"""Grasp quality table (issue 7): grasp success after execution and mean occlusion O of the
executed grasp, `ours` (ranked by C) against `a1` (ranked by S), over objects x seeds.

Per (object, seed): head-camera partial cloud -> Contact-GraspNet (grasps whose contact lies
on the object, S >= 0.23) -> contact cluster C_pred -> Panda->Fetch poses -> re-ranking ->
`execute_ranked_grasps` from the same saved world state for each method.

C_pred comes from the trained VoxNet on the fused 16-view grid when its checkpoint exists
(``contact_source = "voxnet"``); otherwise from the object's contact maps (mean over the
participant maps, synthetic or ContactDB, placed at the object's resting pose;
``contact_source = "maps:<source>"``), which is said in every row and in the table.

    .venv/bin/python scripts/grasp_success.py --objects mug,apple --seeds 0 --out runs/grasp_success
    .venv/bin/python scripts/grasp_success.py --out runs/grasp_success   # 27 objects x 5 seeds

Rows are appended to OUT/episodes.jsonl (finished (object, seed) pairs are skipped on a rerun);
OUT/table.md and OUT/table.csv are rewritten from that file at the end.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover import assets
from contacthandover.errors import ContactHandoverError

log = logging.getLogger("grasp_success")
MIN_SCORE = 0.23


def contact_cluster(world, rng, cluster_config):
    """(ContactCluster, contact_source) for the world's object at rest."""
    from contacthandover.contacts import voxnet
    from contacthandover.grasping.cluster import largest_contact_cluster

    if voxnet.checkpoint_path("all").is_file():
        from contacthandover.perception.capture import capture_views
        from contacthandover.perception.tsdf import fuse_object

        model = voxnet.ContactModel.from_pretrained("all")
        capture = capture_views(world)
        grid = fuse_object(capture.views, capture.object_id, rng=rng)
        prob = model.predict(grid)
        s = model.surface_contacts(grid, prob)
        return (
            largest_contact_cluster(s.points_world, s.normals_world, s.prob_points, cluster_config),
            "voxnet",
        )
    from contacthandover.contacts.maps import load_object_maps
    from contacthandover.transforms import apply, apply_rot

    maps = load_object_maps(world.asset.name)
    surf = np.argwhere(maps.surface)
    lab = maps.labels[:, surf[:, 0], surf[:, 1], surf[:, 2]]  # (P, K)
    seen = lab != 2
    prob = (lab == 1).sum(0) / np.maximum(seen.sum(0), 1)
    normals_grid = voxnet.occupancy_normals(maps.solid)[surf[:, 0], surf[:, 1], surf[:, 2]]
    T_world_grid = world.T_world_obj() @ maps.T_obj_grid
    points = apply(world.T_world_obj(), maps.frame.indices_to_points(surf))
    normals = apply_rot(T_world_grid, normals_grid)
    cluster = largest_contact_cluster(points, normals, prob, cluster_config)
    return cluster, f"maps:{maps.contact_source}"


def run_pair(name: str, seed: int, net, max_attempts: int) -> list[dict]:
    from contacthandover.commands.grasps import contacts_on_mask
    from contacthandover.grasping.cluster import ClusterConfig
    from contacthandover.grasping.frames import panda_to_fetch
    from contacthandover.grasping.rerank import RerankConfig, rank_from_scores, rerank_grasps
    from contacthandover.perception.pointcloud import partial_cloud, table_workspace
    from contacthandover.sim.grasp_execution import execute_ranked_grasps
    from contacthandover.sim.world import HandoverWorld

    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    with HandoverWorld(name, seed=seed) as world:
        state = pb.saveState(physicsClientId=world.client)
        view = world.head_camera_view(640, 480)
        workspace = table_workspace(world.T_world_table, world.config.table_size_m)
        cloud = partial_cloud(view, world.obj.body, rng, workspace)
        grasps = net.predict(cloud.points_world, rng)
        keep = contacts_on_mask(grasps.contact_points_world, cloud.points_world, cloud.object_mask)
        grasps = grasps.subset(np.nonzero(keep & (grasps.scores >= MIN_SCORE))[0])
        cluster, source = contact_cluster(world, rng, ClusterConfig())
        t_prep = time.perf_counter() - t0
        rows = []
        base = {
            "object": name,
            "seed": seed,
            "contact_source": source,
            "n_grasps": len(grasps),
            "cluster_size": len(cluster),
            "prepare_s": t_prep,
        }
        if len(grasps) == 0:
            for method in ("ours", "a1"):
                rows.append(
                    {
                        **base,
                        "method": method,
                        "success": False,
                        "executed_index": None,
                        "O": None,
                        "S": None,
                        "attempts": [],
                        "failure": f"no grasp on the object with S >= {MIN_SCORE}",
                    }
                )
            return rows
        T_fetch = panda_to_fetch(grasps.T_world_grasp)
        combined = rerank_grasps(grasps, cluster, T_fetch, RerankConfig())
        by_score = rank_from_scores(
            combined.S, combined.O, dataclasses.replace(RerankConfig(), method="a1")
        )
        for method, ranking in (("ours", combined), ("a1", by_score)):
            pb.restoreState(state, physicsClientId=world.client)
            world.fetch.hold_position()
            t1 = time.perf_counter()
            ex = execute_ranked_grasps(
                world,
                T_fetch,
                grasps.widths_m,
                ranking.order,
                rng=np.random.default_rng([seed, len(rows)]),
                max_attempts=max_attempts,
            )
            k = ex.executed_index
            rows.append(
                {
                    **base,
                    "method": method,
                    "success": bool(ex.success),
                    "executed_index": k,
                    "O": None if k is None else float(ranking.O[k]),
                    "S": None if k is None else float(ranking.S[k]),
                    "O_first_ranked": float(ranking.O[ranking.order[0]]),
                    "attempts": ex.attempts_json(),
                    "failure": ex.failure,
                    "execution_s": time.perf_counter() - t1,
                }
            )
    return rows


def write_table(out: Path) -> str:
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines() if x]
    lines = [
        "| method | episodes | grasp success | mean O executed (successful) | "
        "mean O first-ranked | mean attempts | contact sources |",
        "|---|---|---|---|---|---|---|",
    ]
    csv = ["method,episodes,success_rate,mean_O_executed,mean_O_first_ranked,mean_attempts"]
    for method in ("ours", "a1"):
        r = [x for x in rows if x["method"] == method]
        if not r:
            continue
        succ = np.mean([x["success"] for x in r])
        o = [x["O"] for x in r if x["success"] and x["O"] is not None]
        o1 = [x["O_first_ranked"] for x in r if x.get("O_first_ranked") is not None]
        att = np.mean([sum(a["outcome"] != "skipped_table" for a in x["attempts"]) for x in r])
        src = sorted({x["contact_source"] for x in r})
        mo = float(np.mean(o)) if o else float("nan")
        mo1 = float(np.mean(o1)) if o1 else float("nan")
        lines.append(
            f"| {method} | {len(r)} | {succ * 100:.1f} % | {mo:.3f} | {mo1:.3f} | "
            f"{att:.2f} | {', '.join(src)} |"
        )
        csv.append(f"{method},{len(r)},{succ:.4f},{mo:.4f},{mo1:.4f},{att:.3f}")
    pairs = sorted({(x["object"], x["seed"]) for x in rows})
    text = "\n".join(lines) + f"\n\n{len(pairs)} (object, seed) pairs.\n"
    (out / "table.md").write_text(text)
    (out / "table.csv").write_text("\n".join(csv) + "\n")
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="", help="comma list (default: the benchmark objects)")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--max-attempts", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("runs/grasp_success"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    from contacthandover.grasping.contact_graspnet import ContactGraspNet

    objects = args.objects.split(",") if args.objects else list(assets.benchmark_objects())
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "episodes.jsonl"
    done = set()
    if path.is_file():
        for line in path.read_text().splitlines():
            if line:
                r = json.loads(line)
                done.add((r["object"], r["seed"]))
    net = ContactGraspNet.from_pretrained()
    for name in objects:
        for seed in seeds:
            if (name, seed) in done:
                continue
            t0 = time.perf_counter()
            try:
                rows = run_pair(name, seed, net, args.max_attempts)
            except ContactHandoverError as exc:
                rows = [
                    {
                        "object": name,
                        "seed": seed,
                        "method": m,
                        "success": False,
                        "executed_index": None,
                        "O": None,
                        "S": None,
                        "attempts": [],
                        "contact_source": None,
                        "failure": f"stage error: {exc}",
                    }
                    for m in ("ours", "a1")
                ]
            with open(path, "a") as f:
                for r in rows:
                    f.write(json.dumps(r) + "\n")
            summary = ", ".join(
                f"{r['method']} {'ok' if r['success'] else 'FAIL'} O={r['O']} "
                f"({len(r['attempts'])} att)"
                for r in rows
            )
            print(f"{name} seed {seed}: {summary}  [{time.perf_counter() - t0:.0f} s]", flush=True)
    print(write_table(args.out))


if __name__ == "__main__":
    main()
