"""What a metric run will cost, checked before anything is allocated (the memory limit of crowdes._limits)."""

from __future__ import annotations

import numpy as np

from crowdes._limits import check_memory
from crowdes.scenario import CrowdScenario

__all__ = ["check_length", "check_resample", "resampled_rows", "sample_step"]


def sample_step(fps: float) -> int:
    """Frames between the once-per-second samples of the scene-level metrics."""
    return max(1, round(fps))


# bytes per sampled second of the scene-level series (both scenarios: counts, the three
# series, bincounts and the sorted copies of the EMDs)
_BYTES_PER_SAMPLE = 256
# bytes per row of a resampled scenario (five columns and the per-agent pieces)
_BYTES_PER_ROW = 96


def check_length(length: int, fps: float) -> None:
    """Raise before the scene-level series of ``length`` frames are allocated if they are over the memory limit.

    Raises:
        LimitError: naming ``length`` and the limit (``--max-memory`` / ``CROWDES_MAX_MEMORY``).
    """
    n = (length + sample_step(fps) - 1) // sample_step(fps)
    check_memory(float(n) * _BYTES_PER_SAMPLE,
                 f"comparing length {length} frames ({n} sampled seconds at {fps:g} fps)")


def resampled_rows(s: CrowdScenario, fps: float) -> float:
    """Rows :meth:`CrowdScenario.resample` to ``fps`` would make (computed from the agents' spans, no allocation)."""
    if s.n_rows == 0:
        return 0.0
    starts, ends = s.agent_bounds
    ratio = fps / s.fps
    f0 = s.frame[starts].astype(np.float64) * ratio
    f1 = s.frame[ends - 1].astype(np.float64) * ratio
    n = np.floor(f1 + 1e-9) - np.ceil(f0 - 1e-9) + 1
    return float(np.maximum(n, 1.0).sum())


def check_resample(s: CrowdScenario, fps: float, what: str) -> None:
    """Raise if resampling ``s`` to ``fps`` would be over the memory limit (names the rates and the rows).

    Raises:
        LimitError: naming ``what``, both frame rates, the rows and the limit.
    """
    if fps == s.fps:
        return
    n = resampled_rows(s, fps)
    check_memory(n * _BYTES_PER_ROW, f"resampling {what} from {s.fps:g} to {fps:g} fps ({n:.4g} rows)")
