"""Shared fixtures. Tests that need real data read ``../shared`` (or
``$CROWDES_SHARED``) and fail loudly when it is missing."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CROWDES_SHARED", REPO.parent / "shared"))


def _require(path: Path) -> Path:
    if not path.exists():
        pytest.fail(
            f"required shared test data missing: {path} (set CROWDES_SHARED or place ../shared "
            "beside the repository)",
            pytrace=False,
        )
    return path


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    return _require(SHARED)


@pytest.fixture(scope="session")
def golden_dir(shared_dir: Path) -> Path:
    return _require(shared_dir / "golden" / "metrics")


@pytest.fixture(scope="session")
def data_dir(shared_dir: Path) -> Path:
    return _require(shared_dir / "data")


@pytest.fixture(scope="session", autouse=True)
def _one_torch_thread():
    """Tests run tiny batches, two per core under ``pytest -n 2``: one intra-op thread per
    worker is several times faster than torch's default and keeps timings stable on a shared
    CPU. Restored at the end of the session."""
    try:
        import torch
    except ImportError:  # the torch-free layers are tested without it too
        yield
        return
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


BLOCK_MPP = 0.1
"""Metres per pixel of the synthetic block scene."""


def block_mask():  # type: ignore[no-untyped-def]
    """(100, 200) walkable mask: a 20 m x 10 m floor with a 4 m x 2 m block in the middle."""
    import numpy as np

    m = np.ones((100, 200), bool)
    m[40:60, 80:120] = False
    return m


@pytest.fixture(scope="session")
def block_scene():  # type: ignore[no-untyped-def]
    """The synthetic block scene (5 fps), shared by the simulator and ORCA tests."""
    from crowdes.scene import Scene

    return Scene.from_walkable(block_mask(), meters_per_pixel=BLOCK_MPP, fps=5.0, name="synthetic")


@pytest.fixture(scope="session")
def block_nav():  # type: ignore[no-untyped-def]
    """Navmesh of :func:`block_scene`."""
    from crowdes.navmesh import NavMesh

    return NavMesh.from_mask(block_mask(), meters_per_pixel=BLOCK_MPP)
