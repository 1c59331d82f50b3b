"""Two benchmark runs side by side, on the episodes both ran: per method and reading, each
run's success with its 95 % interval over seeds (the Table I interval, `report.tables`),
whether the second run's value lies inside the first's interval, and every episode whose
verdict flips, with what the second run recorded for it.

This is the check a change has to pass before its numbers replace the old ones ("every
method's success within the 95 % interval of the before-run over seeds, the flips listed").
A change is judged on the same episodes with the same ruler: episodes only one run has are
counted and named, never mixed into the comparison.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.benchmark.episodes import FILENAME, EpisodeKey, episode_key, read_episodes
from contacthandover.errors import InputError
from contacthandover.report.tables import _method_order, _value, method_rows

READINGS = ("strict", "lenient", "take")
# method_rows' column prefix of each reading's metrics
_PREFIX = {"strict": "", "lenient": "lenient_", "take": "take_"}


@dataclass(frozen=True)
class Flip:
    """One episode whose success under ``reading`` differs between the runs."""

    key: EpisodeKey
    reading: str
    before: bool
    after: bool
    why_after: str  # what the second run recorded: its failure, take failure or metrics


@dataclass(frozen=True)
class MethodReading:
    """One method under one reading, over the episodes both runs have (fractions)."""

    method: str
    reading: str
    episodes: int
    before: float
    before_lo: float
    before_hi: float
    after: float
    after_lo: float
    after_hi: float
    gained: int  # episodes failed before, successful after
    lost: int

    @property
    def inside(self) -> bool | None:
        """Whether ``after`` lies inside the before-run's interval (None: no interval)."""
        if not np.isfinite(self.before_lo) or not np.isfinite(self.after):
            return None
        return bool(self.before_lo - 1e-12 <= self.after <= self.before_hi + 1e-12)


@dataclass(frozen=True)
class RunComparison:
    rows: tuple[MethodReading, ...]
    flips: tuple[Flip, ...]
    only_before: tuple[EpisodeKey, ...]
    only_after: tuple[EpisodeKey, ...]
    same_pose: int  # episodes whose delivered object pose agrees within ``pose_tol_m``
    with_pose: int  # episodes both runs delivered (a pose on both sides)
    pose_tol_m: float
    # per method: {take_failure or "held": (episodes before, episodes after)}, common episodes
    take_failures: dict[str, dict[str, tuple[int, int]]]


def _success(record: dict, reading: str) -> float:
    """1/0 success under ``reading`` (a failed episode 0); NaN when not recorded."""
    return _value(record, "success", reading)


def _why(record: dict, reading: str) -> str:
    if record.get("failure") is not None:
        return str(record["failure"])
    if reading == "take":
        take = (record.get("metric_readings") or {}).get("take") or {}
        failure = record.get("take_failure")
        graspable = take.get("graspable")
        g = f"graspable {graspable:.2f}" if isinstance(graspable, float) else "graspable -"
        return f"{failure or 'held'}, {g}"
    values = record
    if reading != "strict":
        values = (record.get("metric_readings") or {}).get(reading) or {}
    vis, reach = values.get("visibility"), values.get("reachability")
    if vis is None or reach is None:
        return "no metrics"
    return f"visibility {float(vis):.3f}, reachability {float(reach):.3f}"


def _take_label(record: dict) -> str | None:
    """ "held", the take's failure, or None when the episode has no take reading."""
    if record.get("failure") is not None:
        return None
    take = (record.get("metric_readings") or {}).get("take")
    if not take:
        return None
    return "held" if take.get("success") else str(record.get("take_failure") or "not graspable")


def _pose(record: dict) -> np.ndarray | None:
    T = record.get("T_world_obj_at_handover")
    if T is None:
        return None
    T = np.asarray(T, float)
    return T if T.shape == (4, 4) and np.all(np.isfinite(T)) else None


