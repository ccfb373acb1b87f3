"""The ``gqcar`` command line (formats and exit codes: ``docs/formats.md``).

Exit status: 0 success, 2 bad input or usage (one line on stderr naming the
file and the problem, no traceback, no output file left behind), 1 internal
failure (the traceback is printed for a bug report), 130 interrupted.  Each
subcommand lives in :mod:`gqcar.commands` and provides
``add_parser(subparsers)`` and ``run(args) -> int``.

Start-up cost: ``gqcar --help``, every ``--help`` and the checks of the
input files run without importing JAX or the fitting code; the command
modules import them inside ``run`` once the input has been read and checked.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
import warnings

from gqcar.errors import InputError

COMMANDS = ("fit", "simulate", "build", "demo", "study", "tables", "ride", "plan")

_SPHINX_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`~?([^`<]*?)(?:\s*<[^>]*>)?`")
_LITERAL = re.compile(r"``([^`]*)``")


def plain(text: str | None) -> str | None:
    """Help text without reStructuredText markup: roles and double backticks dropped."""
    if not text:
        return text
    return _LITERAL.sub(r"\1", _SPHINX_ROLE.sub(r"\1", text))


def version() -> str:
    """The installed distribution's version, else the package's ``__version__``, else unknown."""
    from importlib import metadata

    try:
        return metadata.version("gqcar")
    except metadata.PackageNotFoundError:
        import gqcar

        return str(getattr(gqcar, "__version__", "unknown"))


class _VersionAction(argparse.Action):
    """``--version``: the version is looked up only when asked for (package metadata)."""

    def __init__(
        self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None
    ):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"gqcar {version()}")
        parser.exit(0)


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line: ``gqcar build: error: ... (see gqcar build --help)``."""

    def error(self, message: str) -> None:
        one_line = " ".join(str(message).split())
        print(f"{self.prog}: error: {one_line} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        # argparse reports a subcommand's unknown options from the top-level parser
        # ("gqcar: error: ..."); report them from the subcommand's, so that the hint
        # names the help that lists its options.
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            choices = getattr(self, "command_parsers", {})
            owner = choices.get(getattr(parsed, "command", None), self)
            owner.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed


def _clean_help(parser: argparse.ArgumentParser) -> None:
    parser.description = plain(parser.description)
    parser.epilog = plain(parser.epilog)
    for action in parser._actions:
        if action.help not in (None, argparse.SUPPRESS):
            action.help = plain(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _clean_help(sub)
            for choice in action._choices_actions:
                choice.help = plain(choice.help)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (imports no numerical code)."""
    parser = _Parser(
        prog="gqcar",
        description=(
            "Generalized quarter-car models from step-force tests: fit the shared-pole "
            "model, build the chain H -> Hn -> G and its reduced model, run studies. "
            "File formats and exit codes: docs/formats.md."
        ),
    )
    parser.add_argument("--version", action=_VersionAction, help="print the version and exit")
    sub = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser, metavar="COMMAND"
    )
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"gqcar.commands.{name}")
        except ModuleNotFoundError as err:
            if err.name == f"gqcar.commands.{name}":
                continue  # command not available in this build
            raise
        module.add_parser(sub)
    parser.command_parsers = dict(sub.choices)
    _clean_help(parser)
    return parser


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _show_warning(command: str):
    def show(message, category, filename, lineno, file=None, line=None):
        kind = "warning" if issubclass(category, UserWarning) else category.__name__
        print(f"gqcar {command}: {kind}: {_one_line(message)}", file=sys.stderr)

    return show


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit status (also for usage errors and ``--help``)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version (0) or a usage error (2, already printed)
        code = stop.code
        return code if isinstance(code, int) else (0 if code is None else 2)
    command = args.command
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            for category in (DeprecationWarning, PendingDeprecationWarning):
                warnings.simplefilter("ignore", category)  # library internals, not the user's
            warnings.showwarning = _show_warning(command)
            return int(args.run(args) or 0)
    except InputError as err:
        print(f"gqcar {command}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except OSError as err:  # a path the user gave cannot be read or written
        where = err.filename if err.filename is not None else "file"
        what = err.strerror or _one_line(err)
        print(f"gqcar {command}: error: {where}: {what}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gqcar {command}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # internal failure: keep the traceback for a bug report
        import traceback

        traceback.print_exc()
        print(f"gqcar {command}: internal error: {_one_line(err)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
