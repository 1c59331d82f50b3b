"""``contacthandover compare``: two benchmark folders side by side."""

from __future__ import annotations

from pathlib import Path

import tyro

NAME = "compare"


def main(
    before: tyro.conf.Positional[Path],
    after: tyro.conf.Positional[Path],
    out: Path | None = None,
) -> int:
    """Compare two benchmark folders on the episodes both ran: per method and reading
    (strict, lenient, take) each run's success with its 95 % interval over seeds, whether
    AFTER lies inside BEFORE's interval, the episodes whose verdict flips (with what AFTER
    recorded), and how many delivered object poses are equal; prints markdown.

    Args:
        before: the reference run (a `contacthandover benchmark` --out folder).
        after: the run judged against it.
        out: also write the markdown to this file.
    """
    from contacthandover.report.compare import compare_folders, markdown

    labels = (before.name, after.name)
    if labels[0] == labels[1]:  # two folders named alike: their paths tell them apart
        labels = (str(before), str(after))
    text = markdown(compare_folders(before, after), *labels)
    print(text, end="")
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    return 0
