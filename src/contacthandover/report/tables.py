"""Tables and plots of a benchmark folder, drawn from ``episodes.jsonl`` only.

Per method: the mean visibility, reachability and success over all its episodes (objects x
seeds; a failed episode counts as 0), and a 95 % interval across seeds: the t-interval
``mean +- t(0.975, n-1) * sd(seed means) / sqrt(n)`` over the n per-seed means (each the
mean over that seed's objects), clipped to [0, 1]; with one seed there is no interval
(blank). Files written into the folder: ``table.md``, ``table.csv``, ``per_object.csv``,
``methods.png`` (methods side by side, error bars, the paper's figures as markers),
``success_heatmap.png`` (object x method success rate), ``attribution.csv`` /
``attribution.md`` / ``attribution.png`` (where each method's episodes were lost, per
reading), ``agreement.md`` / ``agreement.csv`` (strict, lenient and take against each
other, when the episodes have the take reading). Every table shows the strict and the
lenient reading; oracle methods are set apart as ceilings.
"""

from __future__ import annotations

import csv
import logging
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from contacthandover import methods as registry
from contacthandover.benchmark.episodes import FILENAME, read_episodes
from contacthandover.errors import InputError
from contacthandover.report.agreement import write_agreement
from contacthandover.report.attribution import write_attribution

log = logging.getLogger(__name__)

METRICS = ("visibility", "reachability", "success")
# the take reading (a receiver hand takes the object, `metrics.take`): its own three numbers
TAKE_METRICS = ("graspable", "held", "success")
METHODS = registry.names()  # the registry's order
TABLE_COLUMNS = [
    "method",
    "category",
    "visibility",
    "visibility_lo",
    "visibility_hi",
    "reachability",
    "reachability_lo",
    "reachability_hi",
    "success",
    "success_lo",
    "success_hi",
    "episodes",
    "failures",
    "seeds",
    "objects",
    "contact_source",
    "paper_visibility",
    "paper_reachability",
    "paper_success",
    "scored_against",
    *(
        f"lenient_{m}{x}"
        for m in ("visibility", "reachability", "success")
        for x in ("", "_lo", "_hi")
    ),
    *(f"take_{m}{x}" for m in TAKE_METRICS for x in ("", "_lo", "_hi")),
]
# what a row's metrics are computed against when an object has no ground-truth maps (YCB)
PREDICTED_LABEL = "metrics against the predicted contact cluster, no ground truth"


def _method_order(methods: set[str]) -> list[str]:
    known = registry.names()
    return [m for m in known if m in methods] + sorted(methods - set(known))


def method_category(method: str) -> str:
    """The registry's category of a method ("unregistered" for a name it does not know,
    e.g. a custom episode module's)."""
    return registry.category_of(method) or "unregistered"


def method_label(method: str) -> str:
    """The method's name as tables show it: oracles are marked as ceilings."""
    return f"{method} (oracle: ceiling)" if method_category(method) == "oracle" else method


def methods_legend(names: Sequence[str]) -> str:
    """One line per method shown: name, category and the registry's description."""
    items = []
    for m in names:
        entry = registry.REGISTRY.get(m)
        text = f"{entry.description}" if entry is not None else "not in the methods registry"
        items.append(f"{m} [{method_category(m)}]: {text}")
    note = (
        " Oracles read the ground truth: they are ceilings, not runnable methods."
        if any(method_category(m) == "oracle" for m in names)
        else ""
    )
    return "Methods: " + "; ".join(items) + "." + note


def paper_values(method: str) -> tuple[float, float, float]:
    """The paper's Table I figures of ``method`` (visibility, reachability, success; fractions,
    from the registry's `PaperRow`); NaNs for a method the paper does not report."""
    row = registry.paper_of(method)
    if row is None:
        return (float("nan"),) * 3
    return tuple(float(getattr(row, m)) for m in METRICS)


def _value(record: dict, metric: str, reading: str = "strict") -> float:
    """An episode's ``metric`` under ``reading``: the top-level value for strict, the
    ``metric_readings`` entry for lenient; 0 for a failed episode (NaN for a delivered one
    recorded before the readings existed, so such a mean is blank rather than wrong)."""
    if record.get("failure") is not None:
        return 0.0
    if reading == "strict":
        v = record.get(metric)
    else:
        v = ((record.get("metric_readings") or {}).get(reading) or {}).get(metric)
        if v is None:
            return float("nan")
    return 0.0 if v is None else float(v)


