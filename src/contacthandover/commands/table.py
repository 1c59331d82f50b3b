"""``contacthandover table``: redraw a benchmark folder's tables and plots."""

from __future__ import annotations

from pathlib import Path

import tyro

NAME = "table"


def main(dir: tyro.conf.Positional[Path]) -> int:  # noqa: A002 - the documented argument
    """Redraw table.md, table.csv, per_object.csv and the PNG plots of a benchmark folder
    from its episodes.jsonl alone, and print the table.

    Args:
        dir: the benchmark folder (the --out of `contacthandover benchmark`).
    """
    from contacthandover.report.tables import write_report

    paths = write_report(dir)
    print(paths["table.md"].read_text())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
