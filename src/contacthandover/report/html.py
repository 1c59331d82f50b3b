"""A self-contained HTML report of a `handover` or `benchmark` run folder.

``build_report(DIR)`` writes ``DIR/report/index.html`` (plus ``report/img``, ``report/scenes``
and ``report/assets``); the page opens from ``file://`` with no server and no network:
images are copied next to it and linked relatively, the 3D scenes are base64 GLB strings in
classic ``<script>`` files (browsers block ES modules and ``fetch`` from ``file://``), shown by
the bundled viewer ``report_assets/viewer.js``.

Content: the results table beside the paper's Table I (a benchmark's ``table.csv``, or a
handover's per-method values), the benchmark plots, one card per (object, seed) with the
methods side by side (third-person and receiver-eye pictures, the contacts coloured visible /
hidden / inside the gripper, the executed grasp with its S, O, C and attempts, metric values,
failure reasons), the predicted contacts next to the ground truth, and an interactive 3D
view of one or a few handovers. Everything is read from the run folder's files.
A benchmark with more than `CARDS_ON_INDEX` cards gets one page per object.
"""

from __future__ import annotations

import base64
import csv
import html
import json
import logging
import os
import shutil
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError
from contacthandover.transforms import apply

log = logging.getLogger(__name__)

ASSETS = Path(__file__).with_name("assets")
CARDS_ON_INDEX = 12
SOURCE_TEXT = {
    "synthetic": "synthetic ground-truth maps (generated stand-ins, not ContactDB)",
    "contactdb": "ContactDB ground-truth maps",
    "predicted": "no ground truth: metrics against the predicted contact cluster",
}
PREDICTED_NOTE = "metrics against the predicted contact cluster, no ground truth"
_e = html.escape


@dataclass
class Card:
    """One (object, seed): its episode folder (or None) and each method's result dict."""

    object: str
    seed: int
    folder: Path | None
    results: dict[str, dict] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.object.replace(':', '-')}_s{self.seed}"

    def methods(self) -> list[str]:
        return _order(self.results)


def _order(methods) -> list[str]:
    from contacthandover import methods as registry

    known = registry.names()
    methods = set(methods)
    return [m for m in known if m in methods] + sorted(methods - set(known))


def _paper_method() -> str:
    """The registry's method of the paper (highlighted in the tables)."""
    from contacthandover import methods as registry

    return (registry.names("paper") or ("ours",))[0]


def _pct(x, digits: int = 1) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "–"
    return "–" if not np.isfinite(v) else f"{100 * v:.{digits}f}"


def _num(x, fmt: str = "{:.3f}") -> str:
    return "–" if x is None else fmt.format(x)


def _source_badge(
    source: str | None, scored_against: str | None = None, short: bool = False
) -> str:
    source = source or "unknown"
    parts = []
    for s in source.split("+"):
        cls = s if s in SOURCE_TEXT else "unknown"
        parts.append(
            f'<span class="badge {cls}" title="{_e(SOURCE_TEXT.get(s, s))}">{_e(s)}</span>'
        )
    scored = str(scored_against or "").split("+")
    if "predicted_cluster" in scored or source == "predicted":
        text = "vs predicted cluster" if short else PREDICTED_NOTE
        if len(scored) > 1:
            text = "objects without maps: " + text
        parts.append(
            f'<span class="badge predicted" title="{_e(PREDICTED_NOTE)}">{_e(text)}</span>'
        )
    return " ".join(parts)


def _success_badge(result: dict) -> str:
    if result.get("failure"):
        return '<span class="badge fail">failed</span>'
    if result.get("success") is None:
        return '<span class="badge unknown">not scored</span>'
    return (
        '<span class="badge ok">success</span>'
        if result["success"]
        else '<span class="badge partial">no success</span>'
    )


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable {path}: {exc}; rerun the episode to rewrite it") from exc


# ---------------------------------------------------------------------------------------
# Reading run folders