def is_ceiling(method: str) -> bool:
    """Whether ``method`` is an oracle (category "oracle": a ceiling that reads the ground
    truth, not a runnable method)."""
    return method_category(method) == "oracle"


def t_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """Two-sided t-interval of the mean of ``values`` (NaNs if fewer than two)."""
    from scipy import stats

    x = np.asarray(values, float)
    if len(x) < 2:
        return (float("nan"), float("nan"))
    half = stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))
    return (float(x.mean() - half), float(x.mean() + half))


def method_rows(records: list[dict]) -> list[dict]:
    """One row per method (columns `TABLE_COLUMNS`); fractions in [0, 1]."""
    by_method: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        by_method[r["method"]].append(r)
    rows = []
    for method in _method_order(set(by_method)):
        recs = by_method[method]
        row: dict = {"method": method, "category": method_category(method), "episodes": len(recs)}
        row["failures"] = sum(r.get("failure") is not None for r in recs)
        row["safe"] = safe_share(recs)
        seeds = sorted({int(r["seed"]) for r in recs})
        row["seeds"] = len(seeds)
        row["objects"] = len({r["object"] for r in recs})
        for reading, prefix, metrics in (
            ("strict", "", METRICS),
            ("lenient", "lenient_", METRICS),
            ("take", "take_", TAKE_METRICS),
        ):
            for metric in metrics:
                values = np.array([_value(r, metric, reading) for r in recs])
                mean = float(values.mean())
                seed_means = [
                    np.mean([_value(r, metric, reading) for r in recs if int(r["seed"]) == s])
                    for s in seeds
                ]
                lo, hi = t_interval(seed_means)
                centre_shift = mean - float(np.mean(seed_means))  # 0 when every seed is complete
                key = f"{prefix}{metric}"
                row[key] = mean
                row[f"{key}_lo"] = float(np.clip(lo + centre_shift, 0, 1)) if seeds else np.nan
                row[f"{key}_hi"] = float(np.clip(hi + centre_shift, 0, 1)) if seeds else np.nan
        row["ceiling"] = is_ceiling(method)
        sources = sorted(
            {str(r.get("contact_source")) for r in recs if r.get("contact_source") is not None}
        )
        row["contact_source"] = "+".join(sources) if sources else "unknown"
        scored = sorted({str(r["scored_against"]) for r in recs if r.get("scored_against")})
        row["scored_against"] = "+".join(scored) if scored else "unknown"
        for metric, value in zip(METRICS, paper_values(method), strict=True):
            row[f"paper_{metric}"] = value
        rows.append(row)
    return rows


def safe_share(records: list[dict]) -> float:
    """Share of the episodes whose motion was safe (``safety.safe``: no contact with the
    receiver); episodes without a safety record (stopped before moving) count as safe: no
    motion, no contact. NaN for no episodes."""
    if not records:
        return float("nan")
    return float(np.mean([bool((r.get("safety") or {"safe": True}).get("safe")) for r in records]))


def per_object_rows(records: list[dict]) -> list[dict]:
    """One row per (object, method): means over seeds, episodes, failures."""
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in records:
        groups[(r["object"], r["method"])].append(r)
    rows = []
    methods = _method_order({m for _, m in groups})
    for obj in sorted({o for o, _ in groups}):
        for method in methods:
            recs = groups.get((obj, method))
            if not recs:
                continue
            row = {"object": obj, "method": method}
            for metric in METRICS:
                row[metric] = float(np.mean([_value(r, metric) for r in recs]))
            row["episodes"] = len(recs)
            row["failures"] = sum(r.get("failure") is not None for r in recs)
            reasons = Counter(r["failure"] for r in recs if r.get("failure") is not None)
            row["failure_reasons"] = "; ".join(f"{k} (x{v})" for k, v in reasons.most_common())
            rows.append(row)
    return rows


def stage_timings(records: list[dict]) -> list[tuple[str, float, int]]:
    """(stage, median seconds, episodes reporting it) over the episodes' ``timings_s`` and
    the benchmark's own ``bench.prepare_s`` (shared by an (object, seed)'s methods, so
    counted once per pair) and ``bench.run_s``."""
    values: dict[str, list[float]] = defaultdict(list)
    prepare_seen: set[tuple[str, int]] = set()
    for r in records:
        for stage, secs in (r.get("timings_s") or {}).items():
            if isinstance(secs, (int, float)) and not isinstance(secs, bool):
                values[stage].append(float(secs))
        bench = r.get("bench") or {}
        pair = (r["object"], int(r["seed"]))
        if "prepare_s" in bench and pair not in prepare_seen:
            prepare_seen.add(pair)
            values["benchmark: prepare (per object+seed)"].append(float(bench["prepare_s"]))
        if "run_s" in bench:
            values["benchmark: run_method (per episode)"].append(float(bench["run_s"]))
    return [(k, float(np.median(v)), len(v)) for k, v in values.items()]


