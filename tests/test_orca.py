"""SE-ORCA baseline: ORCA rollout rules, surface emitter, window loop."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from crowdes import AgentParams, AgentType, CrowdScenario
from crowdes.baselines import OrcaParams, OrcaSimulator, SEOrca, SurfaceEmitter, orca_available
from crowdes.navmesh import NavMesh
from crowdes.scene import Scene

needs_orca = pytest.mark.skipif(not orca_available(), reason="optional extra 'orca' (pyrvo) not installed")


def test_baselines_and_surface_emitter_fit_import_no_torch() -> None:
    code = (
        "import sys\n"
        "import numpy as np\n"
        "import crowdes.baselines\n"
        "from crowdes import CrowdScenario\n"
        "from crowdes.baselines import SurfaceEmitter\n"
        "sc = CrowdScenario.from_arrays([0, 0, 1, 1], [0, 1, 0, 1], [0.0, 0.2, 1.0, 1.0], [0.0] * 4, fps=5.0)\n"
        "em = SurfaceEmitter.fit([sc])\n"
        "assert em.paces[0].size == 2\n"
        "assert 'torch' not in sys.modules, sorted(m for m in sys.modules if m.startswith('torch'))[:3]\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr[-2000:]


@needs_orca
def test_head_on_agents_avoid_each_other_and_arrive(block_scene: Scene, block_nav: NavMesh) -> None:
    agents = [
        AgentParams(pace=1.2, start_time=0.0, start=(2.0, 2.0), end=(18.0, 2.0), agent_id=0),
        AgentParams(pace=1.2, start_time=0.0, start=(18.0, 2.05), end=(2.0, 2.05), agent_id=1),
    ]
    out = OrcaSimulator().simulate(agents, block_scene, block_nav, n_frames=200)
    a, b = (t for t in out.agents())
    common = np.intersect1d(a.frames, b.frames)
    pa = a.xy[np.isin(a.frames, common)]
    pb = b.xy[np.isin(b.frames, common)]
    assert np.linalg.norm(pa - pb, axis=1).min() > 0.7  # radii 0.4 + 0.4 (ORCA keeps ~ 2r)
    for t, p in ((a, agents[0]), (b, agents[1])):
        assert np.linalg.norm(t.xy[-1] - np.array(p.end)) < 0.2  # arrived (0.1 m) and removed
        assert t.frames[-1] < 199
        speed = np.linalg.norm(np.diff(t.xy, axis=0), axis=1) * 5.0
        assert speed.max() <= p.pace + 1e-3  # max speed = pace
    assert block_nav.contains(out.xy).all()


@needs_orca
def test_detour_around_the_block_and_lifecycle(block_scene: Scene, block_nav: NavMesh) -> None:
    agents = [
        AgentParams(pace=1.0, start_time=0.0, start=(6.0, 5.0), end=(14.0, 5.0), agent_id=0),  # behind block
        AgentParams(pace=1.0, start_time=3.0, start=(5.0, 8.0), end=(5.0, 8.0), agent_id=1),  # stands
        AgentParams(agent_type=AgentType.VEHICLE, pace=2.0, start_time=1.0, start=(1.0, 9.0),
                    end=(19.0, 9.0), agent_id=2),
    ]
    sim = OrcaSimulator(OrcaParams(stall_s=5.0, min_lifetime_s=8.0))
    out = sim.simulate(agents, block_scene, block_nav, n_frames=300)
    tr = {t.agent_id: t for t in out.agents()}
    assert tr[0].xy[-1, 0] > 13.5  # went around the obstacle
    assert block_nav.contains(out.xy).all()
    assert tr[1].frames[0] == 15 and tr[1].frames.size <= 8 * 5 + 6  # enters at 3 s; removed
    assert tr[2].frames[0] == 5
    # deterministic
    out2 = OrcaSimulator(OrcaParams(stall_s=5.0, min_lifetime_s=8.0)).simulate(agents, block_scene, block_nav, n_frames=300)
    np.testing.assert_array_equal(out.x, out2.x)


@needs_orca
def test_surface_emitter_statistics_and_samples(block_nav: NavMesh) -> None:
    sc = CrowdScenario.from_arrays(
        [0, 0, 0, 1, 1, 1], [0, 1, 2, 1, 2, 3], [0, 1, 2, 0, 0.5, 1.0], [0, 0, 0, 1, 1, 1],
        agent_type=[0, 0, 0, 1, 1, 1], fps=5.0,
    )
    em = SurfaceEmitter.fit([sc])
    assert sorted(em.population.tolist()) == [1, 1, 2, 2]
    np.testing.assert_allclose(em.type_probs, [0.5, 0.5, 0.0])
    np.testing.assert_allclose(em.paces[0], [5.0])
    ag = em.sample_window(block_nav, 50, start_frame=100, seed=0)
    assert len(ag) == 50
    st = np.array([a.start_time for a in ag])
    assert (st >= 20.0).all() and (st < 30.0).all()
    assert block_nav.contains(np.array([a.start for a in ag])).all()
    assert {a.agent_type for a in ag} <= {AgentType.PEDESTRIAN, AgentType.RIDER}
    assert ag[0] == em.sample_window(block_nav, 50, start_frame=100, seed=0)[0]


@needs_orca
def test_se_orca_window_loop(block_scene: Scene, block_nav: NavMesh) -> None:
    em = SurfaceEmitter(paces={0: np.array([1.0, 1.3])}, type_probs=[1, 0, 0], population=np.array([6]))
    out = SEOrca(em).generate(block_scene, block_nav, n_frames=150, seed=0)
    assert out.frame.min() >= 0 and out.frame.max() <= 149
    counts = np.bincount(out.frame, minlength=150)
    assert 1 <= counts[-50:].mean() <= 6.5  # the target population is kept, not exceeded
    again = SEOrca(em).generate(block_scene, block_nav, n_frames=150, seed=0)
    np.testing.assert_array_equal(out.x, again.x)
