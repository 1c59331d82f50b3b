"""The attribution files of a benchmark folder: ``attribution.csv`` (one row per method and
reading: count and percent per stage) and ``attribution.md`` (one table per reading), drawn
from `contacthandover.metrics.attribution.attribution_rows`.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from contacthandover.metrics import READINGS
from contacthandover.metrics.attribution import STAGES, attribution_rows


def attribution_markdown(rows: Sequence[dict], ceilings: Sequence[str] = ()) -> str:
    """``attribution.md``: one table per reading, a row per method, count and percent per
    stage. Methods named in ``ceilings`` are labelled as oracle ceilings."""
    lines = ["# Where the handovers are lost", ""]
    lines.append(
        "Each episode is charged to the first stage that did not succeed (see "
        "`contacthandover.metrics.attribution`); each row sums to 100 %."
    )
    for reading in READINGS:
        sub = [r for r in rows if r["reading"] == reading]
        if not sub:
            continue
        lines += ["", f"## {reading} reading", ""]
        lines.append("| method | episodes | " + " | ".join(STAGES) + " |")
        lines.append("|---|---:|" + "---:|" * len(STAGES))
        for r in sub:
            name = r["method"] + (" (oracle ceiling)" if r["method"] in ceilings else "")
            cells = [f"{r[s]} ({r[f'{s}_pct']:.1f} %)" for s in STAGES]
            lines.append(f"| {name} | {r['episodes']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_attribution(
    out_dir: Path,
    records: Sequence,
    methods: Sequence[str] | None = None,
    ceilings: Sequence[str] = (),
) -> dict[str, Path]:
    """Write ``attribution.csv`` (one row per method and reading: counts and percents per
    stage) and ``attribution.md`` into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = attribution_rows(records, READINGS, methods)
    columns = ["method", "reading", "episodes"]
    columns += [c for s in STAGES for c in (s, f"{s}_pct")]
    csv_path = out_dir / "attribution.csv"
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    md_path = out_dir / "attribution.md"
    md_path.write_text(attribution_markdown(rows, ceilings))
    return {"attribution_csv": csv_path, "attribution_md": md_path}
