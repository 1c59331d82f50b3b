"""scripts/grasp_attempts.py on two hand-written run folders."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "grasp_attempts.py"


def _episode(obj, seed, method, attempts, executed, failure=None):
    return {
        "object": obj,
        "seed": seed,
        "method": method,
        "failure": failure,
        "grasp": {
            "success": executed is not None,
            "executed_index": executed,
            "attempts": [
                {
                    "index": i,
                    "outcome": o,
                    "stage": "physics" if o != "skipped_table" else "kinematics",
                }
                for i, o in attempts
            ],
        },
    }


def _run(folder: Path, episodes) -> Path:
    folder.mkdir()
    (folder / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    return folder


def test_counts_distinct_candidates_once_and_compares_executed(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("grasp_attempts", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    a = _run(
        tmp_path / "a",
        [
            # two methods of one task share candidate 3's slip: counted once
            _episode("mug", 0, "ours", [(3, "slipped"), (5, "success")], 5),
            _episode("mug", 0, "a1", [(3, "slipped"), (7, "skipped_table"), (5, "success")], 5),
            _episode("cup", 0, "ours", [(1, "missed")], None, "grasp failed: all tried"),
        ],
    )
    b = _run(
        tmp_path / "b",
        [
            _episode("mug", 0, "ours", [(3, "success")], 3),
            _episode("mug", 0, "a1", [(3, "success")], 3, "object dropped during the arm motion"),
            _episode("cup", 0, "ours", [(1, "success")], 1),
            _episode("cup", 1, "ours", [(1, "success")], 1),  # not in run a: left out
        ],
    )
    assert mod.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "| mug | 1 / 2 (50 %) | 1 / 1 (100 %) |" in out
    assert "| cup | 0 / 1 (0 %) | 1 / 1 (100 %) |" in out
    assert "**1 / 3 (33 %)** | **2 / 2 (100 %)**" in out
    assert "| attempts per episode | 1.67 | 1.00 |" in out
    assert "| lost at grasping | 1 | 0 |" in out
    assert "object dropped during the arm motion 1" in out
    assert "| same executed candidate as " in out and "| 3 of 3 | 0 of 3 |" in out


def test_a_folder_without_episodes_is_a_one_line_error(tmp_path):
    spec = importlib.util.spec_from_file_location("grasp_attempts", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit, match="no episodes.jsonl"):
        mod.main([str(tmp_path), str(tmp_path)])
