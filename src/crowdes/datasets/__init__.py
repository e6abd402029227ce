"""Real crowd datasets: ETH/UCY, SDD, GCS and Edinburgh as ``Scene`` + ``CrowdScenario``.

Every reader returns a :class:`Recording` whose tracks are in world metres
at the native frame rate, with the scene's walkable / semantic maps aligned
to the video frame. Files are read from a data root (``data_dir`` or
``$CROWDES_DATA``), never copied. See docs/datasets.md.

This package imports without torch.
"""

from crowdes.datasets._common import DOWNLOAD, Recording, resolve_data_dir
from crowdes.datasets._ethucy import (
    ETH_UCY,
    UCY_ROW_SHIFT,
    read_obsmat,
    read_vsp,
    rowcol_to_colrow,
)
from crowdes.datasets._maps import ETHUCY_MAPS
from crowdes.datasets._registry import available, load
from crowdes.datasets._splits import BENCHMARKS, ETH_UCY_TEST, Split, benchmark_split

__all__ = [
    "BENCHMARKS",
    "DOWNLOAD",
    "ETHUCY_MAPS",
    "ETH_UCY",
    "ETH_UCY_TEST",
    "UCY_ROW_SHIFT",
    "Recording",
    "Split",
    "available",
    "benchmark_split",
    "load",
    "read_obsmat",
    "read_vsp",
    "resolve_data_dir",
    "rowcol_to_colrow",
]
