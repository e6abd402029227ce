"""Speed of the learned simulator's rollout, against ORCA on the same agents.

Runs both on the ground-truth agents of one ETH/UCY test recording and prints
agent-frames per second and the ratio learned / ORCA (same machine, same run).
Also times one training step of the default network (batch 512). ``--generate``
instead times the simulator inside ``CrowdES.generate`` (issue 7's ETH/UCY-scale
case: campus, ``Controls(population=20)``, 5 fps, shipped default model) and
prints its CPU seconds per hour of crowd.

    python benchmarks/bench_simulator.py --data-dir ../shared/data [--checkpoint DIR] [--recording crowds_zara01]
    python benchmarks/bench_simulator.py --generate [--duration 600] [--repeats 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def bench_generate(duration: float, repeats: int) -> None:
    """CPU time of ``Simulator.step`` and of the whole ``generate`` per hour of crowd (campus, population 20)."""
    from crowdes import Controls, CrowdES, scenes

    model = CrowdES.from_pretrained()
    scene = scenes.load("campus")
    sim = model.simulator
    spent = [0.0]
    step = sim.step

    def timed(*a: object, **k: object) -> None:
        c0 = time.process_time()
        step(*a, **k)  # type: ignore[arg-type]
        spent[0] += time.process_time() - c0

    sim.step = timed  # type: ignore[method-assign]
    model.generate(scene, 10, Controls(population=5), seed=0, progress=False)  # warm-up (numba, caches)
    per_hour = 3600.0 / duration
    for _ in range(repeats):
        spent[0] = 0.0
        c0 = time.process_time()
        out = model.generate(scene, duration, Controls(population=20), seed=0, progress=False)
        total = time.process_time() - c0
        print(f"generate {duration:g} s (campus, population 20, {out.n_agents} agents): simulator CPU "
              f"{spent[0] * per_hour:.2f} s per hour, generate CPU {total * per_hour:.2f} s per hour "
              f"(target: simulator <= 6 s, generate <= 10 s)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--generate", action="store_true", help="time the simulator inside CrowdES.generate")
    ap.add_argument("--duration", type=float, default=600.0, help="--generate: seconds of crowd")
    ap.add_argument("--repeats", type=int, default=2, help="--generate: runs")
    ap.add_argument("--data-dir", default=None)
    ap.add_argument("--recording", default="crowds_zara01")
    ap.add_argument("--checkpoint", default=None, help="trained simulator (default: random weights)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.generate:
        bench_generate(args.duration, args.repeats)
        return
    if args.data_dir is None:
        ap.error("--data-dir is required (unless --generate)")

    from crowdes.baselines import OrcaSimulator, orca_available
    from crowdes.datasets import load
    from crowdes.models.simulator_net import SimBatch, SimulatorNet, SimulatorNetConfig
    from crowdes.navmesh import NavMesh
    from crowdes.scenario import agent_params_from_tracks
    from crowdes.simulator import Simulator, fit_states

    rec = load(args.recording, data_dir=args.data_dir).at_fps(5.0)
    scene = rec.scene
    nav = NavMesh.from_mask(scene.walkable, homography=scene.homography)
    agents = list(agent_params_from_tracks(rec.tracks).values())
    n = rec.tracks.n_frames
    if args.checkpoint:
        sim = Simulator.from_pretrained(args.checkpoint)
    else:
        cfg = SimulatorNetConfig()
        rng = np.random.default_rng(0)
        anchors = np.cumsum(np.tile([[0.1, 0.0]], (cfg.future, 1)), axis=0)[None] * rng.uniform(0.5, 1.5, (8, 1, 1))
        with torch.random.fork_rng():
            torch.manual_seed(0)
            net = SimulatorNet(cfg, anchors=anchors, state_centres=fit_states(rng.normal(size=(100, 40)), 8, seed=0))
        sim = Simulator(net)
    sim.simulate(agents[:5], scene, nav, n_frames=30, generator=torch.Generator().manual_seed(0))  # warm-up
    rate_sim = 0.0
    for align in (False, True):
        run = Simulator(sim.net, rules=sim.rules.model_copy(update={"phase_align": align}))
        t0, c0 = time.perf_counter(), time.process_time()
        out = run.simulate(agents, scene, nav, n_frames=n, generator=torch.Generator().manual_seed(0))
        t_sim, c_sim = time.perf_counter() - t0, time.process_time() - c0
        rate_sim = rate_sim or out.n_rows / t_sim
        print(f"learned simulator (phase_align={align}): {out.n_rows} agent-frames in {t_sim:.2f} s "
              f"(CPU {c_sim:.2f} s) = {out.n_rows / t_sim:,.0f} agent-frames/s")
    if orca_available():
        orca = OrcaSimulator()
        t0 = time.perf_counter()
        o = orca.simulate(agents, scene, nav, n_frames=n)
        t_orca = time.perf_counter() - t0
        rate_orca = o.n_rows / t_orca
        print(f"ORCA (pyrvo):      {o.n_rows} agent-frames in {t_orca:.2f} s = {rate_orca:,.0f} agent-frames/s")
        print(f"ratio learned / ORCA throughput: {rate_sim / rate_orca:.2f}")
    # one training step at batch 512 (random inputs of the right shapes)
    net = sim.net.train()
    c = net.config
    b = 512
    g = torch.Generator().manual_seed(0)
    batch = SimBatch(
        hist=torch.randn(b, c.history, 2, generator=g), hist_mask=torch.ones(b, c.history),
        nbr=torch.randn(b, c.n_neighbours, c.history, 2, generator=g), nbr_mask=torch.ones(b, c.n_neighbours, c.history),
        agent=torch.randn(b, 8, generator=g), maps=torch.rand(b, 11, c.map_grid, c.map_grid, generator=g),
        prev_state=torch.randint(0, c.n_states + 1, (b,), generator=g), scale=torch.rand(b, generator=g) + 0.5,
    )
    st = torch.randint(0, c.n_states, (b,), generator=g)
    fut = torch.randn(b, c.future, 2, generator=g)
    opt = torch.optim.AdamW(net.parameters())
    times = []
    for _ in range(6):
        t0 = time.perf_counter()
        lo, pr = net(batch, st)
        loss = (pr - fut).abs().mean() + torch.nn.functional.cross_entropy(lo, st)
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    print(f"training step (batch {b}, {args.threads} thread(s)): {1000 * np.median(times[1:]):.0f} ms")


if __name__ == "__main__":
    main()
