"""The torch runtime of a training command: CPU threads and the device check, in one place."""

from __future__ import annotations

from crowdes.errors import ValidationError

__all__ = ["set_runtime"]


def set_runtime(threads: int | None, device: str) -> None:
    """Set torch's CPU thread count (None: leave it) and check that ``device`` can be used.

    Raises:
        ValidationError: ``device`` is a CUDA device and CUDA is not available.
    """
    import torch

    if threads is not None:
        torch.set_num_threads(threads)
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ValidationError("--device cuda requested but CUDA is not available")
