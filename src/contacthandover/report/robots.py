"""The robot axis's tables: `robot_tables` reads the robots' run folders
(``DIR/robots/<name>/episodes.jsonl``) back and writes ``DIR/robots.md`` and
``DIR/robots.json``: Table I with one block of columns per robot (success, visibility,
reachability under the strict reading, the lenient success and the take's where recorded,
grasp and planning success, contacts with the receiver (the robot's / the object's, held or
dropped), median episode seconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from contacthandover.report.receivers import safety_rows


def _pct(x: float | None) -> str:
    return "–" if x is None or x != x else f"{100 * x:.1f}"


def _contacts(safety: dict) -> str:
    """Contact points with the receiver: "robot / object" where the records split them."""
    robot, obj = safety.get("robot_contacts"), safety.get("object_contacts")
    if robot is None or obj is None:
        return str(safety.get("contacts", 0))
    return f"{robot} / {obj}"


def _grasp_rate(records: list[dict]) -> float | None:
    held = [bool((r.get("grasp") or {}).get("success")) for r in records]
    return float(np.mean(held)) if held else None


def _seconds(records: list[dict]) -> float | None:
    s = [(r.get("timings_s") or {}).get("total") for r in records]
    s = [float(v) for v in s if v is not None]
    return float(np.median(s)) if s else None


def robot_tables(out_dir: Path, robots: list[str]) -> dict:
    """Write ``robots.md`` / ``robots.json`` into `out_dir` from the robots' folders
    (``out_dir/robots/<name>/episodes.jsonl``); returns the JSON."""
    from contacthandover.benchmark.episodes import read_episodes
    from contacthandover.report.tables import method_rows

    out_dir = Path(out_dir)
    tables: dict[str, dict] = {}
    for name in robots:
        path = out_dir / "robots" / name / "episodes.jsonl"
        records = read_episodes(path) if path.is_file() else []
        rows = method_rows(records) if records else []
        by_method = {
            m: [r for r in records if r["method"] == m] for m in {r["method"] for r in rows}
        }
        for row in rows:
            recs = by_method[row["method"]]
            row["grasp_success"] = _grasp_rate(recs)
            row["episode_s_median"] = _seconds(recs)
        tables[name] = {"rows": rows, "safety": safety_rows(records)}
    methods = list(dict.fromkeys(r["method"] for t in tables.values() for r in t["rows"]))
    cols = ("success", "visibility", "reachability", "lenient_success", "take_success")
    head = "| method | " + " | ".join(
        f"{name}: n | {name}: grasp % | {name}: planning % | {name}: success % | "
        f"{name}: visibility % | {name}: reachability % | {name}: lenient success % | "
        f"{name}: take % | {name}: contacts (robot / object) | {name}: episode s"
        for name in tables
    )
    lines = ["# Table I per robot", "", head + " |", "|---|" + "---|" * (10 * len(tables))]
    for m in methods:
        cells = [m]
        for t in tables.values():
            r = next((x for x in t["rows"] if x["method"] == m), None)
            s = t["safety"].get(m, {})
            if r is None:
                cells += ["–"] * 10
                continue
            sec = r.get("episode_s_median")
            cells += [
                str(r.get("episodes", "")),
                _pct(r.get("grasp_success")),
                _pct(s.get("planning_success")),
                *(_pct(r.get(k)) for k in cols),
                _contacts(s),
                "–" if sec is None else f"{sec:.1f}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    data = {"robots": list(robots), "tables": tables}
    (out_dir / "robots.md").write_text("\n".join(lines) + "\n")
    (out_dir / "robots.json").write_text(json.dumps(data, indent=1, default=float))
    return data
