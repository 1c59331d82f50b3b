"""The attribution files (``attribution.csv``, ``attribution.md``) of hand-built records."""

from __future__ import annotations

import csv

from contacthandover.metrics.attribution import STAGES
from contacthandover.report.attribution import attribution_markdown, write_attribution

GRASP_OK = {"success": True, "attempts": [{"outcome": "held"}]}


def delivered(method: str, v: float, r: float, lenient=(0.9, 0.9)) -> dict:
    readings = {
        name: {"visibility": a, "reachability": b}
        for name, (a, b) in (("strict", (v, r)), ("lenient", lenient))
    }
    return {
        "object": "mug",
        "seed": 0,
        "method": method,
        "grasp": GRASP_OK,
        "handover": {"orientation": {"success": True}},
        "visibility": v,
        "reachability": r,
        "failure": None,
        "metric_readings": readings,
    }


def dropped(method: str) -> dict:
    return {
        "object": "mug",
        "seed": 1,
        "method": method,
        "grasp": GRASP_OK,
        "handover": None,
        "failure": "object dropped while driving to the receiver",
    }


RECORDS = [
    delivered("ours", 0.3, 0.9),
    delivered("ours", 0.8, 0.7),
    dropped("ours"),
    delivered("oracle", 0.9, 0.9),
    dropped("oracle"),
]


def test_csv_and_markdown_per_method_and_reading(tmp_path):
    paths = write_attribution(tmp_path / "run", RECORDS, ["ours", "oracle"], ceilings=["oracle"])
    assert set(paths) == {"attribution_csv", "attribution_md"}
    with open(paths["attribution_csv"]) as f:
        back = list(csv.DictReader(f))
    assert [(r["method"], r["reading"]) for r in back] == [
        ("ours", "strict"),
        ("ours", "lenient"),
        ("oracle", "strict"),
        ("oracle", "lenient"),
    ]
    assert list(back[0])[:3] == ["method", "reading", "episodes"]
    assert len(back[0]) == 3 + 2 * len(STAGES)
    ours = back[0]
    assert (ours["episodes"], ours["transport"], ours["visibility"], ours["none"]) == (
        "3",
        "1",
        "1",
        "1",
    )
    assert ours["none_pct"] == "33.3" and ours["transport_pct"] == "33.4"  # sums to 100
    assert back[1]["none"] == "2"  # lenient: both delivered episodes succeed
    md = paths["attribution_md"].read_text()
    assert md.startswith("# Where the handovers are lost")
    assert "## strict reading" in md and "## lenient reading" in md
    assert "| oracle (oracle ceiling) | 2 |" in md and "| ours | 3 |" in md


def test_markdown_skips_a_reading_without_rows():
    row = {"method": "ours", "reading": "strict", "episodes": 1}
    row |= {s: int(s == "none") for s in STAGES}
    row |= {f"{s}_pct": 100.0 * (s == "none") for s in STAGES}
    md = attribution_markdown([row])
    assert "## strict reading" in md and "## lenient reading" not in md
    assert "| ours | 1 | " in md and "1 (100.0 %) |" in md
