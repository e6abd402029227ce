"""Generate a crowd, edit its agents, simulate exactly those agents again.

    python examples/edit_agents.py [--duration 20] [--out-dir .]

Every generated scenario keeps its agents' parameters (``crowd.params``: type,
pace, start time, start, end, group). Edit them and simulate them with no
emitter: ``Controls(population=0, agents=...)``. The same from the command line::

    crowdes generate --duration 20 --out crowd.csv --params-out agents.json
    # edit agents.json (any text editor, or crowdes.io.load_params / save_params)
    crowdes generate --duration 20 --out edited.csv --agents agents.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crowdes import Controls, CrowdES
from crowdes.io import load_params, save_params


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds")
    ap.add_argument("--out-dir", default=".")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = CrowdES.from_pretrained()

    crowd = model.generate("campus", args.duration, seed=0, progress=False)
    save_params(crowd.params, out / "agents.json")  # the file `crowdes generate --params-out` writes

    agents = load_params(out / "agents.json")
    first = agents[0]
    edited = [a.model_copy(update={"pace": a.pace * 0.5}) for a in agents]  # everyone at half pace
    edited[0] = edited[0].model_copy(update={"end": agents[-1].end})  # the first goes where the last went
    again = model.generate("campus", args.duration, Controls(population=0, agents=tuple(edited)), seed=0,
                           progress=False)

    ids = [a.agent_id for a in edited if a.agent_id is not None]  # the file keeps every agent's id
    print(f"generated {crowd.n_agents} agents; re-simulated {again.n_agents} edited agents "
          f"(ids kept: {sorted(again.params) == sorted(ids)})")
    slow = sum(again.params[i].pace for i in ids) / len(ids)
    fast = sum(crowd.params[i].pace for i in ids) / len(ids)
    print(f"mean pace {fast:.2f} -> {slow:.2f} m/s")
    print(f"agent {first.agent_id} now ends at ({edited[0].end[0]:.1f}, {edited[0].end[1]:.1f}) m")


if __name__ == "__main__":
    main()
