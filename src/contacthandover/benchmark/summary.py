"""What one `run_benchmark` call did: episodes planned, on file, written, failed, not run."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path


@dataclass
class BenchmarkSummary:
    """What a `run_benchmark` call did."""

    out_dir: Path
    episodes_total: int
    done_before: int
    written: int = 0
    failures: int = 0
    not_run: int = 0
    errors_recorded: int = 0
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)


def summary_json(summary: BenchmarkSummary) -> dict:
    out = asdict(summary)
    out["out_dir"] = str(summary.out_dir)
    return out