def failure_counts(records: list[dict]) -> list[tuple[str, int]]:
    return Counter(r["failure"] for r in records if r.get("failure") is not None).most_common()


def _pct(x: float) -> str:
    return "" if x is None or not np.isfinite(x) else f"{100 * x:.1f}"


def _cell(row: dict, metric: str, prefix: str = "") -> str:
    key = f"{prefix}{metric}"
    lo, hi = row[f"{key}_lo"], row[f"{key}_hi"]
    ci = f" [{_pct(lo)}, {_pct(hi)}]" if np.isfinite(lo) else ""
    return f"{_pct(row[key])}{ci}"


def _ordering(values: dict[str, float]) -> str:
    """``"a > b = c"``: keys by decreasing value, ties (within 0.05 pp) joined by "="."""
    order = sorted(values, key=lambda k: -values[k])
    text = order[0]
    for prev, k in zip(order, order[1:], strict=False):
        text += (" = " if abs(values[prev] - values[k]) < 5e-4 else " > ") + k
    return text


def comparison_lines(rows: list[dict]) -> list[str]:
    """Markdown lines comparing with the paper: the methods ordered by success here and
    there, and each method's success gap to ``ours`` (percentage points) here and there."""
    by = {r["method"]: r for r in rows}
    shared = [m for m in registry.names() if registry.paper_of(m) is not None and m in by]
    if len(shared) < 2:
        return []
    paper_success = {m: registry.paper_of(m).success for m in shared}
    here = _ordering({m: by[m]["success"] for m in shared})
    paper = _ordering(paper_success)
    same = " (same)" if here == paper else ""
    out = [f"Ordering by success: this run {here}; paper {paper}{same}."]
    if "ours" in by:
        gaps = []
        for m in shared:
            if m == "ours":
                continue
            g_here = 100 * (by[m]["success"] - by["ours"]["success"])
            g_paper = 100 * (paper_success[m] - paper_success["ours"])
            gaps.append(f"{m} {g_here:+.1f} (paper {g_paper:+.1f})")
        out.append("Success gap to ours, percentage points: " + "; ".join(gaps) + ".")
    return out


def _predicted(row: dict) -> bool:
    return "predicted_cluster" in str(row.get("scored_against", "")).split("+")


def _predicted_note(row: dict) -> str:
    """The label of a row scored (wholly or partly) against the predicted cluster."""
    if not _predicted(row):
        return ""
    if row.get("scored_against") == "predicted_cluster":
        return f" ({PREDICTED_LABEL})"
    return " (objects without maps: metrics against the predicted contact cluster)"


def ground_truth_text(records: list[dict]) -> str:
    """What the episodes were scored against, in words ("real ContactDB maps, one per
    object", "synthetic maps (...)"); `InputError` when real and synthetic maps are mixed in
    one run (a row would mix sources: use one run folder per source)."""
    from contacthandover.contacts.maps import describe_maps

    sources = sorted({str(r.get("contact_source")) for r in records} - {"predicted", "None"})
    if len(sources) > 1:
        raise InputError(
            f"the episodes mix ground-truth sources ({', '.join(sources)}); a table row must "
            "not mix them: use one run folder per --contact-data"
        )
    if not sources:
        return "no ground-truth maps (metrics against the predicted contact cluster)"
    counts = {
        int(r["ground_truth_maps"]["maps"])
        for r in records
        if isinstance(r.get("ground_truth_maps"), dict)
    }
    return describe_maps(sources[0], counts)  # counts empty: episodes from before the field


