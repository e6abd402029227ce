"""An endless crowd inside your own loop (a game, a robot simulator), closed-loop.

    python examples/streaming_loop.py [--steps 30]

``CrowdES.stream`` yields short chunks forever with flat memory. Between
chunks, tell it where your robot is: crowd agents treat it as a neighbour.
You can also add and remove crowd agents on the fly.
"""

from __future__ import annotations

import argparse

import numpy as np

from crowdes import AgentParams, Controls, CrowdES


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="chunks of 1 s to run")
    args = ap.parse_args(argv)
    model = CrowdES.from_pretrained()
    crowd = model.stream("campus", Controls(population=15), seed=0, chunk_frames=5)  # 5 frames = 1 s

    robot = np.array([20.0, 22.0])  # metres; drives east across the plaza at 0.8 m/s
    velocity = np.array([0.8, 0.0])
    for step in range(args.steps):
        crowd.set_external(robot[None], velocities=velocity[None])
        window = next(crowd)  # 1 s of crowd around the robot
        robot = robot + velocity * window.n_frames / window.fps
        d = np.linalg.norm(window.positions - robot, axis=1) if window.agent_ids.size else np.array([np.inf])
        if step == 5:  # a visitor walks in from the west gate
            crowd.add_agents([AgentParams(pace=1.3, start_time=0.0, start=(1.0, 28.5), end=(62.0, 37.0))])
        if step == 20 and window.agent_ids.size:  # and someone is taken out of the simulation
            crowd.remove_agents(window.agent_ids[:1].tolist())
        if step % 5 == 0:
            print(f"t={window.start_frame / window.fps:5.1f} s: {window.agent_ids.size:2d} agents, "
                  f"+{len(window.arrivals)} / -{len(window.departures)}, closest to robot {d.min():.2f} m")


if __name__ == "__main__":
    main()
