"""Many scenarios at once (layer 5): batch generation and evaluation on a process pool, Ray or Dask.

* :class:`GenerationSpec` -- one ``CrowdES.generate`` call and its output's name; the keys of one
  line of a JSON-lines spec file (:func:`read_specs`, :func:`write_specs`); :func:`specs_from_grid`
  for the scenes x seeds x controls sweep.
* :func:`generate_many` -- every spec as one single-threaded task, the model loaded once per worker,
  one Parquet file per spec (``OUT/scene=S/seed=N/NAME.parquet``) and ``OUT/manifest.jsonl``;
  deterministic, resumable, fault-isolated.
* :class:`EvaluationPair` / :func:`read_pairs` / :func:`evaluate_many` -- the eight metrics over many
  (generated, reference) pairs, one table.

Engines: ``"local"`` (``concurrent.futures`` process pool, forkserver), ``"ray"`` (Ray tasks; the
``crowdes[ray]`` extra), ``"dask"`` (``dask.distributed`` futures; ``crowdes[dask]``). See docs/scale.md.
"""

from __future__ import annotations

from crowdes.batch._api import EVALUATION_COLUMNS, evaluate_many, generate_many
from crowdes.batch._engines import ENGINES
from crowdes.batch._manifest import MANIFEST_NAME, BatchResult, TaskRecord, read_manifest
from crowdes.batch._pairs import EvaluationPair, read_pairs
from crowdes.batch._spec import GenerationSpec, read_specs, specs_from_grid, write_specs
from crowdes.batch._task import batch_metadata, pin_threads

__all__ = [
    "ENGINES",
    "EVALUATION_COLUMNS",
    "MANIFEST_NAME",
    "BatchResult",
    "EvaluationPair",
    "GenerationSpec",
    "TaskRecord",
    "batch_metadata",
    "evaluate_many",
    "generate_many",
    "pin_threads",
    "read_manifest",
    "read_pairs",
    "read_specs",
    "specs_from_grid",
    "write_specs",
]
