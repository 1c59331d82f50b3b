"""The agreement table of the readings against a hand count and Cohen's kappa by hand."""

from __future__ import annotations

import pytest

from contacthandover.report.agreement import agreement, agreement_rows, write_agreement


def test_kappa_and_counts_by_hand():
    a = [True, True, True, False, False, False, True, False]
    b = [True, True, False, False, False, True, True, False]
    s = agreement(a, b)
    assert (s["both"], s["first_only"], s["second_only"], s["neither"]) == (3, 1, 1, 3)
    assert s["accuracy"] == pytest.approx(6 / 8)
    # p_e = 0.5 * 0.5 + 0.5 * 0.5 = 0.5 -> kappa = (0.75 - 0.5) / 0.5
    assert s["kappa"] == pytest.approx(0.5)
    assert agreement([True, True], [True, True])["kappa"] is None  # p_e = 1
    assert agreement([True, False], [False, True])["kappa"] == pytest.approx(-1.0)
    with pytest.raises(ValueError):
        agreement([], [])


def _record(obj, strict, lenient, take, failure=None):
    return {
        "object": obj,
        "failure": failure,
        "success": strict,
        "metric_readings": {
            "strict": {"success": strict},
            "lenient": {"success": lenient},
            "take": {"success": take},
        },
    }


def test_rows_per_object_skip_failed_and_unreadable(tmp_path):
    records = [
        _record("mug", True, True, True),
        _record("mug", False, True, False),
        _record("pan", False, True, True),
        _record("pan", False, False, False, failure="grasp failed"),
        {"object": "pan", "failure": None, "success": True, "metric_readings": {}},
    ]
    rows = agreement_rows(records)
    overall = {(r["first"], r["second"]): r for r in rows if r["scope"] == "all"}
    assert overall[("strict", "take")]["n"] == 3
    assert overall[("lenient", "take")]["first_only"] == 1
    assert {r["scope"] for r in rows} == {"all", "mug", "pan"}
    paths = write_agreement(tmp_path, records)
    assert "strict vs take" in paths["agreement.md"].read_text()
    assert write_agreement(tmp_path / "x", [records[-1]]) == {}
