"""Bad input as a user types it: every case exits with 2, prints exactly one line on stderr
naming the cause (and the fix), no traceback, and leaves no result files in --out.

Each case fails before a world is built (the table runs in seconds). Placeholders in the
arguments: ``{out}`` the case's --out folder (tmp_path/out, not created beforehand), and
files prepared under tmp_path: ``{bad_pt}`` (garbage bytes named .pt), ``{bad_npz}``
(garbage bytes named .npz), ``{bad_config}`` (a benchmark folder, {out}, whose config.json
is garbage) and ``{bad_line}`` (a benchmark folder, {out}, whose episodes.jsonl has a
garbage line before a good one).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from contacthandover.cli import main

NOPE = "/does/not/exist"
UNWRITABLE = "/proc/nope"  # procfs: no folder can be made there, not even by root


def _episode_line() -> str:
    return json.dumps({"object": "mug", "seed": 0, "method": "ours", "success": True})


def _prepare(tmp_path: Path) -> dict[str, str]:
    """The placeholders' values; the prepared files each case may name."""
    out = tmp_path / "out"
    bad_pt = tmp_path / "bad.pt"
    bad_pt.write_bytes(b"not a torch file")
    bad_npz = tmp_path / "bad.npz"
    bad_npz.write_bytes(b"not an npz file")
    wrong_keys = tmp_path / "wrong_keys.npz"
    np.savez(wrong_keys, foo=np.zeros(3))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    empty = tmp_path / "empty"
    empty.mkdir()
    bad_maps = tmp_path / "bad_maps"
    bad_maps.mkdir()
    (bad_maps / "manifest.json").write_text("{garbage")
    return {
        "out": str(out),
        "bad_pt": str(bad_pt),
        "bad_npz": str(bad_npz),
        "wrong_keys": str(wrong_keys),
        "a_file": str(a_file),
        "empty": str(empty),
        "bad_maps": str(bad_maps),
    }


def _bad_config(out: Path) -> None:
    out.mkdir(parents=True)
    (out / "config.json").write_text("{garbage")


def _bad_line(out: Path) -> None:
    out.mkdir(parents=True)
    (out / "episodes.jsonl").write_text("{garbage\n" + _episode_line() + "\n")


def _bad_artifacts(out: Path) -> None:
    out.mkdir(parents=True)
    (out / "artifacts.json").write_text("{garbage")


SETUPS = {"{bad_config}": _bad_config, "{bad_line}": _bad_line, "{bad_artifacts}": _bad_artifacts}

OUT = ["--out", "{out}"]
MUG = ["--object", "mug"]

