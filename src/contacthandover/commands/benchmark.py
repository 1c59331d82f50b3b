"""``contacthandover benchmark``: every (object, seed, method) episode, resumable."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

NAME = "benchmark"


def main(
    out: Path,
    objects: str = "all",
    seeds: str = "0-4",
    methods: str = "all",
    workers: int = 0,
    executor: Literal["local", "ray", "serial"] = "local",
    ray_address: str | None = None,
    episode_module: str = "contacthandover.pipeline",
    progress: bool = True,
    retry_errors: bool = False,
    contact_data: Path | None = None,
) -> int:
    """Run the paper's Table I benchmark into OUT (episodes.jsonl, run.json, tables, plots).

    Rerunning the same command resumes: episodes already in OUT/episodes.jsonl are skipped.

    Args:
        out: run folder; episodes.jsonl is appended to, table.md/.csv, per_object.csv and
            PNGs are redrawn at the end.
        objects: 'all' (the simulatable ContactDB use objects) or a comma list (mug,pan).
        seeds: seed list: a range '0-4', a comma list '0,3', or both.
        methods: 'all' or a comma list of ours,a1,a2,a3,a4.
        workers: parallel worker processes (0: one per CPU); with --executor ray and no
            --ray-address, the size of the local Ray cluster.
        executor: local: a process pool on this machine; ray: Ray tasks (pip install
            '.[ray]'); serial: everything in this process (debugging).
        ray_address: Ray cluster to join (e.g. 'auto' or 'ray://host:10001'); default: start
            a local cluster.
        episode_module: (advanced) the episode pipeline: a module name or a .py file defining
            prepare(object_name, seed) and run_method(prepared, method) -> result dict; see
            contacthandover.evaluation.benchmark. Swap in your own pipeline here.
        progress: show a progress bar (episodes, failures, ETA) on stderr.
        retry_errors: rerun the stored episodes that ended in an exception ('error: ...'
            failures, e.g. after fixing a bug); honest failures (no grasp, dropped) are kept.
        contact_data: folder of real ContactDB `use` maps (PLY/NPY) for the ground truth;
            default: the synthetic maps. Passed to the workers as
            $CONTACTHANDOVER_CONTACT_DATA, which the default pipeline reads.
    """
    from contacthandover.evaluation.benchmark import is_error, run_benchmark
    from contacthandover.evaluation.episodes import read_episodes
    from contacthandover.evaluation.report import method_rows, stage_timings

    if contact_data is not None:
        import os

        from contacthandover.errors import InputError

        if not Path(contact_data).is_dir():
            raise InputError(f"--contact-data {contact_data}: no such folder")
        os.environ["CONTACTHANDOVER_CONTACT_DATA"] = str(Path(contact_data).resolve())
    summary = run_benchmark(
        objects,
        seeds,
        methods,
        out_dir=out,
        workers=workers,
        executor=executor,
        episode_module=episode_module,
        ray_address=ray_address,
        progress=progress,
        retry_errors=retry_errors,
    )
    records = read_episodes(out / "episodes.jsonl")
    errors = sum(is_error(r) for r in records)
    print(
        f"{summary.written} episodes run in {summary.wall_s:.1f} s ({summary.done_before} "
        f"already on file, {summary.failures} failed); {len(records)} in {out}"
    )
    if records:
        print("method   visibility  reachability  success  episodes")
        for row in method_rows(records):
            print(
                f"{row['method']:8s} {100 * row['visibility']:9.1f}%  "
                f"{100 * row['reachability']:11.1f}%  {100 * row['success']:6.1f}%  "
                f"{row['episodes']:8d}"
            )
        print("per-stage timing medians (s):")
        for stage, med, n in stage_timings(records):
            print(f"  {stage:40s} {med:8.3f}  (n={n})")
        print(f"tables and plots: {out}/table.md, table.csv, per_object.csv, *.png")
    if errors:
        print(
            f"{errors} episodes ended in an exception (their 'failure' and "
            "'bench.traceback' in episodes.jsonl say where); after a fix, rerun with "
            "--retry-errors"
        )
    return 0
