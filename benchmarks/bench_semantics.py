"""Semantics benchmark: do generated agents walk and appear on the ground classes real people use?

Per semantic class (sidewalk, road, grass, tree; ``building`` = positions off the walkable map, which
only the real tracks have), the share of all walking (track rows) and of the starts (agents appearing
inside the run), averaged over recordings:

1. the SDD test videos: the real video against the SDD split's checkpoint, with the per-class
   walking preference off (``EmitterConfig.class_min_ratio = 0``, the paper) and on, the
   preference fitted on the SDD *training* videos (``crowdes.emitter.fit_class_walk_ratio``);
   generated runs last ``min(video, --duration)`` seconds, ``--seeds`` seeds;
2. the built-in campus with the default model (whose preference is that same fit), off and on,
   ``--campus-duration`` seconds, and heatmaps of both (``--heatmaps DIR``).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_semantics.py --checkpoints CKPT --data-dir ../shared/data \\
        [--seeds 1] [--duration 120] [--campus-duration 600] [--heatmaps docs/images]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
import torch

from crowdes import CrowdES, CrowdScenario, Scene
from crowdes.benchmark import load_split_model
from crowdes.datasets import benchmark_split
from crowdes.emitter import fit_class_walk_ratio
from crowdes.scene import SemanticClass
from crowdes.scenes import load

SHOWN = (SemanticClass.SIDEWALK, SemanticClass.ROAD, SemanticClass.GRASS, SemanticClass.TREE, SemanticClass.BUILDING)


def class_shares(tracks: CrowdScenario, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(7,) shares of the track rows and (7,) of the starts (agents not present at the first frame) per class."""
    assert scene.semantic is not None
    px = scene.world_to_pixels(np.column_stack([tracks.x, tracks.y]))
    c = np.clip(np.rint(px[:, 0]).astype(int), 0, scene.width - 1)
    r = np.clip(np.rint(px[:, 1]).astype(int), 0, scene.height - 1)
    lab = scene.semantic[r, c].astype(np.int64)
    first, _ = tracks.agent_bounds
    inner = tracks.frame[first] > tracks.frame.min()
    return (np.bincount(lab, minlength=7) / max(lab.size, 1),
            np.bincount(lab[first[inner]], minlength=7) / max(int(inner.sum()), 1))


def generate(model: CrowdES, scene: Scene, duration: float, seeds: int, *, on: bool) -> tuple[np.ndarray, ...]:
    em = model.emitter
    em.config = em.config.model_copy(update={"class_min_ratio": 0.5 if on else 0.0})
    out = []
    for seed in range(seeds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            g = model.generate(scene, duration, seed=seed, progress=False)
        out.append(class_shares(g, scene))
    return tuple(np.mean([o[i] for o in out], axis=0) for i in range(2))


def fmt(v: np.ndarray) -> str:
    return " / ".join(f"{100 * v[c]:.1f}" for c in SHOWN)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", type=Path, required=True)
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data"))
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--campus-duration", type=float, default=600.0)
    ap.add_argument("--heatmaps", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    sp = benchmark_split("sdd", data_dir=args.data_dir)
    ratio = fit_class_walk_ratio(sp.train)
    print("class_walk_ratio (SDD training videos):", ", ".join(f"{c.name.lower()} {ratio[c]:.3f}" for c in SHOWN[:4]))
    model = load_split_model("sdd", args.checkpoints, data_dir=args.data_dir, device="cpu", train_missing=False)
    model.emitter.config = model.emitter.config.model_copy(update={"class_walk_ratio": ratio})
    rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"real": [], "off": [], "on": []}
    for rec in sp.test:
        if not rec.scene.semantics_known:
            continue
        rows["real"].append(class_shares(rec.tracks, rec.scene))
        dur = min(rec.tracks.n_frames / rec.native_fps, args.duration)
        rows["off"].append(generate(model, rec.scene, dur, args.seeds, on=False))
        rows["on"].append(generate(model, rec.scene, dur, args.seeds, on=True))
        print(f"  {rec.name}: walking real {fmt(rows['real'][-1][0])} | off {fmt(rows['off'][-1][0])} | "
              f"on {fmt(rows['on'][-1][0])}", flush=True)
    names = " / ".join(c.name.lower() for c in SHOWN)
    print(f"\nSDD test videos ({len(rows['real'])}), shares in % ({names}):\n")
    print("| | walking | starts | walking, walkable classes only | starts, walkable classes only |")
    print("|---|---|---|---|---|")
    for k, v in rows.items():
        w, s = np.mean([x[0] for x in v], axis=0), np.mean([x[1] for x in v], axis=0)
        wn, sn = w / max(1 - w[0], 1e-9), s / max(1 - s[0], 1e-9)
        wn[0] = sn[0] = 0.0
        print(f"| {k} | {fmt(w)} | {fmt(s)} | {fmt(wn)} | {fmt(sn)} |")
    campus = CrowdES.from_pretrained("default")
    sc = load("campus")
    assert sc.semantic is not None and sc.walkable is not None
    area = np.bincount(sc.semantic[sc.walkable], minlength=7) / sc.walkable.sum()
    print(f"\ncampus (default model, {args.campus_duration:g} s, seed 0); walkable area {fmt(area)}\n")
    print("| preference | walking | starts |")
    print("|---|---|---|")
    for on in (False, True):
        em = campus.emitter
        em.config = em.config.model_copy(update={"class_min_ratio": 0.5 if on else 0.0})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            g = campus.generate("campus", args.campus_duration, seed=0, progress=False)
        w, s = class_shares(g, sc)
        print(f"| {'on (default)' if on else 'off (paper)'} | {fmt(w)} | {fmt(s)} |", flush=True)
        if args.heatmaps is not None:
            from crowdes.render import save_heatmap

            args.heatmaps.mkdir(parents=True, exist_ok=True)
            save_heatmap(g, sc, args.heatmaps / f"campus_heatmap_{'classes_on' if on else 'classes_off'}.png")


if __name__ == "__main__":
    main()
