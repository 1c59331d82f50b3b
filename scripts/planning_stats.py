"""Planning and safety figures of benchmark runs (issue 18's targets): per run folder, all
its methods pooled, from `contacthandover.report.receivers.safety_rows`.

    .venv/bin/python scripts/planning_stats.py runs/table1 runs/receivers5/receivers/*

Planning success counts the episodes that asked the planner for a path (an episode that
failed before the arm motion, or A4, which keeps its post-grasp pose, did not).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from contacthandover.benchmark.episodes import read_episodes
from contacthandover.report.receivers import safety_rows


def _f(v, d=3) -> str:
    return "-" if v is None else f"{v:.{d}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description="planning and safety figures of benchmark runs")
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    stats = []
    for folder in args.runs:
        path = folder / "episodes.jsonl"
        if not path.is_file():
            raise SystemExit(f"{path}: not found (give benchmark run folders)")
        rows = [{**r, "method": "all"} for r in read_episodes(path)]
        stats.append({"run": str(folder), **safety_rows(rows).get("all", {"episodes": 0})})
    if args.json:
        print(json.dumps(stats, indent=2))
        return 0
    print(
        "| run | episodes | safe % | planning success | median s | p90 s | max s | "
        "episodes with contact | min clearance m |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for s in stats:
        print(
            f"| {s['run']} | {s['episodes']} | {_f(s.get('safe'))} | "
            f"{_f(s.get('planning_success'))} | {_f(s.get('planning_s_median'))} | "
            f"{_f(s.get('planning_s_p90'), 2)} | {_f(s.get('planning_s_max'), 2)} | "
            f"{s.get('episodes_with_contact', 0)} | {_f(s.get('min_clearance_m'))} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