def _handover_cards(run_dir: Path) -> list[Card]:
    results: dict[str, dict] = {}
    for p in sorted(run_dir.glob("result_*.json")):
        r = _read_json(p)
        results[r.get("method", p.stem[len("result_") :])] = r
    single = run_dir / "result.json"
    if single.is_file():
        r = _read_json(single)
        results.setdefault(r.get("method", "ours"), r)
    if not results:
        raise InputError(
            f"{run_dir}: no result.json or result_<method>.json; the episode did not run"
        )
    first = next(iter(results.values()))
    return [Card(str(first["object"]), int(first["seed"]), run_dir, results)]


def _benchmark_cards(run_dir: Path, records: list[dict]) -> list[Card]:
    cards: dict[tuple[str, int], Card] = {}
    for r in records:
        key = (str(r["object"]), int(r["seed"]))
        if key not in cards:
            folder = run_dir / "episodes" / Card(*key, None).id
            cards[key] = Card(*key, folder if folder.is_dir() else None)
        cards[key].results[r["method"]] = r
    return [cards[k] for k in sorted(cards)]


# ---------------------------------------------------------------------------------------
# Files into report/


def _place(src: Path, dst: Path) -> bool:
    """Hard-link (else copy) ``src`` to ``dst`` unless an identical file is there."""
    if not src.is_file():
        return False
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.exists():
        a, b = src.stat(), dst.stat()
        if a.st_size == b.st_size and a.st_mtime <= b.st_mtime:
            return True
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
    return True


class _Images:
    def __init__(self, report_dir: Path):
        self.report_dir = report_dir

    def add(self, src: Path | None, card: Card, name: str | None = None) -> str | None:
        """Relative (to report/) path of ``src`` copied into ``img/<card>/``, or None."""
        if src is None:
            return None
        rel = Path("img") / card.id / (name or Path(src).name)
        return rel.as_posix() if _place(Path(src), self.report_dir / rel) else None


def grasp_picture(folder: Path, result: dict, path: Path, max_points: int = 2500) -> Path | None:
    """The executed grasp at the object's resting pose: the fused surface (grey), the largest
    predicted cluster (purple) and the gripper's palm and finger boxes (black edges). None
    when the folder lacks the arrays."""
    grasp = result.get("grasp") or {}
    k = grasp.get("executed_index")
    files = [folder / "contacts.npz", folder / f"grasps_{result['method']}.npz"]
    if k is None or not all(f.is_file() for f in files):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contacthandover.robot.gripper import pose_gripper_boxes, robot_gripper_geometry

    with np.load(files[0]) as c:
        pts = np.asarray(c["points_world"])
    with np.load(files[1]) as g:
        T = np.asarray(g["T_world_gripper"][k], float)
        width = float(g["widths_m"][k])
    cluster = np.zeros((0, 3))
    if (folder / "cluster.npz").is_file():
        with np.load(folder / "cluster.npz") as cl:
            cluster = np.asarray(cl["points_world"])
    rng = np.random.default_rng(0)
    if len(pts) > max_points:
        pts = pts[rng.choice(len(pts), max_points, replace=False)]
    boxes = pose_gripper_boxes(T[None], [width], robot_gripper_geometry(result.get("robot")))
    fig = plt.figure(figsize=(3.6, 3.4), dpi=90)
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*pts.T, c="#9aa0aa", alpha=0.35, s=2, depthshade=False)
    if len(cluster):
        ax.scatter(*cluster.T, c="#be28dc", s=9, depthshade=False, zorder=5)
    corners = np.array([[i, j, m] for i in (-1, 1) for j in (-1, 1) for m in (-1, 1)], float)
    edges = [
        (a, b) for a in range(8) for b in range(a + 1, 8) if np.sum(corners[a] != corners[b]) == 1
    ]
    allp = [pts]
    for Tb, half in boxes.world_boxes(0):
        c = apply(Tb, corners * half)
        allp.append(c)
        for a, b in edges:
            ax.plot(*np.stack([c[a], c[b]]).T, color="k", lw=1.2)
    allp = np.concatenate(allp)
    centre, half = allp.mean(axis=0), 0.5 * np.ptp(allp, axis=0).max() + 1e-3
    for setlim, i in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setlim(centre[i] - half, centre[i] + half)
    ax.view_init(elev=35, azim=-150)
    ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])
    ax.set_title(f"grasp #{k}: S {grasp.get('S', 0):.2f}  O {grasp.get('O', 0):.2f}", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------
# HTML pieces


def _page(title: str, body: str, root: str = "", scripts: list[str] | None = None) -> str:
    tags = "".join(f'<script src="{_e(s)}"></script>\n' for s in scripts or [])
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_e(title)}</title>"
        f'<link rel="stylesheet" href="{root}assets/report.css"></head>\n<body>\n{body}\n'
        f"{tags}<footer>ContactHandover report: built from the run folder's files; "
        "opens offline.</footer></body></html>\n"
    )


