"""Does the contact model's largest cluster land on the handle of unseen YCB tools?

For each tool and seed: the fused grid of the tool resting on the table (cache of
``scripts/cache_fused_grids.py``; rendered when missing), the model's prediction, the
pipeline's largest contact cluster; its centroid is taken to the tool's mesh frame and
placed along the tool's long axis (the principal axis of the mesh vertices), as a share
``s`` of the tool's length measured from the handle end. The handle is ``s <= handle_share``
(per tool, below: the handle's extent read off the mesh pictures). Also the mean predicted
probability on the handle part and on the rest. Writes one picture per (tool, seed)
(fused surface points coloured by probability, the cluster circled, the handle boundary
drawn) and a Markdown table.

    .venv/bin/python scripts/contact_tools_handle.py --model all --seeds 0 1 2 \
        --out docs/contacts/tools
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np
import torch

from contacthandover.contacts.fused import default_cache_dir
from contacthandover.contacts.maps import load_mesh
from contacthandover.contacts.voxnet import ContactModel, occupancy_normals
from contacthandover.grasping.cluster import ClusterConfig, largest_contact_cluster
from contacthandover.runtime import setup_logging

# tool -> the handle's extent as a share of the tool's length from the handle end, read off
# pictures of the meshes projected on their two main axes (hammer: the shaft up to the head;
# knife: the grip; spoon, fork: the stem up to the neck; screwdrivers: the grip).
TOOLS = {
    "ycb:hammer": 0.75,
    "ycb:knife": 0.45,
    "ycb:spoon": 0.60,
    "ycb:fork": 0.60,
    "ycb:phillips_screwdriver": 0.50,
    "ycb:flat_screwdriver": 0.50,
}
# which end of the principal axis (as numpy's SVD orients it for these meshes) holds the
# handle: -1 the low end, +1 the high end; from the same pictures
HANDLE_END: dict[str, int] = {"ycb:phillips_screwdriver": 1, "ycb:flat_screwdriver": 1}


def long_axis(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre (3,), unit long axis (3,), second axis (3,)) of the vertices, mesh frame."""
    c = vertices.mean(0)
    _, _, vt = np.linalg.svd(vertices - c, full_matrices=False)
    return c, vt[0], vt[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="all")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--tools", nargs="+", default=list(TOOLS))
    ap.add_argument("--handle-end", nargs="*", default=[], help="tool=+1|-1 overrides")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("docs/contacts/tools"))
    args = ap.parse_args()
    setup_logging()
    logging.getLogger("contacthandover.sim").setLevel(logging.ERROR)
    torch.set_num_threads(args.threads)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys_path_scripts = Path(__file__).resolve().parent
    import sys

    sys.path.insert(0, str(sys_path_scripts))
    from eval_contact_model import fused_grid

    ends = dict(HANDLE_END)
    for kv in args.handle_end:
        k, v = kv.split("=")
        ends[k] = int(v)
    if args.model in ("all", "heldout"):
        model = ContactModel.from_pretrained(args.model)
    else:
        model = ContactModel.from_checkpoint(Path(args.model))
    root = default_cache_dir()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for tool in args.tools:
        mesh, _, _ = load_mesh(tool)
        c, axis, axis2 = long_axis(np.asarray(mesh.vertices))
        s_v = (np.asarray(mesh.vertices) - c) @ axis
        lo, hi = float(s_v.min()), float(s_v.max())
        end = ends.get(tool, -1)
        for seed in args.seeds:
            fg = fused_grid(root, tool, seed)
            prob = model.predict((fg.occupancy, fg.frame))
            ijk = fg.surface_ijk.astype(np.int64)
            pts_w = fg.frame.indices_to_points(ijk)
            p = prob[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
            n_w = occupancy_normals(fg.occupancy)[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
            cl = largest_contact_cluster(pts_w, n_w, p, ClusterConfig(threshold=model.threshold))
            T_obj_world = np.linalg.inv(fg.T_world_obj)
            pts_o = pts_w @ T_obj_world[:3, :3].T + T_obj_world[:3, 3]
            s_pts = (pts_o - c) @ axis
            # share of the length from the handle end
            u = (s_pts - lo) / (hi - lo) if end < 0 else (hi - s_pts) / (hi - lo)
            handle = u <= TOOLS[tool]
            cen_o = cl.centroid_world @ T_obj_world[:3, :3].T + T_obj_world[:3, 3]
            s_c = float((cen_o - c) @ axis)
            u_c = (s_c - lo) / (hi - lo) if end < 0 else (hi - s_c) / (hi - lo)
            on_handle = bool(u_c <= TOOLS[tool])
            row = {
                "tool": tool,
                "seed": seed,
                "cluster_points": len(cl),
                "cluster_fallback": cl.fallback,
                "centroid_share_from_handle_end": round(u_c, 3),
                "handle_share": TOOLS[tool],
                "on_handle": on_handle,
                "mean_prob_handle": float(p[handle].mean()),
                "mean_prob_rest": float(p[~handle].mean()) if (~handle).any() else None,
                "pred_share": float(np.mean(p >= model.threshold)),
            }
            rows.append(row)
            fig, ax = plt.subplots(figsize=(6, 3), dpi=90)
            v2 = (pts_o - c) @ axis2
            sc = ax.scatter(s_pts, v2, c=p, s=4, cmap="viridis", vmin=0, vmax=1)
            in_cl = np.zeros(len(p), bool)
            in_cl[cl.indices] = True
            ax.scatter(s_pts[in_cl], v2[in_cl], s=10, facecolors="none", edgecolors="r", lw=0.5)
            b = lo + TOOLS[tool] * (hi - lo) if end < 0 else hi - TOOLS[tool] * (hi - lo)
            ax.axvline(b, color="k", ls="--", lw=1)
            ax.text(
                lo if end < 0 else hi, v2.max(), "handle end", ha="left" if end < 0 else "right"
            )
            ax.plot([s_c], [float((cen_o - c) @ axis2)], "r*", ms=12)
            ax.set_aspect("equal")
            ax.set_title(
                f"{tool} seed {seed}: cluster {'ON' if on_handle else 'OFF'} handle (s={u_c:.2f})",
                fontsize=9,
            )
            ax.set_xlabel("long axis (m)")
            fig.colorbar(sc, ax=ax, label="P(contact)")
            fig.tight_layout()
            fig.savefig(args.out / f"{tool.replace(':', '_')}_seed{seed}.png")
            plt.close(fig)
    n_tools_ok = sum(
        np.mean([r["on_handle"] for r in rows if r["tool"] == t]) > 0.5 for t in args.tools
    )
    lines = [
        f"Contact model `{args.model}` (threshold {model.threshold:.3f}, {model.tta_views} "
        f"view(s)); seeds {args.seeds}",
        "",
        "| tool | seed | cluster on handle | centroid (share of length from handle end) | "
        "handle extent | mean P handle | mean P rest | predicted share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rest = "-" if r["mean_prob_rest"] is None else f"{r['mean_prob_rest']:.2f}"
        lines.append(
            f"| {r['tool']} | {r['seed']} | {'yes' if r['on_handle'] else 'no'} | "
            f"{r['centroid_share_from_handle_end']:.2f} | <= {r['handle_share']:.2f} | "
            f"{r['mean_prob_handle']:.2f} | {rest} | {r['pred_share']:.2f} |"
        )
    lines += [
        "",
        f"Tools whose cluster is on the handle for most seeds: {n_tools_ok} of {len(args.tools)}",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    (args.out / "tools.md").write_text(text)
    (args.out / "tools.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
