"""The benchmark's crowd-realism metrics on your own tracks (no torch needed for this part).

    python examples/metrics_on_your_tracks.py [--duration 60]

Here two generated crowds stand in for "your simulator's output" and "the
reference"; with real recordings, read them with ``CrowdScenario.from_csv``
(or ``crowdes.datasets.load``) and call ``evaluate`` the same way, or run
``crowdes evaluate generated.csv reference.csv --scene scene.json``.
"""

from __future__ import annotations

import argparse

from crowdes import Controls, CrowdES, scenes
from crowdes.metrics import evaluate


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds")
    args = ap.parse_args(argv)
    scene = scenes.load("campus")
    model = CrowdES.from_pretrained()
    mine = model.generate(scene, args.duration, Controls(population=10), seed=1, progress=False)
    reference = model.generate(scene, args.duration, Controls(population=10), seed=2, progress=False)
    # both are world-metre tracks at 5 fps; the scene gives the 10 x 10 quadrats over the image
    report = evaluate(mine, reference, scene=scene)
    for key, value in report.to_dict().items():
        print(f"{key:>20}: {value:.4f}")


if __name__ == "__main__":
    main()
