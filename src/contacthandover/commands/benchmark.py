"""``contacthandover benchmark``: every (object, seed, method) episode, resumable."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from contacthandover.config import PipelineConfig

NAME = "benchmark"
# the defaults every --pipeline.* flag shows; a sweep draws no episode pictures (--pictures)
DEFAULT_PIPELINE = dataclasses.replace(PipelineConfig(), save_pictures=False)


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
    receiver: str | None = None,
    receivers: str | None = None,
    robot: str | None = None,
    robots: str | None = None,
    pictures: bool = False,
    object_scale: float = 1.0,
    pipeline: PipelineConfig = DEFAULT_PIPELINE,
) -> int:
    """Run the paper's Table I benchmark into OUT (episodes.jsonl, run.json, tables, plots).

    Rerunning the same command resumes: episodes already in OUT/episodes.jsonl are skipped.

    Args:
        out: run folder; episodes.jsonl is appended to, table.md/.csv, per_object.csv and
            PNGs are redrawn at the end.
        objects: 'all' (the simulatable ContactDB use objects), 'real' (the objects with a
            real map in --contact-data, or in the shared real maps), or a comma list (mug,pan);
            a mesh file in the list (.obj, .stl, .ply, .glb) is an object of its own.
        seeds: seed list: a range '0-4', a comma list '0,3', or both.
        methods: 'all', or a comma list of registered methods and/or categories
            (`contacthandover methods`: ours, a1, ..., or paper, ablation, ...).
        workers: parallel worker processes, >= 0; 0 (the default) means one per CPU, the
            count the run log reports; with --executor ray and no --ray-address, the size of
            the local Ray cluster; unused by --executor serial.
        executor: local: a process pool on this machine; ray: Ray tasks (pip install
            '.[ray]'); serial: everything in this process (debugging).
        ray_address: Ray cluster to join (e.g. 'auto' or 'ray://host:10001'); default: start
            a local cluster.
        episode_module: (advanced) the episode pipeline: a module name or a .py file defining
            prepare(object_name, seed) and run_method(prepared, method) -> result dict; see
            contacthandover.benchmark. Swap in your own pipeline here.
        progress: show a progress bar (episodes, failures, ETA) on stderr.
        retry_errors: rerun the stored episodes that ended in an exception ('error: ...'
            failures, e.g. after fixing a bug); honest failures (no grasp, dropped) are kept.
        contact_data: alias of --pipeline.contacts.data: real ContactDB `use` maps for the
            ground truth: "real" (the shared maps, one per object), a folder with a
            manifest.json, or a ContactDB folder (PLY/NPY); default: the synthetic maps.
        receiver: receiver preset for every episode (standing, standing-short,
            standing-tall, seated, left-handed): sets --pipeline.world.receiver.
        receivers: a receiver axis: a comma list of presets (standing,seated,left-handed),
            each run into OUT/receivers/<name>/, or random:N (seeds 0..N-1, each with a
            receiver sampled from its seed); OUT/receivers.md holds one table per receiver
            plus their mean.
        robot: the robot that hands over in every episode (fetch, or panda: the Franka
            Panda on a driven pedestal): sets --pipeline.robot.
        robots: a robot axis: a comma list of robots (fetch,panda), each run into
            OUT/robots/<name>/; OUT/robots.md holds Table I with one block of columns per
            robot.
        pictures: draw the episode pictures into OUT/episodes/<object>_s<seed>/ (each
            method's third-person, eye and eye-contacts PNGs, and contacts.png); off by
            default in a sweep (about half a second an episode): the tables and the HTML
            report are drawn from the recorded states and arrays, which are always written.
            Sets --pipeline.save-pictures; a folder run with pictures resumes only with them.
        object_scale: factor applied to the coordinates of the mesh files in --objects.
        pipeline: every stage's settings (the base config of every method); the resolved
            tree goes to every worker and into OUT/config.json and run.json. A resumed run
            must use the same settings.
    """
    from contacthandover.benchmark import run_benchmark
    from contacthandover.commands._flags import output_folder
    from contacthandover.report.tables import write_report

    objects = _mesh_objects(objects, object_scale)  # a bad mesh file stops before OUT is made
    config, objects = _resolve_pipeline(
        pipeline, contact_data, receiver, pictures, objects, episode_module, robot
    )
    _check_user_maps(objects, config)  # ... and so does a bad map of one
    robot_runs = _robot_runs(robots, robot, receivers)  # ... and a bad robot list
    out = output_folder(out)
    run_settings = dict(workers=_resolve_workers(workers, executor), executor=executor)
    run_settings.update(episode_module=episode_module, ray_address=ray_address)
    run_settings.update(progress=progress, retry_errors=retry_errors, on_finish=write_report)
    if receivers is not None:
        return _run_receivers(
            receivers, receiver, objects, seeds, methods, out, config, run_settings
        )
    if robots is not None:
        return _run_robots(robot_runs, objects, seeds, methods, out, config, run_settings)
    summary = run_benchmark(objects, seeds, methods, out_dir=out, config=config, **run_settings)
    _print_summary(summary, out)
    return 0


def _resolve_pipeline(pipeline, contact_data, receiver, pictures, objects, episode_module, robot):
    """The base config of every method (aliases and --pictures applied; None for a custom
    episode module left at the defaults: its own default config) and the object list
    ('real': the objects with a real map)."""
    from contacthandover.benchmark import DEFAULT_EPISODE_MODULE
    from contacthandover.commands.handover import apply_aliases

    config = apply_aliases(pipeline, contact_data=contact_data, receiver=receiver, robot=robot)
    if episode_module == DEFAULT_EPISODE_MODULE:
        from contacthandover.robot.robots import check_pipeline_robot

        check_pipeline_robot(config.robot)
    if pictures:
        config = dataclasses.replace(config, save_pictures=True)
    if objects.strip() == "real":
        from contacthandover.contacts.maps import REAL_CONTACT_DATA, real_map_objects

        objects = ",".join(real_map_objects(config.contacts.data or REAL_CONTACT_DATA))
    if episode_module != DEFAULT_EPISODE_MODULE and config == DEFAULT_PIPELINE:
        config = None  # a custom pipeline: its own default config, if it takes one
    return config, objects


def _check_user_maps(objects: str, config) -> None:
    """With ``--contact-data``, each registered mesh's own maps load (`InputError` naming the
    file otherwise), as `handover` checks them, before anything is written."""
    if config is None or config.contacts.data is None:
        return
    meshes = [s.strip() for s in objects.split(",") if s.strip().startswith("mesh:")]
    if not meshes:
        return
    from contacthandover import assets
    from contacthandover.contacts.user_maps import load_user_maps

    for name in meshes:
        load_user_maps(name, config.contacts.data, assets.cache_dir())


def _mesh_objects(objects: str, scale: float) -> str:
    """``--objects`` with each mesh file registered (`user_mesh.object_name`: ``mesh:<key>``,
    which every worker process resolves from the cache); other names unchanged."""
    from contacthandover import assets, user_mesh

    items = [s.strip() for s in objects.split(",")]
    if not any(user_mesh.is_mesh_path(s) for s in items):
        if user_mesh.check_scale(scale) != 1.0:
            raise user_mesh.InputError("--object-scale applies to mesh files in --objects only")
        return objects
    return ",".join(
        user_mesh.register_mesh(s, scale, assets.cache_dir()).name
        if user_mesh.is_mesh_path(s)
        else s
        for s in items
    )


def _resolve_workers(workers: int, executor: str) -> int:
    """``--workers``: at least 0; 0 means one worker process per CPU (the run logs the count;
    unused by the serial executor)."""
    from contacthandover.errors import InputError

    if workers < 0:
        raise InputError(f"--workers must be >= 0 (0: one per CPU), got {workers}")
    return workers


def _run_receivers(receivers, receiver, objects, seeds, methods, out, config, run_settings) -> int:
    """The receiver axis: one run per receiver, then the per-receiver tables."""
    from contacthandover.benchmark.receivers import parse_receivers, run_receiver_axis
    from contacthandover.errors import InputError
    from contacthandover.report.receivers import receiver_tables

    runs = parse_receivers(receivers)
    if receiver is not None:
        raise InputError("--receiver and --receivers exclude each other; use one")
    summaries = run_receiver_axis(
        runs, objects, seeds, methods, out_dir=out, config=config, **run_settings
    )
    receiver_tables(out, runs)
    return _axis_done(summaries, len(runs), "receivers", out)


def _axis_done(summaries, n: int, axis: str, out) -> int:
    """Print an axis run's episode count and its table (``OUT/<axis>.md``); exit code 0."""
    written = sum(s.written for s in summaries)
    print(f"{written} episodes run over {n} {axis}; tables: {out}/{axis}.md")
    print((Path(out) / f"{axis}.md").read_text())
    return 0