CASES = [
    # --- handover: numbers out of range, unknown names, paths
    (["handover", *MUG, *OUT, "--seed", "-1"], "--seed must be a non-negative integer"),
    (["handover", *MUG, *OUT, "--seed", "abc"], "--seed must be an integer"),
    (["handover", *MUG, *OUT, "--pipeline.position.alpha", "2"], "alpha 2.0 must lie in [0, 1]"),
    (["handover", *MUG, *OUT, "--alpha", "-0.5"], "alpha -0.5 must lie in [0, 1]"),
    (["handover", *MUG, *OUT, "--pipeline.rerank.lam", "nan"], "lam nan must lie in [0, 1]"),
    (
        ["handover", *MUG, *OUT, "--pipeline.position.alpha", "abc"],
        "bad value for --pipeline.position.alpha",
    ),
    (["handover", "--object", "nope", *OUT], "unknown object 'nope'"),
    (["handover", *MUG, *OUT, "--method", "ours9"], "unknown method 'ours9'"),
    (["handover", *MUG, *OUT, "--receiver", "sitting"], "unknown receiver preset"),
    (["handover", *MUG, *OUT, "--robot", "ur5"], "robot 'ur5' is not known; use one of fetch"),
    (["handover", *MUG, *OUT, "--pipeline.robot", "ur5"], "robot 'ur5' is not known"),
    (["handover", *MUG, *OUT, "--contact-model", "x"], "--contact-model 'x' is not a choice"),
    (["handover", *MUG, *OUT, "--contact-data", NOPE], f"--contact-data {NOPE}: no such folder"),
    (["handover", *MUG, "--out", UNWRITABLE], f"--out {UNWRITABLE}: cannot create the folder"),
    (["handover", *OUT], "missing --object (required)"),
    (["handover", *MUG, *OUT, "--bogus"], "unrecognized --bogus"),
    (["handover", *MUG, *OUT, "--alpha", "nan"], "alpha nan must lie in [0, 1]"),
    (["handover", *MUG, *OUT, "--object-scale", "0"], "--object-scale must be a finite number > 0"),
    (
        ["handover", *MUG, *OUT, "--pipeline.grasp.max-attempts", "0"],
        "GraspExecutionConfig.max_attempts must be an integer >= 1, got 0",
    ),
    (
        ["handover", *MUG, *OUT, "--pipeline.grasp.lift-m", "nan"],
        "GraspExecutionConfig.lift_m must be a finite number >= 0, got nan",
    ),
    (
        ["handover", *MUG, *OUT, "--pipeline.motion.grip.waypoint-ik.calls", "0"],
        "IkConfig.calls must be an integer >= 1, got 0",
    ),
    (
        ["handover", *MUG, *OUT, "--pipeline.world.timestep-s", "-1"],
        "WorldConfig.timestep_s must be a finite number > 0",
    ),
    (["handover", *MUG, *OUT, "--contact-data", "{a_file}"], "no such folder"),
    (["handover", *MUG, *OUT, "--contact-data", "{bad_maps}"], "unreadable manifest"),
    (["handover", *MUG, "--out", "{a_file}"], "is a file, not a folder"),
    # --- scene, perceive, predict-contacts
    (["scene", *MUG, *OUT, "--seed", "-1"], "--seed must be a non-negative integer"),
    (["scene", "--object", "nope", *OUT], "unknown object 'nope'"),
    (["scene", *MUG, "--out", UNWRITABLE], f"--out {UNWRITABLE}: cannot create the folder"),
    (["scene", *MUG, "--out", "{a_file}"], "is a file, not a folder"),
    (["scene", *MUG, *OUT, "--seed", "abc"], "--seed must be an integer"),
    (["scene", "--object", "ycb:nope", *OUT], "unknown YCB object 'nope'"),
    (["perceive", *MUG, *OUT, "--seed", "-1"], "--seed must be a non-negative integer"),
    (["perceive", *MUG, *OUT, "--points", "0"], "--points must be positive"),
    (["perceive", *MUG, *OUT, "--points", "-5"], "--points must be positive"),
    (["perceive", *MUG, *OUT, "--object-scale", "nan"], "--object-scale must be a finite"),
    (["perceive", *MUG, *OUT, "--object-scale", "-1"], "--object-scale must be a finite"),
    (["perceive", *MUG, *OUT, "--pipeline.tsdf.resolution", "0"], "TsdfConfig.resolution"),
    (["perceive", "--object", "nope", *OUT], "unknown object 'nope'"),
    (["perceive", *MUG, "--out", UNWRITABLE], f"--out {UNWRITABLE}: cannot create the folder"),
    (["predict-contacts", *MUG, *OUT, "--seed", "-1"], "--seed must be a non-negative integer"),
    (["predict-contacts", *MUG, *OUT, "--model", "x"], "--model 'x' is not a choice"),
    (["predict-contacts", *MUG, *OUT, "--object-scale", "inf"], "--object-scale must be a"),
    (["predict-contacts", *MUG, *OUT, "--checkpoint", "{bad_pt}"], "corrupt contact-model"),
    (
        ["predict-contacts", *MUG, *OUT, "--checkpoint", f"{NOPE}.pt"],
        "contact-model checkpoint missing",
    ),
    (
        ["predict-contacts", *MUG, "--out", UNWRITABLE],
        f"--out {UNWRITABLE}: cannot create the folder",
    ),
    # --- grasps
    (["grasps", *OUT], "give exactly one of --cloud"),
    (["grasps", *OUT, "--cloud", f"{NOPE}.npz"], "no such file"),
    (["grasps", *OUT, "--cloud", "{bad_npz}"], "is not a readable .npz file"),
    (["grasps", *OUT, "--cloud", "{wrong_keys}"], "has no 'points_world' array (has: foo)"),
    (["grasps", *OUT, "--cloud", "{empty}"], "no such file"),
    (["grasps", *OUT, "--cloud", "{bad_npz}", "--method", "ours"], "--method needs --object"),
    (["grasps", *MUG, *OUT, "--method", "ours9"], "unknown method 'ours9'"),
    (["grasps", *MUG, *OUT, "--seed", "-1"], "--seed must be a non-negative integer"),
    (["grasps", "--object", "nope", *OUT], "unknown object 'nope'"),
    (["grasps", *MUG, "--out", UNWRITABLE], f"--out {UNWRITABLE}: cannot create the folder"),
    # --- demo, contact-maps
    (["demo", *OUT, "--seed", "-1"], "--seed must be a non-negative integer"),
    (["demo", *OUT, "--seed", "abc"], "bad value for --seed"),
    (["demo", *OUT, "--object", "nope"], "unknown object 'nope'"),
    (["demo", *OUT, "--methods", "ours9"], "unknown method 'ours9'"),
    (["demo", "--out", UNWRITABLE], f"--out {UNWRITABLE}: cannot create the folder"),
    (["contact-maps", *OUT], "give either --object NAME or --all"),
    (["contact-maps", "--object", "nope", *OUT], "unknown object 'nope'"),
    (["contact-maps", *MUG, "--all", *OUT], "give either --object NAME or --all"),
    (["contact-maps", *MUG, *OUT, "--contact-data", NOPE], f"--contact-data {NOPE}: not a"),
    (["contact-maps", *MUG, *OUT, "--contact-data", "{bad_maps}"], "unreadable manifest"),
    (["contact-maps", *MUG, "--out", UNWRITABLE], f"--out {UNWRITABLE}: cannot create the folder"),
    # --- train-contacts (--out names the weights file)
    (["train-contacts", "--out", "{out}/w.txt"], "--out must name a .pt weights file"),
    (["train-contacts", "--out", "{out}/w.pt", "--epochs", "0"], "must be at least 1"),
    (["train-contacts", "--out", "{out}/w.pt", "--batch-size", "0"], "must be at least 1"),
    (["train-contacts", "--out", "{out}/w.pt", "--threads", "-1"], "must be at least 1"),
    (["train-contacts", "--out", "{out}/w.pt", "--tta-views", "0"], "must be 1, 2, 4 or 8"),
    (["train-contacts", "--out", "{out}/w.pt", "--class-weights", "1"], "needs 2 values"),
    (["train-contacts", "--out", "{out}/w.pt", "--seed", "-1"], "--seed must be a non-negative"),
    (["train-contacts", "--out", "{out}/w.pt", "--widths", "1", "2"], "--widths needs 4 values"),
    (
        ["train-contacts", "--out", f"{UNWRITABLE}/w.pt"],
        f"--out {UNWRITABLE}: cannot create the folder",
    ),
    (
        ["train-contacts", "--out", "{out}/w.pt", "--contact-data", NOPE],
        f"--contact-data {NOPE}: not a folder",
    ),
    (
        ["train-contacts", "--out", "{out}/w.pt", "--fused-cache", NOPE],
        f"--fused-cache {NOPE}: no such folder",
    ),
    (
        ["train-contacts", "--out", "{out}/w.pt", "--inputs", "mesh"],
        "target 'soft' needs inputs 'fused'",
    ),
    # --- benchmark (its own checks live in contacthandover.benchmark)
    (["benchmark", *OUT, "--workers", "-1"], "--workers must be >= 0 (0: one per CPU)"),
    (["benchmark", *OUT, "--workers", "many"], "bad value for --workers"),
    (["benchmark", *OUT, "--executor", "foo"], "--executor 'foo' is not a choice"),
    (["benchmark", *OUT, "--methods", "ours9"], "unknown method 'ours9'"),
    (["benchmark", *OUT, "--objects", "nope"], "unknown object 'nope'"),
    (["benchmark", *OUT, "--seeds", "4-1"], "bad seed list '4-1'"),
    (["benchmark", *OUT, "--seeds", "-1"], "seeds are integers >= 0"),
    (["benchmark", "--out", "/proc/nope"], "--out /proc/nope: cannot create the folder"),
    (["benchmark", *OUT, "--receivers", "sitting"], "unknown receiver"),
    (["benchmark", *OUT, "--robots", "fetch,ur5"], "unknown robot 'ur5'; use one of fetch, panda"),
    (["benchmark", *OUT, "--robot", "x"], "robot 'x' is not known"),
    (["benchmark", *OUT, "--contact-data", NOPE], f"--contact-data {NOPE}: no such folder"),
    (["benchmark"], "missing --out (required)"),
    (["benchmark", "--out", "{bad_config}"], "config.json is unreadable"),
    (["benchmark", "--out", "{bad_line}"], "line 1 is not an episode record"),
    (["benchmark", "--out", "{bad_artifacts}"], "artifacts.json is unreadable"),
    (["benchmark", "--out", "{a_file}"], "is a file, not a folder"),
    (["benchmark", *OUT, "--seeds", ""], "bad seed list '': no seeds"),
    (["benchmark", *OUT, "--methods", ""], "no methods in ''"),
    (
        ["benchmark", *OUT, "--pipeline.grasp.max-attempts", "0"],
        "GraspExecutionConfig.max_attempts must be an integer >= 1",
    ),
    # --- table, report: folders that are not runs
    (["table", NOPE], f"{NOPE}/episodes.jsonl does not exist"),
    (["table", "{bad_line}"], "line 1 is not an episode record"),
    (["report", NOPE], f"{NOPE} is not a folder"),
    (["report", "{a_file}"], "is not a folder"),
    (["report", "{empty}"], "is neither a handover folder"),
    (["report", "{empty}", "--max-3d", "-1"], "max_3d must be >= 0"),
    (["report", "{bad_line}", "--contact-data", NOPE], f"--contact-data {NOPE}: no such folder"),
    (["table"], "missing dir (required)"),
    (["table", "{empty}"], "episodes.jsonl does not exist"),
    # --- assets, methods
    (["assets", "--download", "--dest", UNWRITABLE], f"--dest {UNWRITABLE}: cannot create"),
    (["assets", "--bogus"], "unrecognized --bogus"),
    (["methods", "--bogus"], "unrecognized --bogus"),
    (["methods", "--json", "extra"], "unrecognized extra"),
    # --- the command itself
    (["nope"], "unknown command 'nope'"),
    ([], "give a command"),
]


