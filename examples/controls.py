"""Controlling the crowd: population over time, where people come from and go, who they are.

    python examples/controls.py [--duration 120]

Every field of ``crowdes.Controls`` is optional: what you leave out, the model
decides.
"""

from __future__ import annotations

import argparse

import numpy as np

from crowdes import AgentParams, AgentType, Controls, CrowdES, scenes


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="seconds")
    args = ap.parse_args(argv)
    model = CrowdES.from_pretrained()
    regions = scenes.regions("campus")  # named polygons in metres: entrances, gates, plaza, ...

    # a class lets out: few people at first, then a rush from the building doors to the gates
    def no_vehicles_on_the_plaza(agents: list[AgentParams]) -> list[AgentParams]:
        return [a for a in agents if a.agent_type != AgentType.VEHICLE]

    controls = Controls(
        population_schedule=[(0, 5), (args.duration / 2, 5), (args.duration * 0.75, 30)],  # agents
        spawn_region=regions["entrances"],
        destination_region=regions["gates"],
        type_mix={"pedestrian": 0.85, "rider": 0.15},  # shares
        pace_scale=1.1,  # everyone is in a hurry
        group_size_probs=(0.5, 0.4, 0.1),  # per group: half walk alone, 40 % in pairs, 10 % in threes
        agents=[AgentParams(pace=1.0, start_time=5.0, start=(1.0, 28.5), end=(62.0, 37.0), agent_id=10_000)],
        on_emit=no_vehicles_on_the_plaza,
        seed=7,
    )
    crowd = model.generate("campus", args.duration, controls, progress=False)
    counts = np.bincount(crowd.frame, minlength=crowd.n_frames)
    half = len(counts) // 2
    print(f"first half: {counts[:half].mean():.1f} agents, last quarter: {counts[3 * len(counts) // 4:].mean():.1f}")
    types = np.bincount([int(p.agent_type) for p in crowd.params.values()], minlength=3)
    print(f"types (pedestrian, rider, vehicle): {types.tolist()}")
    groups = [p.group_id for p in crowd.params.values() if p.group_id is not None]
    print(f"{len(groups)} of {len(crowd.params)} agents walk in {len(set(groups))} groups")
    visitor = crowd.params[10_000]
    print(f"the explicit visitor: start {visitor.start} m at {visitor.start_time:g} s -> {visitor.end} m")


if __name__ == "__main__":
    main()
