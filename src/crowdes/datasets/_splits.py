"""The benchmark's train/test splits (paper + REFERENCE_NOTES), built from what is present."""

from __future__ import annotations

from pathlib import Path

from pydantic import ConfigDict

from crowdes._model import Record
from crowdes.datasets._common import Recording, annotated_span, resolve_data_dir
from crowdes.datasets._edinburgh import edin_days, edin_shared_map
from crowdes.datasets._ethucy import ETH_UCY
from crowdes.datasets._registry import available, load
from crowdes.datasets._sdd import SDD_TEST, sdd_present, sdd_videos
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


class Split(Record):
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

    def at_fps(self, fps: float) -> Split:
        """The same split with every recording resampled (:meth:`Recording.at_fps`)."""
        return self.model_copy(update={
            "train": tuple(r.at_fps(fps) for r in self.train),
            "test": tuple(r.at_fps(fps) for r in self.test),
        })


def benchmark_split(name: str, data_dir: str | Path | None = None) -> Split:
    """The train/test split of a benchmark, as in the paper, from the data present.

    * ``eth, hotel, univ, zara1, zara2``: ETH/UCY leave-one-out; UNIV =
      students001 + students003; crowds_zara03 and uni_examples train only.
    * ``sdd``: the paper's 17 test videos that have raw annotations here; all
      other SDD videos present train; absent ones are listed in ``missing``.
    * ``gcs``: first 80 % of the annotated time train, last 20 % test (the files run
      ~13 min past the annotation, the paper's 1.11 h: :func:`annotated_span`).
    * ``edin``: test = the latest day present, train = the others, every day
      on the map of the training days' tracks; with a single day, its first
      80 % of time train and the last 20 % test (the map: the first 80 %).
    * A test recording's map never comes from its own tracks: ETH/UCY and
      SDD use map files, GCS and a single EDIN day the training part's tracks.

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
    if key == "sdd":
        return _sdd_split(root)
    if key == "gcs":
        rec = load("gcs", root)
        a0, a1 = annotated_span(rec.tracks.frame, fps=rec.tracks.fps)
        return _time_split("gcs", rec.slice_frames(a0, a1), 0.8,
                           notes=f"GCS: first 80 % of the annotated time (frames {a0}-{a1} of "
                           f"{rec.tracks.n_frames}) train, last 20 % test")
    if key == "edin":
        return _edin_split(root)
    raise DatasetError(f"unknown benchmark {name!r}; known: {', '.join(BENCHMARKS)}")


def _sdd_split(root: Path) -> Split:
    present = set(sdd_present(root))
    every = sdd_videos(root) or tuple(sorted(present | set(SDD_TEST)))
    test = tuple(load(n, root) for n in SDD_TEST if n in present)
    if not test:
        raise DatasetError(f"benchmark 'sdd': none of the 17 test videos has annotations under {root / 'sdd'}")
    train = tuple(load(n, root) for n in every if n in present and n not in SDD_TEST)
    missing = tuple(
        [f"test:{n}" for n in SDD_TEST if n not in present]
        + [f"train:{n}" for n in every if n not in present and n not in SDD_TEST]
    )
    return Split(
        name="sdd", train=train, test=test, missing=missing,
        notes=f"SDD: {len(test)} of the paper's 17 test videos have raw annotations here; "
        "every other annotated video trains",
    )


def _time_split(name: str, rec: Recording, frac: float, *, notes: str) -> Split:
    length = rec.scene.length if rec.scene.length is not None else rec.tracks.n_frames
    cut = int(frac * length)  # train: frames [0, cut), test: [cut, length)
    train = rec.slice_frames(0, cut, name=f"{rec.name}_train")
    test = rec.slice_frames(cut, length, name=f"{rec.name}_test")
    return Split(name=name, train=(train,), test=(test,), notes=notes)


def _edin_split(root: Path) -> Split:
    days = edin_days(root)
    if not days:
        raise DatasetError(
            f"benchmark 'edin': no edinburgh/annotations/tracks.<day>.txt under {root}"
        )
    missing = ("test:December days of the paper (not in the data; the latest day present tests)",)
    if len(days) == 1:
        s = _time_split("edin", load(days[0], root), 0.8,
                        notes=f"EDIN: only {days[0]} is present: its first 80 % of time train, last 20 % test")
        return s.model_copy(update={"missing": missing})
    order = sorted(days, key=_day_key)
    train = tuple(load(d, root) for d in order[:-1])
    # the test day's own tracks must not shape its map: every day gets the training days' map
    return Split(
        name="edin", train=edin_shared_map(train, train), test=edin_shared_map(train, (load(order[-1], root),)),
        missing=missing, notes="EDIN: test = the latest day present, train = the other days; the walkable map "
        "of every day is built from the training days' tracks",
    )


_MONTHS = {m: i for i, m in enumerate(
    ("jan", "feb", "mar", "apr", "may", "jun", "jul", "aug", "sep", "oct", "nov", "dec"), start=1)}


def _day_key(name: str) -> tuple[int, int, str]:
    """Sort key of ``edin_01Jul``-style names: (month, day); unknown forms last."""
    tag = name[len("edin_"):]
    day, mon = tag[:2], tag[2:5].lower()
    if day.isdigit() and mon in _MONTHS:
        return (_MONTHS[mon], int(day), tag)
    return (99, 0, tag)
