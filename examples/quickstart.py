"""Quick start: one call turns a scene map into a crowd.

    python examples/quickstart.py [--duration 60] [--out crowd.csv]

Uses the model shipped with crowdes and the built-in campus scene: no data,
no network. The CSV has the benchmark's columns (scene, agent_id,
agent_type, frame, x, y) in world metres at 5 fps.
"""

from __future__ import annotations

import argparse

import numpy as np

from crowdes import CrowdES, scenes


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds")
    ap.add_argument("--out", default="crowd.csv")
    args = ap.parse_args(argv)

    model = CrowdES.from_pretrained()  # "default": ships inside the package
    scene = scenes.load("campus")  # 64 m x 44.8 m campus plaza, 7 semantic classes
    crowd = model.generate(scene, args.duration, seed=0, progress=False)
    crowd.to_csv(args.out)

    per_frame = np.bincount(crowd.frame)
    print(f"{crowd.n_agents} agents over {crowd.duration:.0f} s, {per_frame.mean():.1f} in the scene on average")
    first = next(iter(crowd.agents()))
    print(f"agent {first.agent_id}: {first.params}")
    print(f"tracks written to {args.out}")


if __name__ == "__main__":
    main()