def _results_table(rows: list[dict], caption: str) -> str:
    """Table I: per metric the strict value (interval), the lenient value and the paper's;
    oracle methods below, apart, as ceilings."""
    from contacthandover.report.tables import is_ceiling, method_label

    def table(part: list[dict], paper: bool) -> str:
        head = "<tr><th>method</th>"
        for m in ("visibility", "reachability", "success"):
            head += f"<th>{m} % strict</th><th>lenient</th>" + ("<th>paper</th>" if paper else "")
        head += "<th>episodes</th><th>failures</th><th>contacts</th></tr>"
        body = []
        for r in part:
            label = method_label(r["method"])
            cells = [f"<td>{_e(label)}</td>"]
            for m in ("visibility", "reachability", "success"):
                lo, hi = r.get(f"{m}_lo"), r.get(f"{m}_hi")
                ci = f' <span class="ci">[{_pct(lo)}, {_pct(hi)}]</span>' if _pct(lo) != "–" else ""
                cells.append(f"<td>{_pct(r.get(m))}{ci}</td>")
                cells.append(f"<td>{_pct(r.get(f'lenient_{m}'))}</td>")
                if paper:
                    cells.append(f'<td class="paper">{_pct(r.get(f"paper_{m}"))}</td>')
            for k in ("episodes", "failures"):
                v = r.get(k)
                cells.append(f"<td>{int(v) if isinstance(v, (int, float)) and v == v else ''}</td>")
            badge = _source_badge(r.get("contact_source"), r.get("scored_against"), short=True)
            cells.append(f'<td class="text">{badge}</td>')
            cls = ' class="ours"' if r["method"] == _paper_method() else ""
            body.append(f"<tr{cls}>{''.join(cells)}</tr>")
        return f'<table class="results">{head}{"".join(body)}</table>'

    main = [r for r in rows if not is_ceiling(r["method"])]
    ceilings = [r for r in rows if is_ceiling(r["method"])]
    html = table(main, paper=True)
    note = (
        " Strict: the metric as defined (self-occlusion hides a contact; d2 from the "
        "gripper's nearest point); lenient: the same states with visibility from the object's "
        "silhouette and d2 from the gripper origin (see contacthandover/metrics)."
    )
    html += f'<p class="note">{caption}{note}</p>'
    if ceilings:
        html += (
            '<h3>Ceilings</h3><p class="note">Oracle methods read the ground-truth maps: not '
            "methods a robot could run, but how far ours' own machinery goes with perfect "
            "input at one stage.</p>" + table(ceilings, paper=False)
        )
    return html


def _timings_table(stages: list[tuple[str, float, int]]) -> str:
    rows = "".join(
        f"<tr><td>{_e(s)}</td><td>{med:.2f}</td><td>{n}</td></tr>" for s, med, n in stages
    )
    return (
        '<details><summary>per-stage timing medians</summary><table class="results">'
        f"<tr><th>stage</th><th>median (s)</th><th>count</th></tr>{rows}</table></details>"
    )


def _attempts_text(attempts: list[dict]) -> str:
    counts = Counter(a.get("outcome", "?") for a in attempts)
    return f"{len(attempts)} ({', '.join(f'{n} {k}' for k, n in counts.most_common())})"