def _table_lines(rows: list[dict], paper: bool) -> list[str]:
    """Markdown lines of a Table I: per metric the strict value [interval], the lenient
    value and (``paper``) the paper's figure."""
    head = "| method |"
    rule = "|---|"
    for metric in METRICS:
        head += f" {metric} strict | lenient |" + (" paper |" if paper else "")
        rule += "---|---|" + ("---|" if paper else "")
    take = any(np.isfinite(r.get("take_success", float("nan"))) for r in rows)
    if take:
        head += " take success [interval] | graspable | held |"
        rule += "---|---|---|"
    head += " safe % | episodes | failures | contact source |"
    rule += "---|---|---|---|"
    lines = [head, rule]
    for row in rows:
        cells = f"| {method_label(row['method'])} |"
        for metric in METRICS:
            cells += f" {_cell(row, metric)} | {_pct(row[f'lenient_{metric}'])} |"
            if paper:
                cells += f" {_pct(row[f'paper_{metric}'])} |"
        if take:
            cells += f" {_cell(row, 'success', 'take_')} | {_pct(row['take_graspable'])} |"
            cells += f" {_pct(row['take_held'])} |"
        cells += f" {_pct(row.get('safe', float('nan')))} | {row['episodes']} | {row['failures']}"
        cells += f" | {row['contact_source']}"
        cells += f"{_predicted_note(row)} |"
        lines.append(cells)
    return lines


def markdown(rows: list[dict], records: list[dict], title: str) -> str:
    """The ``table.md`` text."""
    sources = sorted({r["contact_source"] for r in rows})
    n_obj = len({r["object"] for r in records})
    n_seed = len({int(r["seed"]) for r in records})
    lines = [
        f"# {title}",
        "",
        f"{len(records)} episodes: {n_obj} objects x {n_seed} seeds x {len(rows)} methods; "
        f"{sum(r['failures'] for r in rows)} failed (scored 0). Contact source of the "
        f"evaluated participant maps: **{', '.join(sources)}**; ground truth: "
        f"**{ground_truth_text(records)}**.",
        "",
        *(
            [
                f"**Rows marked 'predicted': {PREDICTED_LABEL}** (the objects have no human "
                "contact maps; the predicted cluster is carried to the handover pose).",
                "",
            ]
            if any(_predicted(row) for row in rows)
            else []
        ),
        "Percent; this run's value with its 95 % interval across seeds in brackets under the "
        "**strict** reading (the headline; `contacthandover.metrics`), the "
        "**lenient** reading of the same delivered states (visibility without the "
        "self-occlusion test, reachability from the gripper origin), then the paper's "
        "Table I figure (27 objects).",
        "",
        *_table_lines([r for r in rows if not r.get("ceiling")], paper=True),
    ]
    ceilings = [r for r in rows if r.get("ceiling")]
    if ceilings:
        lines += [
            "",
            "**Ceilings** (oracle methods: they read the ground-truth maps, so they are not "
            "methods a robot could run; each shows how far ours' own machinery goes with "
            "perfect input at one stage):",
            "",
            *_table_lines(ceilings, paper=False),
        ]
    lines += ["", *comparison_lines(rows)]
    lines += ["", methods_legend([row["method"] for row in rows]), ""]
    lines += [
        "Means are over all episodes of a method (objects x seeds, failed episodes count 0); "
        "intervals are t-intervals over the per-seed means (n = seeds, clipped to [0, 100]); "
        "blank with one seed.",
        "",
        "## Per-stage timing medians",
        "",
        "| stage | median (s) | count |",
        "|---|---|---|",
    ]
    for stage, med, n in stage_timings(records):
        lines.append(f"| {stage} | {med:.3f} | {n} |")
    fails = failure_counts(records)
    if fails:
        lines += ["", "## Failures", "", "| reason | episodes |", "|---|---|"]
        lines += [f"| {reason.replace('|', '/')} | {n} |" for reason, n in fails]
    return "\n".join(lines) + "\n"


def _write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow(
                {
                    k: ("" if isinstance(v, float) and not np.isfinite(v) else v)
                    for k, v in row.items()
                }
            )


