"""``crowdes`` command line.

Each feature registers its sub-commands from its own module (listed in
``_SUBCOMMAND_MODULES``) through a ``register(subparsers)`` function, so the CLI
stays a thin layer on top of the library. Errors are one line on stderr with
exit code 2; warnings are one line too (``crowdes: warning: ...``).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

from crowdes._version import __version__
from crowdes.errors import CrowdESError

__all__ = ["main"]

# module path -> each must define ``register(subparsers: argparse._SubParsersAction) -> None``
_SUBCOMMAND_MODULES: tuple[str, ...] = (
    "crowdes.metrics._cli",
    "crowdes.training._cli",
    "crowdes._benchmark_cli",
    "crowdes.datasets._cli",
    "crowdes._scenes_cli",
    "crowdes._generate_cli",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2
        self.exit(2, f"crowdes: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full ``crowdes`` argument parser."""
    parser = _Parser(prog="crowdes", description="Continuous crowd generation and crowd metrics.")
    parser.add_argument("--version", action="version", version=f"crowdes {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in _SUBCOMMAND_MODULES:
        importlib.import_module(mod).register(sub)
    return parser


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    print(f"crowdes: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``crowdes`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning  # restored on exit
            rc = args.func(args)
    except CrowdESError as exc:
        print(f"crowdes: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written, named by the OS
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"crowdes: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("crowdes: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