def _case_id(case) -> str:
    """The command and what is bad about it: ``handover --seed -1``."""
    args, _ = case
    shown, skip = [], False
    for i, a in enumerate(args):
        if skip:
            skip = False
        elif args[i : i + 2] in (["--out", "{out}"], MUG):
            skip = True
        else:
            shown.append(a)
    return " ".join(shown) or "(no command)"


@pytest.mark.parametrize(("args", "words"), CASES, ids=[_case_id(c) for c in CASES])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, words):
    values = _prepare(tmp_path)
    out = Path(values["out"])
    kept: set[Path] = set()
    for name, setup in SETUPS.items():
        if name in args:
            setup(out)
            kept = set(out.rglob("*"))
            values[name.strip("{}")] = str(out)
    argv = [a.format(**values) for a in args]

    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1, captured.err
    assert err[0].startswith("error: ") and words in err[0], err[0]
    assert "Traceback" not in captured.err + captured.out
    written = set(out.rglob("*")) - kept if out.exists() else set()
    assert not [p for p in written if p.is_file()], sorted(written)


# ------------------------------------------------------------------------ a whole process


def test_a_command_that_fails_after_pybullet_connects_prints_one_line(tmp_path):
    """The user's view, in a fresh process: PyBullet is imported and connected, the world's
    robot is loaded, then the person's URDF (damaged in a copy of the assets) is refused.
    stderr is that one error line: PyBullet's import banner (``pybullet build time: ...``,
    from C, on fd 2) is filtered out (`contacthandover.sim._banner`)."""
    import os
    import subprocess
    import sys

    from contacthandover import assets

    real = assets.assets_root()
    root = tmp_path / "assets"
    (root / "human").mkdir(parents=True)
    for entry in real.iterdir():
        if entry.name != "human":
            (root / entry.name).symlink_to(entry)
    for entry in (real / "human").iterdir():
        if entry.name != "human.urdf":
            (root / "human" / entry.name).symlink_to(entry)
    (root / "human" / "human.urdf").write_text("<robot name='cut")
    out = tmp_path / "out"
    env = {**os.environ, "CONTACTHANDOVER_ASSETS": str(root), "XDG_CACHE_HOME": str(tmp_path)}
    code = "import sys; from contacthandover.cli import main; sys.exit(main())"
    argv = ["scene", "--object", "mug", "--out", str(out)]
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], env=env, capture_output=True, timeout=300
    )
    err = proc.stderr.decode().splitlines()
    assert proc.returncode == 2, proc.stderr.decode()
    assert err == [
        f"error: unreadable URDF {root}/human/human.urdf (Cannot load URDF file.); "
        "re-download it with `contacthandover assets --download`"
    ], err
    assert not [p for p in out.rglob("*") if p.is_file()] if out.exists() else True


def test_the_banner_filter_keeps_every_other_line():
    from contacthandover.sim._banner import without_banner

    text = b"pybullet build time: Jan 29 2025 23:17:20\nreal warning\nlast"
    assert without_banner(text) == b"real warning\nlast"
    assert without_banner(b"") == b""
