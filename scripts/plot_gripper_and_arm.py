"""Pictures to check the pure grasping/delivery geometry by eye.

    .venv/bin/python scripts/plot_gripper_and_arm.py --out /tmp/ch_plots

gripper_boxes.png: the Fetch gripper's collision meshes (grey vertices) and the fitted boxes
(palm, fingers: blue; closing volume: green) in the gripper_link frame, three projections.
handover_position.png: f_total over the valid shoulder x elbow grid and the receiver's arm at
the chosen configuration (sagittal plane), for three body heights and a seated person.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from contacthandover.delivery.arm import PlanarArm  # noqa: E402
from contacthandover.delivery.position import evaluate_grid, handover_position  # noqa: E402
from contacthandover.human_model import HumanModel  # noqa: E402
from contacthandover.robot.gripper import (  # noqa: E402
    fetch_gripper_geometry,
    gripper_meshes_in_gripper,
)


def _rect(ax, box, i, j, color):
    c, h = box.T_frame_box[:3, 3], box.half_extents_m
    ax.add_patch(
        plt.Rectangle((c[i] - h[i], c[j] - h[j]), 2 * h[i], 2 * h[j], fill=False, ec=color, lw=1.5)
    )


def plot_gripper(out: Path, width_m: float = 0.06) -> None:
    g = fetch_gripper_geometry()
    boxes = g.boxes_in_gripper(width_m)
    closing = g.closing_box_in_gripper(width_m)
    meshes = gripper_meshes_in_gripper(width_m)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.5))
    for ax, (i, j, name) in zip(
        axes, [(0, 1, "x-y (top)"), (0, 2, "x-z (side)"), (1, 2, "y-z (front)")], strict=True
    ):
        for m in meshes:
            ax.plot(m.vertices[:, i], m.vertices[:, j], ".", ms=1, color="0.5")
        for b in boxes:
            _rect(ax, b, i, j, "tab:blue")
        _rect(ax, closing, i, j, "tab:green")
        ax.set_aspect("equal")
        ax.set_title(f"gripper_link {name}, width {width_m * 100:.0f} cm")
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
    fig.tight_layout()
    fig.savefig(out / "gripper_boxes.png", dpi=110)
    plt.close(fig)


def winter_human(H: float, drop: float = 0.0) -> HumanModel:
    sh = np.array([0.0, 0.0, 0.818 * H - drop])
    L1, L2, Lh = 0.186 * H, 0.146 * H, 0.108 * H
    return HumanModel(
        np.eye(4),
        H,
        70.0,
        sh,
        sh,
        sh,
        sh,
        sh + [0, 0, 0.12 * H],
        0.53 * H - drop,
        0.818 * H - drop,
        L1,
        L2,
        Lh,
        1.96,
        1.12,
        0.42,
        np.array([1.0, 0, 0]),
        np.array([0, -1.0, 0]),
    )


def plot_position(out: Path, object_mass_kg: float = 0.3) -> None:
    people = [
        ("1.50 m", winter_human(1.5)),
        ("1.70 m", winter_human(1.7)),
        ("1.90 m", winter_human(1.9)),
        ("1.70 m seated", winter_human(1.7, 0.45)),
    ]
    fig, axes = plt.subplots(2, 4, figsize=(16, 8))
    for k, (label, h) in enumerate(people):
        arm = PlanarArm.from_human(h)
        grid = evaluate_grid(arm, object_mass_kg)
        best = handover_position(h, object_mass_kg)
        ax = axes[0, k]
        im = ax.imshow(
            grid.f_total.T,
            origin="lower",
            aspect="auto",
            extent=[-2.5, 182.5, -2.5, 147.5],
            cmap="viridis",
        )
        ax.plot(best.shoulder_deg, best.elbow_deg, "r*", ms=14)
        ax.set_xlabel("shoulder flexion (deg)")
        ax.set_ylabel("elbow flexion (deg)")
        ax.set_title(f"{label}: f_total (valid cells)")
        fig.colorbar(im, ax=ax)
        ax = axes[1, k]
        pts = arm.joint_points(np.deg2rad(best.shoulder_deg), np.deg2rad(best.elbow_deg))
        chain = np.array([[0, 0], pts["elbow"], pts["wrist"], pts["hand"]]) + [
            0,
            h.shoulder_height_m,
        ]
        valid_hand = grid.hand_uz[grid.valid] + [0, h.shoulder_height_m]
        ax.plot(valid_hand[:, 0], valid_hand[:, 1], ".", ms=2, color="0.7", label="candidates")
        ax.plot(chain[:, 0], chain[:, 1], "o-", lw=3, label="chosen arm")
        ax.axhline(h.waist_height_m, ls="--", color="tab:orange", label="waist")
        ax.axhline(h.shoulder_height_m, ls="--", color="tab:red", label="shoulder")
        ax.plot([0, 0], [0, h.height_m - drop_of(h)], color="k", lw=1)
        ax.set_xlim(-0.3, 0.9)
        ax.set_ylim(0, 2.0)
        ax.set_aspect("equal")
        ax.set_xlabel("forward (m)")
        ax.set_ylabel("height (m)")
        ax.set_title(
            f"hand at {best.position_world[0]:.2f} m fwd, {best.position_world[2]:.2f} m up"
        )
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "handover_position.png", dpi=100)
    plt.close(fig)


def drop_of(h: HumanModel) -> float:
    return 0.818 * h.height_m - h.shoulder_height_m


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("/tmp/ch_plots"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    plot_gripper(args.out)
    plot_position(args.out)
    print(f"wrote {args.out}/gripper_boxes.png and handover_position.png")


if __name__ == "__main__":
    main()
