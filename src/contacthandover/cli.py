"""The ``contacthandover`` command.

Sub-commands are discovered from the modules of `contacthandover.commands`: each module
defines ``NAME`` (the sub-command) and ``main`` (a function whose typed, documented
parameters tyro turns into flags). Errors of the package, and flags tyro rejects (an
unknown choice, a missing or malformed value), print one line and exit with 2.
"""

from __future__ import annotations

import contextlib
import importlib
import pkgutil
import sys
from collections.abc import Callable, Iterator

from contacthandover import commands
from contacthandover.errors import ContactHandoverError, InputError

PROG = "contacthandover"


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
    args = sys.argv[1:] if argv is None else list(argv)
    subcommands = discover()
    try:
        with _one_line_parse_errors(args, subcommands):
            result = tyro.extras.subcommand_cli_from_dict(subcommands, args=args, prog=PROG)
    except ContactHandoverError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


@contextlib.contextmanager
def _one_line_parse_errors(args: list[str], subcommands: dict[str, Callable]) -> Iterator[None]:
    """Turn tyro's rejections of the command line (its multi-line boxes) into `InputError`
    (``error: <one line>``, exit 2). Uses tyro's parse-error hook, which tyro marks private:
    where it is missing, or an event is one not handled here, tyro prints its own box."""
    try:
        from tyro import _errors as tyro_errors
    except ImportError:  # pragma: no cover - an older tyro: its own messages
        yield
        return
    command = args[0] if args and args[0] in subcommands else None
    help_hint = f"see `{PROG} {command} --help`" if command else f"see `{PROG} --help`"

    def hook(event) -> None:
        message = _parse_error_line(tyro_errors, event, command, subcommands, help_hint)
        if message is not None:
            raise InputError(message)

    with tyro_errors.on_parse_error(hook):
        yield


def _parse_error_line(
    tyro_errors, event, command: str | None, subcommands: dict[str, Callable], help_hint: str
) -> str | None:
    """One line naming what tyro rejected and the fix; None for an event not handled here."""
    try:
        if isinstance(event, tyro_errors.InvalidChoice):
            flag = event.argument.display_name()
            choices = ", ".join(str(c) for c in event.choices)
            return f"{flag} {event.value!r} is not a choice; use one of {choices}"
        if isinstance(event, tyro_errors.InstantiationFailure):
            arg = event.argument
            what = f"{arg.display_name()} {arg.lowered.metavar}" if arg is not None else "a value"
            return f"bad value for {what}: {event.message}; {help_hint}"
        if isinstance(event, tyro_errors.MissingArgs):
            names = ", ".join(a.arg.display_name() for a in event.missing_arguments)
            return f"missing {names} (required); {help_hint}"
        if isinstance(event, tyro_errors.BadValue) and event.reason == "too_few_values":
            arg, n = event.argument, event.argument.lowered.nargs
            count = f"{n} values" if isinstance(n, int) and n > 1 else "a value"
            return f"{arg.display_name()} needs {count} ({arg.lowered.metavar}); {help_hint}"
        if isinstance(event, tyro_errors.UnrecognizedArgs):
            tokens = " ".join(event.tokens)
            if command is None and not tokens.startswith("-"):
                return f"unknown command {tokens!r}; use one of {', '.join(subcommands)}"
            return f"unrecognized {tokens}; {help_hint}"
        if isinstance(event, tyro_errors.MissingSubcommand):
            return f"give a command: {', '.join(subcommands)}; {help_hint}"
    except AttributeError:  # a tyro whose events look different: its own message
        return None
    return None


if __name__ == "__main__":
    sys.exit(main())
