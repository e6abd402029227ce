"""``crowdes train ...``: one sub-command per trainable component.

Each component module listed in ``_TRAIN_MODULES`` defines
``register_train(subparsers)`` adding its own ``crowdes train <component>``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
from typing import Any

__all__ = ["register"]

_TRAIN_MODULES: tuple[str, ...] = (
    "crowdes.training.simulator",
    "crowdes.training.emitter",
    "crowdes.training.all",
    "crowdes.training.smoothing",
    "crowdes.training.appearance",
)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("train", help="train a model component")
    tsub = p.add_subparsers(dest="component", metavar="COMPONENT", parser_class=type(p))
    for mod in _TRAIN_MODULES:
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).register_train(tsub)
