"""A fake but honest episode module for the benchmark's tests (and an example of the
``--episode-module`` extension point).

Scores are deterministic functions of the (object, seed, method) key: three participant
maps get per-map visibility/reachability values from a hash of the key, and the real
`episode_scores` takes their medians. ``prepare`` sleeps and records which process ran it,
so tests can check it runs once per (object, seed). Environment knobs (read per call so
spawned workers see them): ``FAKE_EPISODE_SLEEP_S`` (per run_method, default 0.02),
``FAKE_PREPARE_SLEEP_S`` (default 0.02), ``FAKE_PREPARE_RAISES`` (an object whose prepare
raises), ``FAKE_CRASH_OBJECT`` (an object whose worker process dies in prepare).
"""

from __future__ import annotations

import hashlib
import os
import time

import numpy as np

from contacthandover.errors import CheckpointError
from contacthandover.metrics import episode_scores

OBJECTS = ("obj_a", "obj_b", "obj_c", "obj_d", "obj_e", "obj_f")
METHODS = ("ours", "a1", "a2", "a3", "a4")
FAILING = {("obj_c", "a4"): "unreachable: no reachable handover orientation"}


def _unit(*parts) -> float:
    digest = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:8], "little") / 2**64


def per_map(object_name: str, seed: int, method: str) -> tuple[list[float], list[float]]:
    """The three participant maps' (visibility, reachability) of an episode."""
    vis = [round(_unit(object_name, seed, method, "v", k), 4) for k in range(3)]
    reach = [round(_unit(object_name, seed, method, "r", k), 4) for k in range(3)]
    return vis, reach


def expected(object_name: str, seed: int, method: str) -> dict:
    """What a correct benchmark must record for this key (visibility, reachability,
    success, failure)."""
    if (object_name, method) in FAILING:
        return {
            "visibility": 0.0,
            "reachability": 0.0,
            "success": False,
            "failure": FAILING[(object_name, method)],
        }
    s = episode_scores(*per_map(object_name, seed, method))
    return {
        "visibility": s.visibility,
        "reachability": s.reachability,
        "success": s.success,
        "failure": None,
    }


def prepare(object_name: str, seed: int) -> dict:
    if object_name == os.environ.get("FAKE_CRASH_OBJECT"):
        os._exit(7)
    if object_name == os.environ.get("FAKE_PREPARE_RAISES"):
        raise RuntimeError(f"no point cloud for {object_name}")
    if object_name == os.environ.get("FAKE_CHECKPOINT_MISSING"):
        raise CheckpointError("contact-model checkpoint missing: /nowhere/all.pt; train one")
    t0 = time.perf_counter()
    time.sleep(float(os.environ.get("FAKE_PREPARE_SLEEP_S", "0.02")))
    return {
        "object": object_name,
        "seed": seed,
        "pid": os.getpid(),
        "token": f"{os.getpid()}-{time.perf_counter_ns()}",
        "timings_s": {"perception": time.perf_counter() - t0},
    }


def run_method(prepared: dict, method: str) -> dict:
    t0 = time.perf_counter()
    time.sleep(float(os.environ.get("FAKE_EPISODE_SLEEP_S", "0.02")))
    obj, seed = prepared["object"], prepared["seed"]
    result = {
        "object": obj,
        "seed": seed,
        "method": method,
        "contact_source": "fake",
        "prepared_token": prepared["token"],
    }
    if (obj, method) in FAILING:
        # a failed episode may still carry partial numbers: the benchmark must zero them
        result.update(
            {
                "failure": FAILING[(obj, method)],
                "visibility": 0.9,
                "reachability": 0.9,
                "success": True,
            }
        )
    else:
        s = episode_scores(*per_map(obj, seed, method))
        result.update(s.to_json())
        result["failure"] = None
        result["T_world_obj_at_handover"] = np.eye(4)  # numpy must serialise
    result["timings_s"] = {
        **prepared["timings_s"],
        "delivery": time.perf_counter() - t0,
        "total": time.perf_counter() - t0,
    }
    return result
