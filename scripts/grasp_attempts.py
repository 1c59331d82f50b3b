"""Grasp attempts per object across benchmark runs, as a markdown table.

    .venv/bin/python scripts/grasp_attempts.py RUN_A RUN_B [RUN_C ...]

For each run folder (its ``episodes.jsonl``), on the episodes every run has (matched by
object, seed, method): per object the distinct candidates executed with physics that held
(each (object, seed, candidate) counted once: the methods of a task share executed grasps),
the physics attempts per episode, the episodes lost at grasping and the failures after it;
then, against the first run, in how many episodes the same candidate was executed.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path


def load(folder: Path) -> dict[tuple, dict]:
    """The run's episodes by (object, seed, method) (`benchmark.episodes.read_episodes`)."""
    from contacthandover.benchmark.episodes import FILENAME, episode_key, read_episodes

    path = folder / FILENAME
    if not path.is_file():
        sys.exit(f"grasp_attempts: no {FILENAME} in {folder}")
    return {episode_key(r): r for r in read_episodes(path)}


def tally(episodes: dict[tuple, dict], keys: list[tuple]) -> dict:
    """Per object [held, physics attempts] over distinct candidates, and the run's totals."""
    per: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
    seen: set[tuple] = set()
    physics = lost = 0
    after: collections.Counter = collections.Counter()
    for k in keys:
        e = episodes[k]
        attempts = e["grasp"]["attempts"]
        physics += sum(a.get("stage") == "physics" for a in attempts)
        failure = e.get("failure") or ""
        if not e["grasp"].get("success"):
            lost += 1
        elif failure:
            after[failure.split(":")[0][:40]] += 1
        for a in attempts:
            key = (k[0], k[1], a.get("index"))
            if a.get("stage") != "physics" or key in seen:
                continue
            seen.add(key)
            per[k[0]][1] += 1
            per[k[0]][0] += a.get("outcome") == "success"
    return {"per": per, "physics": physics, "lost": lost, "after": after, "n": len(keys)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    args = ap.parse_args(argv)
    runs = {str(r): load(r) for r in args.runs}
    keys = sorted(set.intersection(*(set(e) for e in runs.values())))
    if not keys:
        sys.exit("grasp_attempts: the runs share no episode")
    stats = {name: tally(e, keys) for name, e in runs.items()}
    objects = sorted({o for s in stats.values() for o in s["per"]})
    names = list(runs)
    print("| object | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for o in objects:
        cells = []
        for n in names:
            held, tried = stats[n]["per"].get(o, [0, 0])
            cells.append(f"{held} / {tried}" + (f" ({100 * held / tried:.0f} %)" if tried else ""))
        print(f"| {o} | " + " | ".join(cells) + " |")
    cells = []
    for n in names:
        held = sum(v[0] for v in stats[n]["per"].values())
        tried = sum(v[1] for v in stats[n]["per"].values())
        cells.append(f"**{held} / {tried} ({100 * held / max(tried, 1):.0f} %)**")
    print("| **all** | " + " | ".join(cells) + " |")
    print(
        "| attempts per episode | "
        + " | ".join(f"{stats[n]['physics'] / stats[n]['n']:.2f}" for n in names)
        + " |"
    )
    print("| lost at grasping | " + " | ".join(str(stats[n]["lost"]) for n in names) + " |")
    print(
        "| failed after grasping | "
        + " | ".join(
            ", ".join(f"{k} {v}" for k, v in stats[n]["after"].items()) or "0" for n in names
        )
        + " |"
    )
    first = runs[names[0]]
    same = []
    for n in names:
        same.append(
            sum(
                runs[n][k]["grasp"]["executed_index"] == first[k]["grasp"]["executed_index"]
                for k in keys
            )
        )
    print(
        f"| same executed candidate as {names[0]} | "
        + " | ".join(f"{s} of {len(keys)}" for s in same)
        + " |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
