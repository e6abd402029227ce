"""Render a generated crowd: an animated GIF (agents coloured by type, with trails) and a heatmap.

    python examples/render.py [--duration 30] [--out-dir .]

Needs the ``viz`` extra (``pip install 'crowdes[viz]'``). The same from the
command line::

    crowdes generate --duration 30 --out crowd.csv
    crowdes render crowd.csv --scene campus --out crowd.gif --heatmap heat.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crowdes import CrowdES, scenes
from crowdes.render import save_animation, save_heatmap


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="seconds")
    ap.add_argument("--out-dir", default=".")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene = scenes.load("campus")
    crowd = CrowdES.from_pretrained().generate(scene, args.duration, seed=0, progress=False)
    gif = save_animation(crowd, scene, out / "crowd.gif", trail_s=2.0, scale=1.0)
    png = save_heatmap(crowd, scene, out / "heatmap.png")
    print(f"wrote {gif} ({crowd.n_frames} frames) and {png}")


if __name__ == "__main__":
    main()
