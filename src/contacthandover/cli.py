"""The ``contacthandover`` command.

Sub-commands are discovered from the modules of `contacthandover.commands`: each module
defines ``NAME`` (the sub-command) and ``main`` (a function whose typed, documented
parameters tyro turns into flags). Errors of the package print one line and exit with 2.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from collections.abc import Callable

from contacthandover import commands
from contacthandover.errors import ContactHandoverError


def discover() -> dict[str, Callable]:
    """Sub-command name -> main function, for every module in `contacthandover.commands`."""
    found: dict[str, Callable] = {}
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        found[module.NAME] = module.main
    return dict(sorted(found.items()))


def main(argv: list[str] | None = None) -> int:
    import tyro

    from contacthandover.runtime import setup_logging

    setup_logging()
    try:
        result = tyro.extras.subcommand_cli_from_dict(discover(), args=argv, prog="contacthandover")
    except ContactHandoverError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
