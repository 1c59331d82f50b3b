"""``contacthandover demo``: one full handover with pictures, numbers and a report, by the
project's default method (ours+) and, on the same prepared scene, by the paper's (ours)."""

from __future__ import annotations

from pathlib import Path

from contacthandover.commands._flags import check_seed, known_object, output_folder

NAME = "demo"


def _line(result) -> str:
    cons = result.constraints or {}
    ok = sum(bool(c["ok"]) for c in cons.values())
    t = result.timings_s.get("total", float("nan"))
    vis, reach = result.visibility or 0.0, result.reachability or 0.0
    line = (
        f"{result.object} seed {result.seed} {result.method:>5}: visibility {vis:.2f}, "
        f"reachability {reach:.2f}, success {result.success}, constraints {ok}/{len(cons)} met, "
        f"{t:.1f} s"
    )
    readings = result.metric_readings or {}
    lenient, take = readings.get("lenient"), readings.get("take")
    if lenient:
        line += f"; lenient success {lenient['success']}"
    if take:
        line += (
            f"; take: graspable {take['graspable']:.2f}, held {take['held']}, "
            f"success {take['success']}"
            + (f" ({result.take_failure})" if result.take_failure else "")
        )
    return line + (f", failure: {result.failure}" if result.failure else "")


def main(
    out: Path = Path("runs/demo"),
    object: str = "mug",
    seed: int = 0,
    methods: tuple[str, ...] = ("ours+", "ours"),
) -> int:
    """Run one full handover (grasp, delivery, metrics) per method on one prepared scene and
    write the pictures, numbers and HTML report into OUT (result.json: the first method;
    result_<method>.json and <method>_*.png: every method); prints one line per method.

    Args:
        out: output folder (created if missing).
        object: object to hand over (a ContactDB `use` object or ycb:<name>).
        seed: integer seed of the object's pose and of every random choice.
        methods: registered methods to run, the first one's result becomes result.json.
    """
    from contacthandover import methods as registry
    from contacthandover import pipeline
    from contacthandover.pipeline.episode import write_episode
    from contacthandover.runtime import seed_everything

    check_seed(seed)
    known_object(object)
    for name in methods:
        registry.get(name)
    out = output_folder(out)
    seed_everything(seed)
    prepared = pipeline.prepare(object, seed, pipeline.PipelineConfig(), out_dir=out)
    try:
        results = [write_episode(prepared, methods[0], out)]
        results += [pipeline.run_method(prepared, name) for name in methods[1:]]
    finally:
        prepared.close()
    print(f"handover of {object} (seed {seed}, contacts {results[0].contact_source}):")
    for result in results:
        print("  " + _line(result))
    print(f"pictures and numbers: {out.resolve()}")
    try:
        from contacthandover.report.html import build_report
    except ImportError:
        return 0
    index = build_report(out)
    print(f"report: {index.resolve()}")
    return 0
