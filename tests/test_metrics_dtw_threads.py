"""The metrics leave the caller's torch thread count alone (numba's OpenMP layer shares it)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

_PROBE = textwrap.dedent("""
    import torch
    torch.set_num_threads(1)
    from crowdes import CrowdES, scenes
    from crowdes.metrics import evaluate
    model = CrowdES.from_pretrained()
    a, b = (model.generate("campus", 25, {"population": 25}, seed=s, progress=False) for s in (11, 12))
    assert torch.get_num_threads() == 1
    evaluate(a, b, scene=scenes.load("campus", fps=a.fps))
    print(torch.get_num_threads())
""")


def test_evaluate_keeps_the_torch_thread_count() -> None:
    """numba's OpenMP threading layer, launched by the first DTW of a process, set the process's OpenMP
    thread count (torch's too) from 1 to numba's: every later ``generate`` in that process changed in
    its last bits (a batch's bytes then depended on whether the driver had evaluated first)."""
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {"NUMBA_NUM_THREADS": "2", "PATH": "/usr/bin:/bin", "PYTHONPATH": src}
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, timeout=600,
                         check=True).stdout
    assert out.strip().splitlines()[-1] == "1"