def _facts(result: dict) -> str:
    g = result.get("grasp") or {}
    h = result.get("handover") or {}
    items = []
    if g:
        items.append(("grasp", f"#{g.get('executed_index')} ({g.get('ranking', '?')} ranking)"))
        items.append(
            (
                "S / O / C",
                f"{_num(g.get('S'), '{:.2f}')} / {_num(g.get('O'), '{:.2f}')} / "
                f"{_num(g.get('C'), '{:.2f}')}",
            )
        )
        items.append(("attempts", _attempts_text(g.get("attempts") or [])))
    if h.get("position_world") is not None:
        p = h["position_world"]
        items.append(("handover point", f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m, world"))
        if h.get("shoulder_deg") is not None:
            items.append(
                (
                    "arm",
                    f"shoulder {h['shoulder_deg']:.0f}°, elbow {h.get('elbow_deg', 0):.0f}°, "
                    f"f_total {_num(h.get('f_total'), '{:.2f}')} (α {h.get('alpha')})",
                )
            )
    if h.get("orientation_candidates") is not None:
        o = h.get("orientation") or {}
        items.append(
            (
                "orientation",
                f"{o.get('method', '')}: {h.get('orientation_reachable')} reachable "
                f"tested of {h['orientation_candidates']} candidates",
            )
        )
    if result.get("scored_against"):
        items.append(("scored against", str(result["scored_against"])))
    gt = result.get("ground_truth_maps")
    if isinstance(gt, dict):
        items.append(("ground truth", f"{gt.get('text', gt.get('source'))} ({gt.get('maps')})"))
        for prov in gt.get("provenance") or []:
            reg = " (ICP-registered)" if prov.get("T_mesh_file") is not None else ""
            items.append(
                (
                    "map file",
                    f"{Path(str(prov.get('file'))).name}, sha256 {str(prov.get('sha256'))[:12]}, "
                    f"participant {prov.get('participant')}{reg}",
                )
            )
    total = (result.get("timings_s") or {}).get("total")
    if total is not None:
        items.append(("time", f"{total:.1f} s (method)"))
    return (
        '<dl class="facts">'
        + "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items)
        + "</dl>"
    )


def _figure(src: str | None, caption: str, cls: str = "") -> str:
    if src is None:
        return ""
    c = f' class="{cls}"' if cls else ""
    return (
        f'<figure{c}><img loading="lazy" src="{_e(src)}" alt="{_e(caption)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _method_block(card: Card, method: str, images: _Images, root: str, grasp_pics: bool) -> str:
    r = card.results[method]
    folder = card.folder
    pics = {}
    if folder is not None:
        for name in ("third_person", "eye_view", "eye_contacts"):
            pics[name] = images.add(folder / f"{method}_{name}.png", card)
        k = (r.get("grasp") or {}).get("executed_index")
        if grasp_pics and k is not None:
            # the methods of an (object, seed) share the candidates: one picture per grasp
            out = images.report_dir / "img" / card.id / f"grasp_{int(k)}.png"
            npz = folder / f"grasps_{method}.npz"
            fresh = out.is_file() and npz.is_file() and out.stat().st_mtime >= npz.stat().st_mtime
            try:
                if fresh or grasp_picture(folder, r, out) is not None:
                    pics["grasp"] = (Path("img") / card.id / out.name).as_posix()
            except Exception as exc:  # noqa: BLE001 - a picture must not stop the report
                log.warning("grasp picture of %s %s not drawn: %s", card.id, method, exc)
    rel = {k: (root + v if v else None) for k, v in pics.items()}
    drawn = (
        "ground-truth majority map"
        if r.get("contact_source") != "predicted"
        else ("predicted contact cluster")
    )
    metrics = "".join(
        f'<div class="metric"><div class="v">{_pct(r.get(m), 0)}'
        f'{"%" if _pct(r.get(m)) != "–" else ""}</div><div class="k">{m}</div></div>'
        for m in ("visibility", "reachability")
    )
    success = "yes" if r.get("success") else ("–" if r.get("success") is None else "no")
    metrics += (
        f'<div class="metric"><div class="v">{success}</div><div class="k">success</div></div>'
    )
    failure = f'<p class="failure">failed: {_e(str(r["failure"]))}</p>' if r.get("failure") else ""
    legend = (
        f'<div class="legend">contacts ({drawn}): <span><span class="dot visible"></span>visible'
        '</span><span><span class="dot hidden"></span>hidden</span><span><span class="dot '
        'gripper"></span>inside the gripper</span></div>'
    )
    figures = (
        _figure(rel.get("third_person"), "third person")
        + _figure(rel.get("eye_view"), "receiver's eye view")
        + _figure(rel.get("eye_contacts"), "contacts from the receiver's eyes")
        + _figure(rel.get("grasp"), "executed grasp at rest (purple: predicted cluster)")
    )
    cls = "method failed" if r.get("failure") else "method"
    return (
        f'<div class="{cls}"><h4>{_e(method)} {_success_badge(r)}</h4>'
        f'<div class="metrics">{metrics}</div>{failure}'
        f'{legend if rel.get("eye_contacts") else ""}<div class="pics">{figures}</div>'
        f"{_facts(r)}</div>"
    )


def _card_html(card: Card, images: _Images, root: str = "", grasp_pics: bool = True) -> str:
    first = card.results[card.methods()[0]]
    source = first.get("contact_source")
    badges = " ".join(
        f'<span title="{_e(m)}">{_e(m)} {_success_badge(card.results[m])}</span>'
        for m in card.methods()
    )
    contacts = None
    if card.folder is not None:
        contacts = images.add(card.folder / "contacts.png", card)
    gt = "ground-truth contact frequency" if source != "predicted" else "no ground truth"
    contacts_html = _figure(
        root + contacts if contacts else None,
        f"the object's surface coloured by predicted contact probability, {gt}, the real "
        "ContactDB map where the object has one, and the largest predicted cluster (object at "
        "rest, two views)",
        "contacts-fig",
    )
    if card.folder is None:
        contacts_html = '<p class="note">no episode folder on file (pictures not kept)</p>'
    blocks = "".join(_method_block(card, m, images, root, grasp_pics) for m in card.methods())
    return (
        f'<article class="card" id="{_e(card.id)}"><div class="card-head">'
        f"<h3>{_e(card.object)} · seed {card.seed}</h3>"
        f"{_source_badge(source, first.get('scored_against'))}"
        f'<span class="spacer"></span>{badges}</div><div class="card-body">{contacts_html}'
        f'<div class="methods">{blocks}</div></div></article>'
    )


# ---------------------------------------------------------------------------------------
# 3D scenes


def _choose_3d(cards: list[Card], limit: int) -> list[tuple[Card, str]]:
    """Up to ``limit`` (card, method) with a handover state: successful `ours` first."""
    options = []
    for card in cards:
        if card.folder is None:
            continue
        for m in card.methods():
            r = card.results[m]
            if r.get("T_world_obj_at_handover") is None:
                continue
            rank = (m != _paper_method(), not r.get("success"), r.get("failure") is not None)
            options.append((rank, card, m))
    options.sort(key=lambda t: t[0])
    return [(c, m) for _, c, m in options[:limit]]


def _scene_views(chosen, report_dir: Path, contact_data: Path | None) -> tuple[str, list[str]]:
    from contacthandover.report.scene_export import LAYERS, export_glb

    views, scripts = [], []
    for card, method in chosen:
        sid = f"{card.id}_{method}"
        glb = report_dir / "scenes" / f"{sid}.glb"
        try:
            exported = export_glb(card.folder, method, glb, contact_data)
        except Exception as exc:  # noqa: BLE001 - one missing mesh must not stop the report
            log.warning("3D scene of %s %s not exported: %s", card.id, method, exc)
            continue
        data = base64.b64encode(exported.path.read_bytes()).decode("ascii")
        js = report_dir / "scenes" / f"{sid}.js"
        js.write_text(
            f'(window.CH_SCENES = window.CH_SCENES || {{}})[{json.dumps(sid)}] = "{data}";\n'
        )
        scripts.append(f"scenes/{sid}.js")
        r = card.results[method]
        views.append(
            f'<div class="panel"><h3>{_e(card.object)} · seed {card.seed} · {_e(method)} '
            f'{_success_badge(r)}</h3><p class="note">visibility {_pct(r.get("visibility"))} %, '
            f"reachability {_pct(r.get('reachability'))} %. Drag to orbit, shift-drag to pan, "
            f'wheel to zoom; <a href="scenes/{_e(sid)}.glb">GLB file</a> (Y-up, metres).</p>'
            f'<div class="ch-viewer" data-scene="{_e(sid)}"></div></div>'
        )
    if not views:
        return "", []
    legend = {k: v[1] for k, v in LAYERS.items()}
    legend_js = report_dir / "scenes" / "legend.js"
    legend_js.write_text(f"window.CH_LEGEND = {json.dumps(legend)};\n")
    html_ = (
        '<section><h2>The handover in 3D</h2><div class="views3d">' + "".join(views) + "</div>"
        '<p class="note">Contacts here are coloured by kind (orange: ground-truth majority map, '
        "purple: predicted cluster, blue: inside the gripper's closing volume); visibility from "
        "the eyes is in the pictures of the card.</p></section>"
    )
    return html_, ["scenes/legend.js", *scripts]


# ---------------------------------------------------------------------------------------
# Whole pages


def _handover_rows(card: Card) -> list[dict]:
    from contacthandover.report.tables import paper_values

    rows = []
    for m in card.methods():
        r = card.results[m]
        paper = paper_values(m)
        failed = r.get("failure") is not None
        lenient = (r.get("metric_readings") or {}).get("lenient")
        rows.append(
            {
                "method": m,
                **{k: (0.0 if failed else r.get(k)) for k in ("visibility", "reachability")},
                "success": float(bool(r.get("success"))) if r.get("success") is not None else None,
                **{
                    f"lenient_{k}": (0.0 if failed else (lenient.get(k) if lenient else None))
                    for k in ("visibility", "reachability", "success")
                },
                "paper_visibility": paper[0],
                "paper_reachability": paper[1],
                "paper_success": paper[2],
                "episodes": 1,
                "failures": int(failed),
                "contact_source": r.get("contact_source"),
                "scored_against": r.get("scored_against"),
            }
        )
    return rows


def _benchmark_rows(run_dir: Path, records: list[dict]) -> list[dict]:
    from contacthandover.report import tables as report

    table = run_dir / "table.csv"
    store = run_dir / "episodes.jsonl"
    if not table.is_file() or table.stat().st_mtime < store.stat().st_mtime:
        report.write_report(run_dir)
    with open(table, newline="") as f:
        rows = list(csv.DictReader(f))
    scored = defaultdict(set)
    for r in records:
        scored[r["method"]].add(str(r.get("scored_against")))
    for row in rows:
        for k, v in list(row.items()):
            if k not in ("method", "category", "contact_source", "scored_against"):
                try:
                    row[k] = float(v) if v != "" else float("nan")
                except (TypeError, ValueError):
                    pass
        if not row.get("scored_against"):  # a table.csv from before that column
            row["scored_against"] = "+".join(sorted(scored.get(row["method"], ())))
    return rows


@dataclass
class _Run:
    """A run folder as the page reads it: ``kind`` ("benchmark" or "handover"), its episode
    records, cards, results-table rows and per-stage timings."""

    kind: str
    records: list[dict]
    cards: list[Card]
    rows: list[dict]
    stages: list[tuple[str, float, int]]

    @property
    def is_benchmark(self) -> bool:
        return self.kind == "benchmark"


def _read_run(run_dir: Path) -> _Run:
    """A benchmark folder (``episodes.jsonl``; its tables redrawn when stale) or a handover
    folder (``scene.json``, ``result*.json``); `InputError` for neither."""
    from contacthandover.benchmark.episodes import FILENAME, read_episodes
    from contacthandover.report import tables as report

    if (run_dir / FILENAME).is_file():
        records = read_episodes(run_dir / FILENAME)
        if not records:
            raise InputError(f"{run_dir / FILENAME} holds no episodes yet; let the benchmark run")
        cards = _benchmark_cards(run_dir, records)
        rows = _benchmark_rows(run_dir, records)
        return _Run("benchmark", records, cards, rows, report.stage_timings(records))
    if (run_dir / "scene.json").is_file() or any(run_dir.glob("result*.json")):
        cards = _handover_cards(run_dir)
        rows = _handover_rows(cards[0])
        records = list(cards[0].results.values())
        stages = [(k, v, 1) for k, v in (records[0].get("timings_s") or {}).items()]
        return _Run("handover", records, cards, rows, stages)
    raise InputError(
        f"{run_dir} is neither a handover folder (scene.json, result.json) nor a benchmark "
        "folder (episodes.jsonl); run `contacthandover handover --out DIR` or "
        "`contacthandover benchmark --out DIR` first"
    )


def _run_status(run_dir: Path) -> str:
    """`` · status … · wall … min · git …`` from the last run in ``run.json``; "" without
    one (or an unreadable one)."""
    run_json = run_dir / "run.json"
    if not run_json.is_file():
        return ""
    try:
        last = (json.loads(run_json.read_text()).get("runs") or [{}])[-1]
        rev = (last.get("git") or {}).get("commit")
        text = f" · status {last.get('status')}"
        if last.get("wall_s") is not None:
            text += f" · wall {last['wall_s'] / 60:.1f} min"
        if rev:
            text += f" · git {str(rev)[:10]}"
    except (OSError, json.JSONDecodeError, AttributeError):
        return ""
    return text


def _header(run_dir: Path, run: _Run) -> tuple[str, str]:
    """(page title, ``<header>``): the folder, episodes, objects, seeds, methods, failures,
    ground truth and the run's status."""
    from contacthandover.report.tables import ground_truth_text

    cards, records = run.cards, run.records
    n_obj = len({c.object for c in cards})
    n_seed = len({c.seed for c in cards})
    methods = _order({m for c in cards for m in c.results})
    n_fail = sum(r.get("failure") is not None for r in records)
    if run.is_benchmark:
        title = f"ContactHandover benchmark: {run_dir.name}"
    else:
        title = f"ContactHandover handover: {cards[0].object}, seed {cards[0].seed}"
    gt_text = ground_truth_text(records)
    sub = (
        f"{run_dir.resolve()} · {len(records)} episodes · {n_obj} object{'s' * (n_obj != 1)}"
        f" · {n_seed} seed{'s' * (n_seed != 1)} · methods {', '.join(methods)} · {n_fail} failed"
        f" · ground truth: {gt_text}"
    ) + _run_status(run_dir)
    return (
        title,
        f'<header class="top"><h1>{_e(title)}</h1><div class="sub">{_e(sub)}</div></header>',
    )


def _no_ground_truth_warning(records: list[dict]) -> str:
    """The warning naming the objects scored against the predicted cluster ("" for none)."""
    predicted = sorted(
        {
            str(r["object"])
            for r in records
            if r.get("scored_against") == "predicted_cluster"
            or r.get("contact_source") == "predicted"
        }
    )
    if not predicted:
        return ""
    return (
        f'<div class="warning"><b>No ground truth for {_e(", ".join(predicted))}:</b> '
        f"their visibility, reachability and success are {PREDICTED_NOTE} (the contacts "
        "the model predicted, carried to the handover pose), not against human contact "
        "maps.</div>"
    )


def _benchmark_plots(run_dir: Path, report_dir: Path) -> str:
    """The benchmark's plots (those on file) copied into ``img/``, as figures."""
    figs = []
    for name, cap in (
        ("methods.png", "methods side by side (diamonds: the paper)"),
        ("success_heatmap.png", "success per object and method"),
        ("attribution.png", "where the handovers are lost: share of episodes per stage"),
    ):
        rel = Path("img") / name
        if _place(run_dir / name, report_dir / rel):
            figs.append(_figure(rel.as_posix(), cap))
    return f'<div class="plots">{"".join(figs)}</div>'


def _results_section(run_dir: Path, report_dir: Path, run: _Run) -> str:
    """Results: the table beside the paper's Table I, and for a benchmark ours' attribution
    line, the comparison with the paper and the plots; the timing medians."""
    from contacthandover.report.tables import comparison_lines

    caption = (
        "Percent: this run's mean (95 % interval across seeds in brackets) beside the paper's "
        "Table I (27 ContactDB objects; ground-truth maps). Failed episodes count 0."
        if run.is_benchmark
        else "Percent: this single episode's values beside the paper's Table I means (27 "
        "objects x seeds), for orientation only."
    )
    table_html = _results_table(run.rows, caption)
    plots = ""
    if run.is_benchmark:
        if (run_dir / "attribution.md").is_file():
            from contacthandover.metrics.attribution import summary_line

            table_html += f'<p class="note">{_e(summary_line(run.records, "ours"))}</p>'
        table_html += "".join(
            f'<p class="note">{_e(line)}</p>' for line in comparison_lines(run.rows)
        )
        plots = _benchmark_plots(run_dir, report_dir)
    timings = _timings_table(run.stages)
    return (
        f'<section><h2>Results</h2><div class="panel">{table_html}{timings}</div>'
        f"{f'<div class=panel style=margin-top:14px>{plots}</div>' if plots else ''}</section>"
    )


def _episodes_section(
    cards: list[Card], report_dir: Path, images: _Images, grasp_pictures: bool
) -> str:
    """The cards on the index, or (more than `CARDS_ON_INDEX`) links to one page per object."""
    if len(cards) > CARDS_ON_INDEX:
        return _object_pages(cards, report_dir, images, grasp_pictures)
    cards_html = [_card_html(c, images, "", grasp_pictures) for c in cards]
    return "\n".join(["<section><h2>Episodes</h2>", *cards_html, "</section>"])


def build_report(
    run_dir: Path,
    max_3d: int | None = None,
    grasp_pictures: bool = True,
    contact_data: Path | None = None,
) -> Path:
    """Write ``run_dir/report/index.html`` for a handover or benchmark folder; returns its path.

    ``max_3d``: how many handovers get a 3D view (default: every method of a handover folder,
    one episode of a benchmark); ``grasp_pictures``: draw the executed grasp of each episode;
    ``contact_data``: the ContactDB folder the run used (for the 3D view's ground truth)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(f"{run_dir} is not a folder; pass a handover or benchmark --out folder")
    if max_3d is not None and max_3d < 0:
        raise InputError(f"max_3d must be >= 0 (0: no 3D view); got {max_3d}")
    report_dir = run_dir / "report"
    images = _Images(report_dir)
    run = _read_run(run_dir)
    (report_dir / "assets").mkdir(parents=True, exist_ok=True)
    for name in ("report.css", "viewer.js"):
        shutil.copy2(ASSETS / name, report_dir / "assets" / name)
    title, header = _header(run_dir, run)
    body = [header + "<main>"]
    warning = _no_ground_truth_warning(run.records)
    if warning:
        body.append(warning)
    body.append(_results_section(run_dir, report_dir, run))
    limit = max_3d if max_3d is not None else (5 if not run.is_benchmark else 1)
    views_html, scripts = _scene_views(_choose_3d(run.cards, limit), report_dir, contact_data)
    body.append(views_html)
    body.append(_episodes_section(run.cards, report_dir, images, grasp_pictures))
    body.append("</main>")
    if scripts:
        scripts.append("assets/viewer.js")
    index = report_dir / "index.html"
    index.write_text(_page(title, "\n".join(body), "", scripts))
    log.info("report: %s", index)
    return index


def _object_pages(cards: list[Card], report_dir: Path, images: _Images, grasp_pics: bool) -> str:
    """One page per object (its seeds' cards); returns the index's list of links."""
    by_object: dict[str, list[Card]] = defaultdict(list)
    for c in cards:
        by_object[c.object].append(c)
    links = []
    for obj, obj_cards in sorted(by_object.items()):
        name = f"objects/{obj.replace(':', '-')}.html"
        body = (
            f'<header class="top"><h1>{_e(obj)}</h1><div class="sub">{len(obj_cards)} seeds'
            f'</div></header><main><nav class="crumbs"><a href="../index.html">← summary</a>'
            "</nav>" + "".join(_card_html(c, images, "../", grasp_pics) for c in obj_cards)
        )
        (report_dir / "objects").mkdir(exist_ok=True)
        (report_dir / name).write_text(_page(obj, body + "</main>", "../"))
        rates = []
        for m in _order({m for c in obj_cards for m in c.results}):
            rs = [c.results[m] for c in obj_cards if m in c.results]
            rates.append(f"{m} {100 * np.mean([bool(r.get('success')) for r in rs]):.0f}")
        links.append(
            f'<a href="{_e(name)}"><div class="name">{_e(obj)}</div><div class="rates">success %: '
            f"{_e(', '.join(rates))}</div></a>"
        )
    return (
        '<section><h2>Episodes by object</h2><p class="note">One page per object with a card '
        'per seed (methods side by side).</p><div class="objects">'
        + "".join(links)
        + "</div></section>"
    )
