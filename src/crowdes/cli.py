"""``crowdes`` command line.

Each feature registers its sub-commands from its own module (listed in
``_SUBCOMMAND_MODULES``) through a ``register(subparsers)`` function, so the CLI
stays a thin layer on top of the library. The parser is built lazily: a
command line naming a sub-command imports and registers only the module of
that command (``_COMMANDS``), and ``crowdes --version`` registers none, so
that light commands (``crowdes --version``, ``crowdes scenes list``) never
import torch; help and unknown commands build the full parser. Errors are
one line on stderr with exit code 2; warnings are one line too
(``crowdes: warning: ...``).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

from crowdes._version import __version__

__all__ = ["main"]

# module path -> each must define ``register(subparsers: argparse._SubParsersAction) -> None``
_SUBCOMMAND_MODULES: tuple[str, ...] = (
    "crowdes.metrics._cli",
    "crowdes.training._cli",
    "crowdes._benchmark_cli",
    "crowdes.datasets._cli",
    "crowdes._scenes_cli",
    "crowdes._generate_cli",
    "crowdes.io._cli",
    "crowdes._batch_cli",
    "crowdes._ablate_cli",
)

# top-level command -> the module in _SUBCOMMAND_MODULES that registers it
_COMMANDS: dict[str, str] = {
    "evaluate": "crowdes.metrics._cli",
    "train": "crowdes.training._cli",
    "benchmark": "crowdes._benchmark_cli",
    "data": "crowdes.datasets._cli",
    "scenes": "crowdes._scenes_cli",
    "generate": "crowdes._generate_cli",
    "render": "crowdes._generate_cli",
    "convert": "crowdes.io._cli",
    "batch": "crowdes._batch_cli",
    "ablate": "crowdes._ablate_cli",
}


# commands that run the learned networks: they need torch (the ``model`` extra)
_NEEDS_TORCH: frozenset[str] = frozenset({"generate", "train", "benchmark", "ablate"})
_MODEL_EXTRA_HINT = 'pip install torch==2.13.0 && pip install "crowdes[model]"'


def _missing_model_extra(argv: Sequence[str]) -> str | None:
    """The one-line error for a torch command when torch is not installed (``None`` = fine)."""
    command = next((a for a in argv if not a.startswith("-")), None)
    if command not in _NEEDS_TORCH or any(a in ("-h", "--help") for a in argv):
        return None
    try:
        found = importlib.util.find_spec("torch") is not None
    except (ImportError, ValueError):  # a broken or blocked torch (sys.modules['torch'] = None)
        found = False
    if found:
        return None
    return f"'crowdes {command}' needs the model extra: {_MODEL_EXTRA_HINT}"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2
        self.exit(2, f"crowdes: error: {message}\n")


def build_parser(modules: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``crowdes`` argument parser.

    Args:
        modules: Sub-command modules to register (default: all of
            ``_SUBCOMMAND_MODULES``, the full parser).
    """
    parser = _Parser(prog="crowdes", description="Continuous crowd generation and crowd metrics.")
    parser.add_argument("--version", action="version", version=f"crowdes {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in _SUBCOMMAND_MODULES if modules is None else modules:
        importlib.import_module(mod).register(sub)
    return parser


def _modules_for(argv: Sequence[str]) -> tuple[str, ...] | None:
    """The sub-command modules a command line needs (``None`` = all: help, no or unknown command)."""
    for arg in argv:
        if arg in ("-h", "--help"):
            return None
        if arg == "--version":
            return ()
        if not arg.startswith("-"):
            return (_COMMANDS[arg],) if arg in _COMMANDS else None
    return None


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    print(f"crowdes: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``crowdes`` console script; returns the exit code."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    missing = _missing_model_extra(args_in)
    if missing:
        print(f"crowdes: error: {missing}", file=sys.stderr)
        return 2
    parser = build_parser(_modules_for(args_in))
    args = parser.parse_args(args_in)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from crowdes.errors import CrowdESError  # here: ``crowdes --version`` imports no pydantic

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
