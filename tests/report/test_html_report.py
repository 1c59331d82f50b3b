"""The HTML report of handover and benchmark folders (files, links, labels), without a browser."""

from __future__ import annotations

import base64
import csv
import re
from pathlib import Path

import pytest
from report_folders import make_benchmark_folder, make_handover_folder

from contacthandover.errors import InputError
from contacthandover.report import html as html_report
from contacthandover.report.html import build_report
from contacthandover.report.tables import PREDICTED_LABEL


def _refs(page: str) -> list[str]:
    return re.findall(r'(?:src|href)="([^"]+)"', page)


def _check_self_contained(index: Path) -> str:
    """Every src/href of every page is relative and exists under report/; no network."""
    pages = [index, *sorted((index.parent / "objects").glob("*.html"))]
    for page_path in pages:
        page = page_path.read_text()
        assert "http://" not in page and "https://" not in page
        for ref in _refs(page):
            assert not ref.startswith(("/", "file:")), ref
            target = (page_path.parent / ref).resolve()
            assert target.is_file(), f"{page_path.name} links a missing {ref}"
            assert index.parent.resolve() in target.parents
    return index.read_text()


def test_handover_report(tmp_path):
    run = make_handover_folder(tmp_path / "mug")
    index = build_report(run)
    assert index == run / "report" / "index.html"
    page = _check_self_contained(index)
    # the table: this episode's values beside the paper's (ours 71.7 / 90.2 / 68.5)
    assert re.search(
        r"<td>ours</td><td>82\.0</td><td>[^<]*</td><td class=\"paper\">71\.7</td>", page
    )
    assert "<td>90.2</td>" not in page and '<td class="paper">90.2</td>' in page
    assert "failed: object dropped during the arm motion" in page  # a4's reason
    assert 'class="badge synthetic"' in page
    assert "inside the gripper" in page and "visible" in page and "hidden" in page
    assert "#1 (combined ranking)" in page and "2 (1 skipped_table, 1 success)" in page
    # one card, both methods, their pictures copied
    assert page.count('<article class="card"') == 1
    for name in ("ours_third_person.png", "ours_eye_view.png", "ours_eye_contacts.png"):
        assert (run / "report" / "img" / "mug_s0" / name).is_file()
    assert (run / "report" / "img" / "mug_s0" / "grasp_1.png").is_file()  # ours' and a4's
    assert 'loading="lazy"' in page
    # a 3D view only for the method that reached a handover pose (a4 failed)
    scenes = run / "report" / "scenes"
    assert sorted(p.name for p in scenes.glob("*.glb")) == ["mug_s0_ours.glb"]
    js = (scenes / "mug_s0_ours.js").read_text()
    encoded = re.search(r'= "([A-Za-z0-9+/=]+)";', js).group(1)
    assert base64.b64decode(encoded) == (scenes / "mug_s0_ours.glb").read_bytes()
    assert page.index("scenes/mug_s0_ours.js") < page.index("assets/viewer.js")


def test_report_rebuild_is_stable(tmp_path):
    run = make_handover_folder(tmp_path / "mug")
    first = build_report(run).read_text()
    assert build_report(run).read_text() == first


def test_benchmark_report_labels_predicted_rows(tmp_path):
    run = tmp_path / "bench"
    records = make_benchmark_folder(run, objects=("ycb:hammer", "ycb:knife"), seeds=(0, 1))
    page = _check_self_contained(build_report(run, grasp_pictures=False))
    with open(run / "table.csv", newline="") as f:
        rows = {r["method"]: r for r in csv.DictReader(f)}
    assert {r["scored_against"] for r in rows.values()} == {"predicted_cluster"}
    md = (run / "table.md").read_text()
    assert f"| predicted ({PREDICTED_LABEL}) |" in md
    assert "No ground truth for ycb:hammer, ycb:knife" in page
    assert html_report.PREDICTED_NOTE in page and "vs predicted cluster" in page
    # the table is table.csv's: ours' visibility mean over the 4 episodes
    ours = [r["visibility"] for r in records if r["method"] == "ours"]
    assert f"<td>ours</td><td>{100 * sum(ours) / 4:.1f} " in page
    assert page.count('<article class="card"') == 4  # small: cards on the index
    assert (run / "report" / "img" / "methods.png").is_file()
    assert "failed: no reachable orientation" in page


def test_mixed_benchmark_says_which_objects_lack_maps(tmp_path):
    run = tmp_path / "bench"
    make_benchmark_folder(run, objects=("mug", "ycb:spoon"), methods=("ours",))
    page = build_report(run, grasp_pictures=False, max_3d=0).read_text()
    assert "No ground truth for ycb:spoon:" in page
    assert "objects without maps: vs predicted cluster" in page
    assert "scenes/" not in page and "viewer.js" not in page  # max_3d=0


def test_large_benchmark_gets_object_pages(tmp_path, monkeypatch):
    monkeypatch.setattr(html_report, "CARDS_ON_INDEX", 2)
    run = tmp_path / "bench"
    make_benchmark_folder(run, objects=("mug", "ycb:hammer"), seeds=(0, 1), methods=("ours",))
    index = build_report(run, grasp_pictures=False, max_3d=0)
    page = _check_self_contained(index)
    assert '<article class="card"' not in page
    assert 'href="objects/mug.html"' in page and 'href="objects/ycb-hammer.html"' in page
    sub = (run / "report" / "objects" / "ycb-hammer.html").read_text()
    assert sub.count('<article class="card"') == 2
    assert 'src="../img/ycb-hammer_s1/ours_eye_contacts.png"' in sub


def test_bad_folders_are_one_line_errors(tmp_path):
    with pytest.raises(InputError, match="is not a folder"):
        build_report(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="neither a handover folder"):
        build_report(tmp_path / "empty")
    assert not (tmp_path / "empty" / "report").exists()
    run = make_handover_folder(tmp_path / "mug")
    with pytest.raises(InputError, match="max_3d"):
        build_report(run, max_3d=-1)
    (run / "result_ours.json").write_text("{not json")
    with pytest.raises(InputError, match="unreadable .*result_ours.json"):
        build_report(run)


def test_report_command(tmp_path, capsys):
    from contacthandover.commands import report

    run = make_handover_folder(tmp_path / "mug")
    assert report.main(run, max_3d=0, grasp_pictures=False) == 0
    assert str((run / "report" / "index.html").resolve()) in capsys.readouterr().out
