"""Compare two benchmark folders' episodes.jsonl field by field, timings excluded.

    .venv/bin/python scripts/compare_episodes.py RUN_A RUN_B [--tol 0]

Episodes are matched by (object, seed, method). A field whose name says it holds a duration
(``timings_s``, ``bench``, ``*_s``, ``seconds``) is skipped; every other value must be equal
(floats within ``--tol``, default exact). Prints each differing path and a summary line;
exits 1 when anything differs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

SKIP = {"timings_s", "bench", "seconds", "wall_s", "argv"}


def _is_timing(key: str) -> bool:
    return key in SKIP or key.endswith(("_s", "seconds")) or key.startswith("time")


def diff(a, b, path: str, tol: float, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if _is_timing(k):
                continue
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'B' if k not in a else 'A'}")
                continue
            diff(a[k], b[k], f"{path}.{k}", tol, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            diff(x, y, f"{path}[{i}]", tol, out)
    elif isinstance(a, float) and isinstance(b, float):
        if not (a == b or (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol):
            out.append(f"{path}: {a!r} != {b!r}")
    elif a != b:
        out.append(f"{path}: {a!r} != {b!r}")


def load(folder: Path) -> dict:
    rows = [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines() if x]
    return {(r["object"], r["seed"], r["method"]): r for r in rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--tol", type=float, default=0.0)
    args = ap.parse_args(argv)
    A, B = load(args.a), load(args.b)
    problems: list[str] = []
    for key in sorted(set(A) | set(B)):
        if key not in A or key not in B:
            problems.append(f"{key}: only in {'B' if key not in A else 'A'}")
            continue
        diff(A[key], B[key], str(key), args.tol, problems)
    for p in problems[:200]:
        print(p)
    same = len(set(A) & set(B))
    print(f"{same} episodes in both, {len(problems)} differences")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
