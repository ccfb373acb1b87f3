"""The ``gqcar`` command line (CONTRACT section 3).

Exit status: 0 success, 2 bad input or usage (one line on stderr naming the
file and the problem, no traceback, no output file left behind), 1 internal
failure.  Each subcommand lives in :mod:`gqcar.commands` and provides
``add_parser(subparsers)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from gqcar.errors import InputError

COMMANDS = ("fit", "simulate", "build", "demo", "study", "tables")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors: one line, exit 2
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gqcar",
        description="Generalized quarter-car models from step-force tests.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"gqcar.commands.{name}")
        except ModuleNotFoundError as err:
            if err.name == f"gqcar.commands.{name}":
                continue  # command not available in this build
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return int(args.run(args) or 0)
    except InputError as err:
        print(f"gqcar {args.command}: error: {err}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as err:
        print(f"gqcar {args.command}: error: {err.filename}: {err.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as err:  # internal failure: keep the traceback for a bug report
        import traceback

        traceback.print_exc()
        print(f"gqcar {args.command}: internal error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
