"""The benchmark's train/test splits (paper + REFERENCE_NOTES), built from what is present."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict

from crowdes.datasets._common import Recording, resolve_data_dir
from crowdes.datasets._ethucy import ETH_UCY
from crowdes.datasets._registry import available, load
from crowdes.errors import DatasetError

__all__ = ["BENCHMARKS", "ETH_UCY_TEST", "Split", "benchmark_split"]

#: Leave-one-out test recordings of the five ETH/UCY benchmarks.
ETH_UCY_TEST: dict[str, tuple[str, ...]] = {
    "eth": ("seq_eth",),
    "hotel": ("seq_hotel",),
    "univ": ("students001", "students003"),
    "zara1": ("crowds_zara01",),
    "zara2": ("crowds_zara02",),
}

#: Benchmark names accepted by :func:`benchmark_split`.
BENCHMARKS: tuple[str, ...] = ("eth", "hotel", "univ", "zara1", "zara2", "sdd", "gcs", "edin")


class Split(BaseModel):
    """Train and test recordings of one benchmark.

    Attributes:
        name: Benchmark name (``eth``, ..., ``edin``).
        train: Training recordings.
        test: Test recordings (each is one test scene of the benchmark).
        missing: Recordings of the paper's split that are not in the data
            (``"test:<name>"`` or ``"train:<name>"``), or a note on what is missing.
        notes: How the split was made where it departs from the paper.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    name: str
    train: tuple[Recording, ...]
    test: tuple[Recording, ...]
    missing: tuple[str, ...] = ()
    notes: str = ""

    @property
    def train_names(self) -> tuple[str, ...]:
        """Names of the training recordings."""
        return tuple(r.name for r in self.train)

    @property
    def test_names(self) -> tuple[str, ...]:
        """Names of the test recordings."""
        return tuple(r.name for r in self.test)


_SPLITTERS: dict[str, object] = {}


def benchmark_split(name: str, data_dir: str | Path | None = None) -> Split:
    """The train/test split of a benchmark, as in the paper, from the data present.

    * ``eth, hotel, univ, zara1, zara2``: ETH/UCY leave-one-out; UNIV =
      students001 + students003; crowds_zara03 and uni_examples train only.
    * ``sdd``: the paper's 17 test videos that have raw annotations here; all
      other SDD videos present train; absent ones are listed in ``missing``.
    * ``gcs``: first 80 % of time train, last 20 % test.
    * ``edin``: test = the latest day present, train = the others; with a
      single day, its first 80 % of time train and the last 20 % test.

    Raises:
        DatasetError: unknown benchmark, or no test recording is present.
    """
    key = name.lower()
    root = resolve_data_dir(data_dir)
    if key in ETH_UCY_TEST:
        test_names = ETH_UCY_TEST[key]
        present = set(available(root))
        missing = tuple(
            f"{'test' if n in test_names else 'train'}:{n}" for n in ETH_UCY if n not in present
        )
        test = tuple(load(n, root) for n in test_names if n in present)
        if not test:
            raise DatasetError(f"benchmark {name!r}: none of its test recordings {test_names} is present under {root}")
        train = tuple(load(n, root) for n in ETH_UCY if n not in test_names and n in present)
        return Split(name=key, train=train, test=test, missing=missing,
                     notes="ETH/UCY leave-one-out (whole recordings)")
    splitter = _SPLITTERS.get(key)
    if splitter is None:
        raise DatasetError(f"unknown benchmark {name!r}; known: {', '.join(BENCHMARKS)}")
    return splitter(root)  # type: ignore[operator,no-any-return]


def register_splitter(name: str, fn: object) -> None:
    """Register the split builder of a non-ETH/UCY benchmark."""
    _SPLITTERS[name] = fn
