"""A fake episode module for the robot axis: the outcome depends on the robot in the config
the worker received (panda: reachability 0.3, fetch 0.7), and each result records it."""

from __future__ import annotations

from contacthandover import methods
from contacthandover.config import PipelineConfig

OBJECTS = ("obj_a", "broken")


def prepare(object_name: str, seed: int, config: PipelineConfig | None = None) -> dict:
    if object_name == "broken":
        raise RuntimeError("this object cannot be prepared")
    return {"object": object_name, "seed": seed, "config": config or PipelineConfig()}


def run_method(prepared: dict, method: str) -> dict:
    cfg = methods.method_config(method, prepared["config"])
    reach = 0.3 if cfg.robot == "panda" else 0.7
    return {
        "object": prepared["object"],
        "seed": prepared["seed"],
        "method": method,
        "robot": cfg.robot,
        "contact_source": "fake",
        "visibility": 0.6,
        "reachability": reach,
        "success": reach > 0.5,
        "failure": None,
        "grasp": {"success": True},
        "timings_s": {"total": 2.0 if cfg.robot == "panda" else 1.0},
        "safety": {
            "min_clearance_m": 0.1,
            "contacts": 0,
            "planning_s": 0.1,
            "planning_success": True,
            "safe": True,
        },
    }
