"""``CrowdES``: scene map in, endless controllable crowd out.

The facade alternates the learned :class:`~crowdes.emitter.Emitter` and
:class:`~crowdes.simulator.Simulator` window by window (T_w = 50 frames = 10 s
at 5 fps), as the paper's generation loop does:

1. **warm-up**: window 0 gets half the sampled population and is simulated
   but discarded, so that frame 0 of the output already shows a crowd in
   motion (paper, "a simple trick");
2. every following window: the emitter places the new agents on the
   timeline (type, pace, appearance time, start, goal; conditioned on where
   the current agents are), the user's :class:`~crowdes.params.Controls`
   edit them (:class:`ControlPolicy`), and the simulator walks everyone
   through the window.

Modules: ``_facade`` (:class:`CrowdES`: checkpoints, ``generate``, ``rollout``,
``stream``), ``_run`` (:class:`GenerationRun`: one run's state), ``_controls``
(:class:`ControlPolicy`), ``_rollout`` (:class:`Rollout`: post-processing),
``_stream`` (:class:`CrowdStream`, :class:`CrowdWindow`).

Times: the output's frame 0 is the end of the warm-up window; every
:class:`~crowdes.params.AgentParams` (``Controls.agents``, ``add_agents``,
the result's ``params``) is in output time.
"""

from crowdes.pipeline._controls import ControlPolicy
from crowdes.pipeline._facade import PIPELINE_VERSION, CrowdES
from crowdes.pipeline._rollout import Rollout
from crowdes.pipeline._run import GenerationRun
from crowdes.pipeline._stream import CrowdStream, CrowdWindow
from crowdes.scenes import resolve_scene

__all__ = [
    "PIPELINE_VERSION",
    "ControlPolicy",
    "CrowdES",
    "CrowdStream",
    "CrowdWindow",
    "GenerationRun",
    "Rollout",
    "resolve_scene",
]
