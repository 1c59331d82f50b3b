"""The model card of a trained contact model: its JSON record, the Markdown page and the
loss curve written beside the weights."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from contacthandover.contacts.voxnet import VoxNet, load_checkpoint, save_checkpoint
from contacthandover.errors import InputError


def write_outputs(out: Path, net: VoxNet, card: dict) -> None:
    """Weights (``out``), ``.json``/``.md`` model card and ``_loss.png`` beside them."""
    save_checkpoint(out, net, card)
    out.with_suffix(".json").write_text(json.dumps(card, indent=1, sort_keys=True) + "\n")
    out.with_suffix(".md").write_text(card_markdown(card))
    plot_loss(card["loss_curve"], out.with_name(out.stem + "_loss.png"), card["split"])


def card_markdown(card: dict) -> str:
    m = card["metrics"]
    cfg = card.get("config", {})

    def f(v):
        return "-" if v is None else f"{v:.3f}"

    lines = [
        f"# Contact model `{card['split']}`",
        "",
        f"- model: {card['model']}, widths {card['widths']}, {card['parameters']:,} parameters",
        f"- data: contact source `{card['contact_source']}`, data version `{card['data_version']}`",
        f"- training objects ({len(card['train_objects'])}): {', '.join(card['train_objects'])}",
        f"- held out: {', '.join(card['heldout_objects']) or 'none'}",
        f"- epochs {card['epochs']}, batch {card['config']['batch_size']}, seed {card['seed']}, "
        f"{card['threads']} thread(s), torch {card['torch']}",
        f"- wall time: {card['wall_time_s'] / 60:.1f} min; final loss {f(card['final_loss'])}",
        "",
        f"- recipe: inputs `{cfg.get('inputs', 'mesh')}`, target "
        f"`{cfg.get('target', 'participant')}`, class weights "
        f"{list(cfg.get('class_weights', []))}, {card.get('tta_views', 1)} test-time view(s)",
        "",
        f"Surface voxels of {card.get('evaluated_on', 'unrotated mesh voxelizations')}; error = "
        "share of misclassified observed surface voxels for the best-matching participant map "
        "(ContactDB's metric), F1 = contact voxels against the majority-vote map.",
        "",
        "| objects | threshold | error, best participant | F1 vs majority (mean) | F1 (median) "
        "| predicted share (median) |",
        "|---|---|---|---|---|---|",
    ]
    for key in ("t050", "calibrated"):
        mm = m[key]
        for part in ("train", "heldout"):
            lines.append(
                f"| {'training' if part == 'train' else 'held out'} | {mm['threshold']:.2f} | "
                f"{f(mm[part + '_mean_error_best'])} | {f(mm[part + '_mean_f1_majority'])} | "
                f"{f(mm.get(part + '_median_f1_majority'))} | "
                f"{f(mm.get(part + '_median_pred_contact_share'))} |"
            )
    fused = cfg.get("inputs") == "fused"
    recipe = (
        f" --inputs {cfg['inputs']} --target {cfg['target']} --class-weights "
        f"{' '.join(f'{w:g}' for w in cfg['class_weights'])} --tta-views {card['tta_views']}"
        + (f" --loss-norm {cfg['loss_norm']}" if "loss_norm" in cfg else "")
        if "inputs" in cfg
        else ""
    )
    lines += [
        "",
        f"Threshold {card['threshold']:.3f} chosen for the best mean F1 on the training objects"
        + (" at the validation poses." if fused else "."),
        "",
        "Re-create: "
        + (
            "`python scripts/cache_fused_grids.py --objects <the training objects> --seeds "
            f"{min(cfg['train_seeds'])}-{max(cfg['val_seeds'])}`, then "
            if fused
            else ""
        )
        + "`contacthandover train-contacts --split "
        f"{card['split']} --epochs {card['epochs']} --seed {card['seed']} --widths "
        f"{' '.join(map(str, card['widths']))} --batch-size {card['config']['batch_size']} "
        f"--threads {card['threads']}{recipe} --out PATH`",
        "",
        "Measured quality on the benchmark poses (seeds 0-2, never trained on): "
        "`docs/contacts/experiments.md`.",
        "",
    ]
    return "\n".join(lines + measured_markdown(card.get("measured")))


MEASURED_COLUMNS = (
    ("objects", "objects", "s"),
    ("rule", "contact rule", "s"),
    ("f1_mean", "F1 vs majority, mean", "f"),
    ("f1_median", "F1 vs majority, median", "f"),
    ("f1_each_mean", "F1 vs each participant, mean", "f"),
    ("pred_share_median", "predicted share (median)", "f"),
    ("ref_share_median", "majority share (median)", "f"),
    ("centroid_within_2cm", "centroid within 2 cm of the majority's regions", "%"),
)


def measured_markdown(measured: dict | None) -> list[str]:
    """Markdown lines of a card's ``measured`` record (quality measured after training:
    ``where``, ``command``, ``rows`` of `MEASURED_COLUMNS`, optional ``note``); none without."""
    if not measured:
        return []

    def cell(v, kind):
        if v is None:
            return "-"
        return str(v) if kind == "s" else (f"{100 * v:.0f} %" if kind == "%" else f"{v:.3f}")

    lines = [
        "## Measured after training",
        "",
        f"{measured['where']}. Command: `{measured['command']}`.",
        "",
        "| " + " | ".join(head for _, head, _ in MEASURED_COLUMNS) + " |",
        "|---" * len(MEASURED_COLUMNS) + "|",
    ]
    for row in measured["rows"]:
        lines.append(
            "| " + " | ".join(cell(row.get(k), kind) for k, _, kind in MEASURED_COLUMNS) + " |"
        )
    if measured.get("note"):
        lines += ["", measured["note"]]
    return lines + [""]


def attach_measured(weights: Path, measured: dict) -> dict:
    """Record ``measured`` (`measured_markdown`) in a trained checkpoint's card: rewrites the
    weights file's card, ``.json``, ``.md`` and loss curve; returns the card."""
    if not isinstance(measured, dict) or not {"where", "command", "rows"} <= set(measured):
        raise InputError("a measured record needs 'where', 'command' and 'rows'")
    net, card = load_checkpoint(Path(weights))
    card = {**card, "measured": measured}
    write_outputs(Path(weights), net, card)
    return card


def plot_loss(losses: Sequence[float], path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3), dpi=90)
    ax.plot(np.arange(1, len(losses) + 1), losses, lw=1.5)
    ax.set_xlabel("epoch")
    ax.set_ylabel("weighted CE (surface voxels)")
    ax.set_title(f"contact model {title}".strip())
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
