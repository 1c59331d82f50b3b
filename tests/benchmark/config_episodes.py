"""A fake episode module that takes the pipeline config (as the real pipeline does): each
result records the settings its worker received and the method's config, so tests can check
that the resolved config reaches the workers and that methods differ only by config."""

from __future__ import annotations

import os

from contacthandover import methods
from contacthandover.config import PipelineConfig, config_sha256

OBJECTS = ("obj_a", "obj_b")


def prepare(object_name: str, seed: int, config: PipelineConfig | None = None) -> dict:
    return {"object": object_name, "seed": seed, "config": config or PipelineConfig()}


def run_method(prepared: dict, method: str) -> dict:
    cfg = methods.method_config(method, prepared["config"])
    return {
        "object": prepared["object"],
        "seed": prepared["seed"],
        "method": method,
        "contact_source": "fake",
        "visibility": 0.6,
        "reachability": 0.4,
        "success": False,
        "failure": None,
        "alpha": cfg.position.alpha,
        "lam": cfg.rerank.lam,
        "rank_by": cfg.rerank.rank_by,
        "orientation_mode": cfg.orientation.mode,
        "config_sha256": config_sha256(cfg),
        "worker_pid": os.getpid(),
    }


WEIGHTS_SHA256 = {"value": "ab" * 32}  # a test changes it to stand for a retrained file


def artifacts(config: PipelineConfig) -> dict:
    return {"contact_model": {"name": config.contacts.model, "sha256": WEIGHTS_SHA256["value"]}}
