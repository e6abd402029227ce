"""Optional dependencies of the file formats (the ``io`` extra)."""

from __future__ import annotations

import importlib
from types import ModuleType

from crowdes.errors import CrowdESError

__all__ = ["MissingDependencyError", "require"]


class MissingDependencyError(CrowdESError, ImportError):
    """A format needs a package that is not installed (names the package and the pip command)."""


def require(module: str, what: str, package: str | None = None) -> ModuleType:
    """``importlib.import_module(module)``, or one line naming ``pip install "crowdes[io]"``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        pkg = package or module.split(".")[0]
        raise MissingDependencyError(
            f"{what} needs the {pkg} package, which is not installed: pip install \"crowdes[io]\""
        ) from None
