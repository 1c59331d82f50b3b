"""A fake episode module for the receiver axis: the outcome depends on the receiver in the
config the worker received (seated: reachability 0.3, else 0.7), and each result carries a
safety record and the receiver."""

from __future__ import annotations

from contacthandover import methods
from contacthandover.config import PipelineConfig

OBJECTS = ("obj_a", "obj_b")


def prepare(object_name: str, seed: int, config: PipelineConfig | None = None) -> dict:
    return {"object": object_name, "seed": seed, "config": config or PipelineConfig()}


def run_method(prepared: dict, method: str) -> dict:
    cfg = methods.method_config(method, prepared["config"])
    rx = cfg.world.receiver
    reach = 0.3 if rx.posture == "seated" else 0.7
    return {
        "object": prepared["object"],
        "seed": prepared["seed"],
        "method": method,
        "contact_source": "fake",
        "visibility": 0.6,
        "reachability": reach,
        "success": reach > 0.5,
        "failure": None,
        "receiver": {"preset": rx.preset, "parameters": rx.to_json()},
        "safety": {
            "min_clearance_m": 0.1,
            "contacts": 0,
            "planning_s": 0.1,
            "planning_success": True,
            "safe": True,
        },
    }