def _robot_runs(robots: str | None, robot: str | None, receivers: str | None):
    """The robots of ``--robots`` (None without it); one-line `InputError` for a bad list
    or beside --robot or --receivers."""
    if robots is None:
        return None
    from contacthandover.benchmark.robots import parse_robots
    from contacthandover.errors import InputError

    if robot is not None or receivers is not None:
        raise InputError("--robots excludes --robot and --receivers; use one of them")
    return parse_robots(robots)


def _run_robots(robots, objects, seeds, methods, out, config, run_settings) -> int:
    """The robot axis: one run per robot, then the per-robot table."""
    from contacthandover.benchmark.robots import run_robot_axis
    from contacthandover.report.robots import robot_tables

    summaries = run_robot_axis(
        robots, objects, seeds, methods, out_dir=out, config=config, **run_settings
    )
    robot_tables(out, robots)
    return _axis_done(summaries, len(robots), "robots", out)


def _print_summary(summary, out: Path) -> None:
    """The run's one-screen summary: episodes, Table I under both readings, stage timing
    medians, where the tables are, ours' attribution line, and the errors' hint."""
    from contacthandover.benchmark import is_error
    from contacthandover.benchmark.episodes import read_episodes
    from contacthandover.metrics.attribution import summary_line
    from contacthandover.report.tables import method_rows, stage_timings

    records = read_episodes(out / "episodes.jsonl")
    errors = sum(is_error(r) for r in records)
    print(
        f"{summary.written} episodes run in {summary.wall_s:.1f} s ({summary.done_before} "
        f"already on file, {summary.failures} failed); {len(records)} in {out}"
    )
    if records:
        print(
            "method              visibility  reachability  success  (lenient: v / r / s)  episodes"
        )
        for row in method_rows(records):
            lenient = " / ".join(
                f"{100 * row[f'lenient_{m}']:.1f}"
                for m in ("visibility", "reachability", "success")
            )
            print(
                f"{row['method']:18s} {100 * row['visibility']:9.1f}%  "
                f"{100 * row['reachability']:11.1f}%  {100 * row['success']:6.1f}%  "
                f"({lenient:>19s})  {row['episodes']:8d}"
            )
        print("per-stage timing medians (s):")
        for stage, med, n in stage_timings(records):
            print(f"  {stage:40s} {med:8.3f}  (n={n})")
        print(f"tables and plots: {out}/table.md, table.csv, per_object.csv, attribution.md, *.png")
        if any(r["method"] == "ours" for r in records):
            print(summary_line(records, "ours"))
    if errors:
        print(
            f"{errors} episodes ended in an exception (their 'failure' and "
            "'bench.traceback' in episodes.jsonl say where); after a fix, rerun with "
            "--retry-errors"
        )
