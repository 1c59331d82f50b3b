"""The receiver axis's tables: `receiver_tables` reads the receivers' run folders
(``DIR/receivers/<name>/episodes.jsonl``) back and writes ``DIR/receivers.md`` and
``DIR/receivers.json``: per receiver the method rows of Table I (success, visibility,
reachability, safe %) and the planning and safety figures (`safety_rows`), then the mean
over the receivers of each method's rates."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from contacthandover.benchmark.receivers import ReceiverRun


def _rate(values: list[bool]) -> float | None:
    return float(np.mean(values)) if values else None


def _split_total(safety: list[dict], key: str) -> int | None:
    """Sum of `key` over the safety records; None when a record predates the split."""
    if not safety or any(key not in s for s in safety):
        return None
    return int(sum(int(s[key] or 0) for s in safety))


def safety_rows(records: list[dict]) -> dict[str, dict]:
    """Per method: episodes, safe share (episodes with a safety record whose ``safe`` holds,
    over the episodes with a record), planning success (over episodes that planned), median,
    90th percentile and largest planning seconds, total contacts, episodes with a contact,
    the contacts split into the robot's and the object's (held or dropped), smallest
    clearance."""
    out: dict[str, dict] = {}
    for method in dict.fromkeys(r["method"] for r in records):
        rs = [r for r in records if r["method"] == method]
        safety = [r.get("safety") for r in rs if r.get("safety")]
        planned = [s for s in safety if s.get("planning_success") is not None]
        planning_s = [s["planning_s"] for s in planned if s.get("planning_s") is not None]
        clearances = [s["min_clearance_m"] for s in safety if s.get("min_clearance_m") is not None]
        out[method] = {
            "episodes": len(rs),
            "safe": _rate([bool(s.get("safe")) for s in safety]),
            "planning_success": _rate([bool(s["planning_success"]) for s in planned]),
            "planning_s_median": float(np.median(planning_s)) if planning_s else None,
            "planning_s_p90": float(np.percentile(planning_s, 90)) if planning_s else None,
            "planning_s_max": float(max(planning_s)) if planning_s else None,
            "contacts": int(sum(int(s.get("contacts") or 0) for s in safety)),
            "episodes_with_contact": sum(1 for s in safety if int(s.get("contacts") or 0) > 0),
            # split by body where the record has it (older records: None)
            "robot_contacts": _split_total(safety, "robot_contacts"),
            "object_contacts": _split_total(safety, "object_contacts"),
            "min_clearance_m": float(min(clearances)) if clearances else None,
        }
    return out


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def receiver_tables(out_dir: Path, runs: list[ReceiverRun]) -> dict:
    """Write ``receivers.md`` / ``receivers.json`` into `out_dir` from the receivers' folders
    (``out_dir/receivers/<name>/episodes.jsonl``); returns the JSON."""
    from contacthandover.benchmark.episodes import read_episodes
    from contacthandover.report.tables import method_rows

    out_dir = Path(out_dir)
    groups: dict[str, list[dict]] = {}
    for run in runs:
        path = out_dir / "receivers" / run.name / "episodes.jsonl"
        records = read_episodes(path) if path.is_file() else []
        groups.setdefault(run.group or run.name, []).extend(records)
    tables: dict[str, dict] = {}
    for name, records in groups.items():
        rows = method_rows(records) if records else []
        tables[name] = {"rows": rows, "safety": safety_rows(records)}
    methods = list(dict.fromkeys(r["method"] for t in tables.values() for r in t["rows"]))
    mean = {}
    for m in methods:
        per = [
            next(r for r in t["rows"] if r["method"] == m)
            for t in tables.values()
            if any(r["method"] == m for r in t["rows"])
        ]
        safe = [
            t["safety"][m]["safe"]
            for t in tables.values()
            if m in t["safety"] and t["safety"][m]["safe"] is not None
        ]
        mean[m] = {
            k: float(np.mean([p[k] for p in per]))
            for k in ("success", "visibility", "reachability")
            if all(p.get(k) is not None for p in per)
        }
        mean[m]["safe"] = float(np.mean(safe)) if safe else None
        mean[m]["receivers"] = len(per)
    lines = ["# Table I per receiver", ""]
    for name, t in tables.items():
        lines += [
            f"## {name}",
            "",
            "| method | n | success % | visibility % | reachability % "
            "| safe % | planning ok % | planning s (median) | contacts |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in t["rows"]:
            s = t["safety"].get(r["method"], {})
            ps = s.get("planning_s_median")
            lines.append(
                f"| {r['method']} | {r.get('episodes', '')} | {_pct(r.get('success'))} | "
                f"{_pct(r.get('visibility'))} | {_pct(r.get('reachability'))} | "
                f"{_pct(s.get('safe'))} | {_pct(s.get('planning_success'))} | "
                f"{'–' if ps is None else f'{ps:.3f}'} | {s.get('contacts', 0)} |"
            )
        lines.append("")
    lines += [
        "## mean over the receivers",
        "",
        "| method | receivers | success % | visibility % | reachability % | safe % |",
        "|---|---|---|---|---|---|",
    ]
    for m, v in mean.items():
        lines.append(
            f"| {m} | {v['receivers']} | {_pct(v.get('success'))} | {_pct(v.get('visibility'))} "
            f"| {_pct(v.get('reachability'))} | {_pct(v.get('safe'))} |"
        )
    data = {
        "receivers": [
            {"name": r.name, "group": r.group, "seeds": r.seeds, "receiver": r.receiver.to_json()}
            for r in runs
        ],
        "tables": {k: {"rows": v["rows"], "safety": v["safety"]} for k, v in tables.items()},
        "mean": mean,
    }
    (out_dir / "receivers.md").write_text("\n".join(lines) + "\n")
    (out_dir / "receivers.json").write_text(json.dumps(data, indent=1, default=float))
    return data