def plot_methods(rows: list[dict], path: Path, title: str) -> None:
    """Grouped bars: one group per metric, one bar per method, 95 % interval whiskers,
    the paper's figures as black diamonds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=120)
    n = len(rows)
    width = 0.8 / max(n, 1)
    colors = plt.cm.tab10(np.arange(n) % 10)
    for i, row in enumerate(rows):
        x = np.arange(len(METRICS)) + (i - (n - 1) / 2) * width
        mean = np.array([row[m] for m in METRICS]) * 100
        lo = np.array([row[f"{m}_lo"] for m in METRICS]) * 100
        hi = np.array([row[f"{m}_hi"] for m in METRICS]) * 100
        err = np.vstack([np.nan_to_num(mean - lo), np.nan_to_num(hi - mean)])
        ax.bar(
            x,
            mean,
            width * 0.92,
            color=colors[i],
            label=row["method"],
            yerr=err,
            capsize=2,
            error_kw={"lw": 0.8},
        )
        paper = np.array([row[f"paper_{m}"] for m in METRICS]) * 100
        ax.plot(x, paper, "kD", ms=4, mfc="none", label="paper" if i == 0 else None)
    ax.set_xticks(np.arange(len(METRICS)), [m.capitalize() for m in METRICS])
    ax.set_ylabel("% (mean over objects and seeds)")
    ax.set_ylim(0, 105)
    ax.set_title(title, fontsize=10)
    ax.legend(ncol=min(n + 1, 6), fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.08))
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_success_heatmap(per_object: list[dict], path: Path, title: str) -> None:
    """Object x method success rate (over seeds), annotated in percent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objects = sorted({r["object"] for r in per_object})
    methods = _method_order({r["method"] for r in per_object})
    grid = np.full((len(objects), len(methods)), np.nan)
    for r in per_object:
        grid[objects.index(r["object"]), methods.index(r["method"])] = r["success"]
    fig, ax = plt.subplots(figsize=(1.2 * len(methods) + 2.5, 0.3 * len(objects) + 1.5), dpi=120)
    im = ax.imshow(grid * 100, cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
    ax.set_xticks(np.arange(len(methods)), methods)
    ax.set_yticks(np.arange(len(objects)), objects, fontsize=8)
    for i in range(len(objects)):
        for j in range(len(methods)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{100 * grid[i, j]:.0f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="success % over seeds")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_attribution(records: list[dict], path: Path, title: str) -> None:
    """One stacked bar per method and reading: the share of its episodes lost at each
    stage (`contacthandover.metrics.attribution`), success ("none") on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contacthandover.metrics.attribution import STAGES, attribution_rows

    rows = attribution_rows(records, methods=_method_order({r["method"] for r in records}))
    labels = [
        f"{r['method']}{'*' if is_ceiling(r['method']) else ''}\n{r['reading']}" for r in rows
    ]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.75 * len(rows) + 3.5), 4.4), dpi=120)
    colors = plt.cm.tab10(np.arange(len(STAGES)) % 10)
    bottom = np.zeros(len(rows))
    for k, stage in enumerate(STAGES):
        pct = np.array([r[f"{stage}_pct"] for r in rows], float)
        color = (0.2, 0.65, 0.3, 1.0) if stage == "none" else colors[k]
        ax.bar(np.arange(len(rows)), pct, 0.7, bottom=bottom, color=color, label=stage)
        bottom += pct
    ax.set_xticks(np.arange(len(rows)), labels, fontsize=7)
    ax.set_ylabel("% of episodes")
    ax.set_ylim(0, 100)
    ax.set_title(title + "\nwhere the handovers are lost (* oracle ceiling)", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_report(out_dir: Path) -> dict[str, Path]:
    """Redraw every table and plot of a benchmark folder from its ``episodes.jsonl``."""
    out_dir = Path(out_dir)
    store = out_dir / FILENAME
    if not store.exists():
        raise InputError(
            f"{store} does not exist; run `contacthandover benchmark --out {out_dir}` first"
        )
    records = read_episodes(store)
    if not records:
        raise InputError(f"{store} holds no episodes yet")
    rows = method_rows(records)
    per_obj = per_object_rows(records)
    title = f"ContactHandover benchmark ({out_dir.name}; {ground_truth_text(records)})"
    paths = {
        "table.md": out_dir / "table.md",
        "table.csv": out_dir / "table.csv",
        "per_object.csv": out_dir / "per_object.csv",
        "methods.png": out_dir / "methods.png",
        "success_heatmap.png": out_dir / "success_heatmap.png",
    }
    paths["table.md"].write_text(markdown(rows, records, title))
    _write_csv(paths["table.csv"], rows, TABLE_COLUMNS)
    _write_csv(
        paths["per_object.csv"],
        per_obj,
        ["object", "method", *METRICS, "episodes", "failures", "failure_reasons"],
    )
    plot_methods(rows, paths["methods.png"], title)
    plot_success_heatmap(per_obj, paths["success_heatmap.png"], title)
    order = _method_order({r["method"] for r in records})
    ceilings = [m for m in order if is_ceiling(m)]
    paths.update(write_attribution(out_dir, records, order, ceilings))
    paths["attribution.png"] = out_dir / "attribution.png"
    plot_attribution(records, paths["attribution.png"], title)
    paths.update(write_agreement(out_dir, records))
    log.info("wrote %s", ", ".join(str(p) for p in paths.values()))
    return paths