def compare_runs(
    before: Sequence[dict], after: Sequence[dict], pose_tol_m: float = 1e-9
) -> RunComparison:
    """Compare two runs' episode records (`read_episodes` lists) on the episodes both have."""
    a = {episode_key(r): r for r in before}
    b = {episode_key(r): r for r in after}
    both = sorted(set(a) & set(b))
    if not both:
        raise InputError("the two runs have no episode (object, seed, method) in common")
    rows_a = {r["method"]: r for r in method_rows([a[k] for k in both])}
    rows_b = {r["method"]: r for r in method_rows([b[k] for k in both])}
    rows, flips, take_failures = [], [], {}
    for method in _method_order({k[2] for k in both}):
        keys = [k for k in both if k[2] == method]
        ca, cb = (Counter(_take_label(run[k]) for k in keys) for run in (a, b))
        ca.pop(None, None), cb.pop(None, None)
        if ca or cb:
            labels = sorted(set(ca) | set(cb), key=lambda x: (x != "held", -ca[x] - cb[x], x))
            take_failures[method] = {x: (ca[x], cb[x]) for x in labels}
        for reading in READINGS:
            sa = np.array([_success(a[k], reading) for k in keys])
            sb = np.array([_success(b[k], reading) for k in keys])
            if np.isnan(sa).all() and np.isnan(sb).all():
                continue  # the reading is in neither run (e.g. the take switched off)
            p = _PREFIX[reading] + "success"
            ra, rb = rows_a[method], rows_b[method]
            gained = int(np.sum((sa == 0) & (sb == 1)))
            lost = int(np.sum((sa == 1) & (sb == 0)))
            rows.append(
                MethodReading(
                    method,
                    reading,
                    len(keys),
                    ra[p],
                    ra[f"{p}_lo"],
                    ra[f"{p}_hi"],
                    rb[p],
                    rb[f"{p}_lo"],
                    rb[f"{p}_hi"],
                    gained,
                    lost,
                )
            )
            for k, x, y in zip(keys, sa, sb, strict=True):
                if np.isfinite(x) and np.isfinite(y) and x != y:
                    flips.append(Flip(k, reading, bool(x), bool(y), _why(b[k], reading)))
    poses = [(_pose(a[k]), _pose(b[k])) for k in both]
    poses = [(pa, pb) for pa, pb in poses if pa is not None and pb is not None]
    same = sum(bool(np.max(np.abs(pa - pb)) <= pose_tol_m) for pa, pb in poses)
    return RunComparison(
        tuple(rows),
        tuple(flips),
        tuple(sorted(set(a) - set(b))),
        tuple(sorted(set(b) - set(a))),
        same,
        len(poses),
        pose_tol_m,
        take_failures,
    )


def _pct(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{100 * x:.1f}"


def _cell(x: float, lo: float, hi: float) -> str:
    if not np.isfinite(lo):
        return _pct(x)
    return f"{_pct(x)} [{_pct(lo)}, {_pct(hi)}]"


def markdown(cmp: RunComparison, before: str = "before", after: str = "after") -> str:
    """The comparison as markdown: the per-method table, then the flips."""
    out = [
        f"# {before} -> {after}",
        "",
        "Success in percent over the episodes both runs have, with the 95 % t-interval over "
        "seeds in brackets (as in Table I). *Inside*: the second run's value lies inside the "
        "first's interval. *Gained / lost*: episodes that fail in the first run and succeed "
        "in the second, and the other way round.",
        "",
        f"| method | reading | episodes | {before} | {after} | inside | gained / lost |",
        "|---|---|---:|---|---|---|---|",
    ]
    for r in cmp.rows:
        inside = {True: "yes", False: "**no**", None: "-"}[r.inside]
        out.append(
            f"| {r.method} | {r.reading} | {r.episodes} | "
            f"{_cell(r.before, r.before_lo, r.before_hi)} | "
            f"{_cell(r.after, r.after_lo, r.after_hi)} | {inside} | {r.gained} / {r.lost} |"
        )
    out += [
        "",
        f"Delivered object pose equal within {cmp.pose_tol_m:g} m: {cmp.same_pose} of "
        f"{cmp.with_pose} episodes delivered in both runs.",
    ]
    for name, keys in ((before, cmp.only_before), (after, cmp.only_after)):
        if keys:
            shown = ", ".join(f"{o} s{s} {m}" for o, s, m in keys[:10])
            more = f" and {len(keys) - 10} more" if len(keys) > 10 else ""
            out.append(f"Only in {name} (not compared): {len(keys)}: {shown}{more}.")
    if cmp.take_failures:
        out += [
            "",
            "## The take's outcomes",
            "",
            f"Delivered episodes per outcome of the take reading, {before} -> {after}.",
            "",
            "| method | outcomes |",
            "|---|---|",
        ]
        for method, counts in cmp.take_failures.items():
            cells = ", ".join(f"{k} {x} -> {y}" for k, (x, y) in counts.items())
            out.append(f"| {method} | {cells} |")
    out += ["", f"## Flips ({len(cmp.flips)})", ""]
    if cmp.flips:
        out += [f"| object | seed | method | reading | {before} | {after} | {after} recorded |"]
        out.append("|---|---:|---|---|---|---|---|")
        yes = {True: "success", False: "fail"}
        for f in cmp.flips:
            o, s, m = f.key
            out.append(
                f"| {o} | {s} | {m} | {f.reading} | {yes[f.before]} | {yes[f.after]} | "
                f"{f.why_after} |"
            )
    else:
        out.append("None.")
    return "\n".join(out) + "\n"


def compare_folders(before: Path, after: Path) -> RunComparison:
    """`compare_runs` of two benchmark folders' ``episodes.jsonl``."""
    records = []
    for folder in (Path(before), Path(after)):
        path = folder / FILENAME
        if not path.is_file():
            raise InputError(f"{folder}: no {FILENAME} (is it a benchmark --out folder?)")
        records.append(read_episodes(path))
    return compare_runs(*records)
