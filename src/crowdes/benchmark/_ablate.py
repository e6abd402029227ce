"""The paper's ablation tables (Tables 2-4): each variant trained (or reused) and benchmarked.

A variant is the full model with one component switched off by a flag of the
real code path (recorded in its checkpoint's ``config.json``):

=========  =========================  ==================================================
table      variant                    what changes (the flag)
=========  =========================  ==================================================
emitter    ``no_diffusion``           the VAE baseline's emitter (``--backbone vae``)
emitter    ``no_population_sampling`` ``layout_net.population_sampling = false``: N_P is
                                      P's rounded mean every window (a regression)
emitter    ``no_layout_condition``    ``--no-layout-condition``: M_A / M_P zeroed in the
                                      denoiser's condition, no M_A proposals or guidance
emitter    ``no_collectivity``        ``--no-collectivity``: each agent attends to itself
simulator  ``no_layout_condition``    ``--no-layout-condition``: the map crop zeroed
simulator  ``no_navmesh``             ``--no-navmesh``: frames towards the goal in a
                                      straight line (training and rollout)
simulator  ``no_social``              ``--no-social``: no neighbour tracks
simulator  ``no_state_switching``     ``state_switching = false``: an agent keeps the state
                                      of its first segment
states     ``B1`` .. ``B32``          ``--states B``
=========  =========================  ==================================================

Emitter variants use the split's simulator, simulator variants the split's
emitter; ``full`` is the split's own model (``ROOT/SPLIT/{emitter,simulator}``).
Checkpoints: ``ROOT/SPLIT/ablations/TABLE/VARIANT`` (``no_diffusion`` =
``ROOT/SPLIT/emitter_vae``, the VAE baseline's; ``B8`` = the split's simulator,
B = 8 being the default). The trained emitter variants reuse the split
emitter's layout net (``--layout-from``) and train only the agent model, with
the full model's budget; the two variants whose flag acts at inference only
(``no_population_sampling``, ``no_state_switching``) are the full checkpoint
with the flag set (training with the flag gives the same weights). Results are
cached per variant in ``ROOT/SPLIT/ablations/TABLE/results.json`` (the full
model's, shared by the tables, in ``ROOT/SPLIT/ablations/full_results.json``),
keyed by trials, seed and fps: a second run trains and evaluates nothing.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crowdes.benchmark._checkpoints import (
    EMITTER_STEPS,
    SIMULATOR_STEPS,
    VAE_DIR,
    load_split_model,
    train_component,
    training_commands,
)
from crowdes.benchmark._protocol import benchmark_models
from crowdes.errors import ValidationError

__all__ = ["ABLATION_TABLES", "PAPER_ABLATIONS", "Variant", "ablation_variants", "format_ablation", "run_ablation"]

ABLATION_TABLES: dict[str, tuple[str, ...]] = {
    "emitter": ("no_diffusion", "no_population_sampling", "no_layout_condition", "no_collectivity"),
    "simulator": ("no_layout_condition", "no_navmesh", "no_social", "no_state_switching"),
    "states": ("B1", "B2", "B4", "B8", "B16", "B32"),
}
"""The variant keys of each ablation table (the JSON keys, besides ``full``)."""

_COLUMNS = {
    "emitter": ("density", "frequency", "coverage", "population"),
    "simulator": ("kinematics", "dtw", "diversity", "collision"),
    "states": ("density", "frequency", "coverage", "population", "kinematics", "dtw", "diversity", "collision"),
}
_TITLES = {
    "no_diffusion": "w/o Diffusion model", "no_population_sampling": "w/o Population sampling",
    "no_layout_condition": "w/o Spatial layout condition", "no_collectivity": "w/o Collectivity transformer",
    "no_navmesh": "w/o Navigation mesh", "no_social": "w/o Social interaction",
    "no_state_switching": "w/o State-switching", "full": "CrowdES",
    **{f"B{b}": f"B = {b}" for b in (1, 2, 4, 8, 16, 32)},
}

PAPER_ABLATIONS: dict[str, dict[str, tuple[float, ...]]] = {
    "emitter": {  # SDD, Table 2: Dens., Freq., Cov., Pop.
        "no_diffusion": (0.052, 0.052, 0.047, 0.678), "no_population_sampling": (0.051, 0.042, 0.040, 0.565),
        "no_layout_condition": (0.039, 0.039, 0.037, 0.486), "no_collectivity": (0.039, 0.037, 0.033, 0.478),
        "full": (0.038, 0.033, 0.030, 0.463),
    },
    "simulator": {  # SDD, Table 3: Kinem., DTW, Div., Col.
        "no_layout_condition": (0.671, 6.703, 0.350, 1.554), "no_navmesh": (0.619, 6.658, 0.348, 0.602),
        "no_social": (0.709, 6.937, 0.334, 2.709), "no_state_switching": (0.706, 6.351, 0.343, 1.714),
        "full": (0.650, 6.352, 0.354, 0.411),
    },
    "states": {  # SDD, Table 4: the eight metrics
        "B1": (0.041, 0.038, 0.035, 0.513, 0.706, 6.351, 0.343, 1.735),
        "B2": (0.039, 0.035, 0.032, 0.486, 0.667, 6.256, 0.352, 1.030),
        "B4": (0.038, 0.033, 0.031, 0.464, 0.656, 6.236, 0.349, 0.825),
        "B8": (0.038, 0.033, 0.030, 0.463, 0.650, 6.352, 0.354, 0.411),
        "B16": (0.038, 0.033, 0.031, 0.464, 0.656, 6.236, 0.353, 0.333),
        "B32": (0.039, 0.035, 0.032, 0.476, 0.674, 6.225, 0.357, 0.497),
    },
}
"""The paper's numbers (SDD) of Tables 2-4, in :data:`_COLUMNS` order."""


@dataclass(frozen=True)
class Variant:
    """One ablation row.

    Attributes:
        table: ``"emitter"``, ``"simulator"`` or ``"states"``.
        key: The variant key (:data:`ABLATION_TABLES`).
        component: The checkpoint that changes: ``"emitter"`` or ``"simulator"``.
        flags: The flags added to the documented training command.
        settings: Emitter ``TrainSettings`` overrides (trained emitter variants).
        net: ``SimulatorNetConfig`` overrides (trained simulator variants).
        derive: Config updates applied to the full checkpoint instead of training
            (inference-only flags), as ``{config section: {field: value}}``.
        shared: The checkpoint is a shared one (``emitter_vae``, the split's simulator).
    """

    table: str
    key: str
    component: str
    flags: tuple[str, ...]
    settings: dict[str, Any] = field(default_factory=dict)
    net: dict[str, Any] = field(default_factory=dict)
    derive: dict[str, dict[str, Any]] = field(default_factory=dict)
    shared: str = ""

    def path(self, root: Path, split: str) -> Path:
        """The variant's checkpoint directory under the checkpoint root."""
        if self.shared:
            return root / split / self.shared
        return root / split / "ablations" / self.table / self.key

    def command(self, root: Path, split: str, data_dir: Any, device: str = "cpu") -> str:
        """The command line that makes the checkpoint (or how it is derived from the full one)."""
        base = training_commands(split, root, data_dir, device)[0 if self.component == "emitter" else 1]
        full = str(root / split / self.component)
        if self.derive:
            sets = "; ".join(f"{sec}.{k} = {v}" for sec, kv in self.derive.items() for k, v in kv.items())
            return f"copy of {full} with config.json {sets} (an inference-time flag)"
        base[base.index("--out") + 1] = str(self.path(root, split))
        extra = list(self.flags)
        if self.component == "emitter":
            extra += ["--layout-from", str(root / split / "emitter")]
        return "crowdes " + " ".join([*base, *extra])


def ablation_variants(table: str) -> list[Variant]:
    """The variants of one ablation table (in the paper's row order).

    Raises:
        ValidationError: an unknown table.
    """
    if table not in ABLATION_TABLES:
        raise ValidationError(f"unknown ablation table {table!r}; expected one of {', '.join(ABLATION_TABLES)}")
    if table == "emitter":
        return [
            Variant("emitter", "no_diffusion", "emitter", ("--backbone", "vae"), {"backbone": "vae"}, shared=VAE_DIR),
            Variant("emitter", "no_population_sampling", "emitter", ("--no-population-sampling",),
                    derive={"layout_net": {"population_sampling": False}}),
            Variant("emitter", "no_layout_condition", "emitter", ("--no-layout-condition",),
                    {"layout_condition": False}),
            Variant("emitter", "no_collectivity", "emitter", ("--no-collectivity",), {"collectivity": False}),
        ]
    if table == "simulator":
        return [
            Variant("simulator", "no_layout_condition", "simulator", ("--no-layout-condition",),
                    net={"layout_condition": False}),
            Variant("simulator", "no_navmesh", "simulator", ("--no-navmesh",), net={"navmesh_guidance": False}),
            Variant("simulator", "no_social", "simulator", ("--no-social",), net={"social": False}),
            Variant("simulator", "no_state_switching", "simulator", ("--no-state-switching",),
                    derive={"config": {"state_switching": False}}),
        ]
    return [Variant("states", f"B{b}", "simulator", ("--states", str(b)), net={"n_states": b},
                    shared="simulator" if b == 8 else "") for b in (1, 2, 4, 8, 16, 32)]


def _derive(src: Path, dst: Path, updates: dict[str, dict[str, Any]]) -> None:
    """Copy checkpoint ``src`` to ``dst`` with ``config.json`` sections updated."""
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp)
    cfg = json.loads((tmp / "config.json").read_text(encoding="utf-8"))
    for sec, kv in updates.items():
        cfg[sec].update(kv)
    cfg["ablation"] = {"derived_from": str(src), "updates": updates}
    (tmp / "config.json").write_text(json.dumps(cfg, indent=1), encoding="utf-8")
    shutil.rmtree(dst, ignore_errors=True)
    tmp.rename(dst)


def _ensure(v: Variant, root: Path, split: str, *, data_dir: Any, device: str, steps: dict[str, int] | None,
            say: Callable[[str], None]) -> bool:
    """Make the variant's checkpoint when missing; True when it was made now."""
    out = v.path(root, split)
    if (out / "config.json").is_file():
        return False
    say(f"  making {v.table}/{v.key}: {v.command(root, split, data_dir, device)}")
    if v.derive:
        _derive(root / split / v.component, out, v.derive)
        return True
    budget = None
    if steps:
        budget = {k: n for k, n in steps.items()
                  if (k == "max_steps") == (v.component == "simulator")}
    tmp = out.with_name(out.name + ".tmp")  # a killed run leaves no half-written checkpoint
    shutil.rmtree(tmp, ignore_errors=True)
    train_component(v.component, split, tmp, data_dir=data_dir, device=device, log=say, settings=v.settings,
                    layout_from=root / split / "emitter" if v.component == "emitter" else None, net=v.net,
                    steps=budget)
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return True


def _model(v: Variant | None, root: Path, split: str, device: str) -> Any:
    """The CrowdES model of a variant (``None``: the full model)."""
    from crowdes.emitter import Emitter
    from crowdes.pipeline import CrowdES
    from crowdes.simulator import Simulator

    dirs = {c: root / split / c for c in ("emitter", "simulator")}
    if v is not None:
        dirs[v.component] = v.path(root, split)
    return CrowdES(Emitter.from_pretrained(dirs["emitter"]), Simulator.from_pretrained(dirs["simulator"])).to(device)


def run_ablation(
    table: str,
    split: str,
    *,
    data_dir: str | Path | None,
    checkpoints: str | Path,
    trials: int = 20,
    seed: int = 0,
    device: str = "cpu",
    fps: float | None = None,
    steps: dict[str, int] | None = None,
    only: tuple[str, ...] | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Train (or reuse) every variant of ``table`` on ``split`` and benchmark it with the full model.

    Args:
        table: ``"emitter"``, ``"simulator"`` or ``"states"``.
        split: Benchmark split name.
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        checkpoints: Checkpoint root (the full model in ``ROOT/SPLIT``, trained when missing).
        trials: Seeded trials per test recording.
        seed: First trial seed.
        device: Torch device.
        fps: Comparison rate (None: the benchmark's default).
        steps: Smaller training budgets (tests): ``max_steps`` (simulator),
            ``diffusion_steps`` / ``layout_steps`` (emitter). Checkpoints made
            with them are cached like the others: use a fresh root.
        only: Run only these variants, in this order (then ``full``); default all, in the paper's order.
        log: Receives progress lines (stderr when None).

    Returns:
        ``{"full": {metric: mean}, VARIANT: {...}, ..., "std": {...}, "protocol": {...}}``
        with ``protocol["commands"]`` (how each checkpoint is made) and
        ``protocol["trained"]`` (the checkpoints made by this call).
    """
    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    variants = ablation_variants(table)
    if only is not None:
        bad = sorted(set(only) - {v.key for v in variants})
        if bad:
            raise ValidationError(f"unknown {table} variant(s) {', '.join(bad)}; expected {', '.join(ABLATION_TABLES[table])}")
        by_key = {v.key: v for v in variants}
        variants = [by_key[k] for k in dict.fromkeys(only)]  # in the order given
    if trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {trials}")
    root = Path(checkpoints)
    load_split_model(split, root, data_dir=data_dir, device=device, log=say)  # the full model, trained if missing
    proto_key = f"trials={trials},seed={seed},fps={fps}"
    rows: list[tuple[str, Variant | None]] = [(v.key, v) for v in variants] + [("full", None)]
    out: dict[str, Any] = {}
    std: dict[str, Any] = {}
    trained: list[str] = []
    for i, (key, v) in enumerate(rows, 1):
        t0 = time.perf_counter()
        if v is not None and _ensure(v, root, split, data_dir=data_dir, device=device, steps=steps, say=say):
            trained.append(key)
        # the full model's result (B8 of the states table is the full model) is shared by the tables
        is_full = v is None or v.shared == "simulator"
        cache_path = root / split / "ablations" / ("full_results.json" if is_full else f"{table}/results.json")
        ckey = "full" if is_full else key
        cache = json.loads(cache_path.read_text(encoding="utf-8")) if cache_path.is_file() else {}
        hit = cache.get(proto_key, {}).get(ckey)
        if hit is None or key in trained:
            say(f"[ablate {table} {split}] {i}/{len(rows)} {key}: benchmark, {trials} trials")
            res = benchmark_models(split, {key: _model(v, root, split, device)}, data_dir=data_dir, trials=trials,
                                   seed=seed, fps=fps, log=say)
            hit = {"mean": res[key], "std": res["std"][key]}
            cache.setdefault(proto_key, {})[ckey] = hit
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            cache_path.write_text(json.dumps(cache, indent=1), encoding="utf-8")
        else:
            say(f"[ablate {table} {split}] {i}/{len(rows)} {key}: cached result ({proto_key})")
        out[key], std[key] = hit["mean"], hit["std"]
        say(f"[ablate {table} {split}] {i}/{len(rows)} {key} done ({time.perf_counter() - t0:.0f} s)")
    out["std"] = std
    out["protocol"] = {
        "table": table, "split": split, "trials": trials, "seed": seed, "fps": fps or "default",
        "simulator_steps": SIMULATOR_STEPS if not steps else steps.get("max_steps", SIMULATOR_STEPS),
        # the budget the full emitter was trained with (checkpoints made before 0.7.0: 1000 steps)
        "emitter_steps": _trained_steps(root / split / "emitter",
                                        EMITTER_STEPS if not steps else steps.get("diffusion_steps", EMITTER_STEPS)),
        "commands": {v.key: v.command(root, split, data_dir, device) for v in variants},
        "trained": trained,
    }
    return out


def _trained_steps(emitter_dir: Path, default: int) -> int:
    """The agent-model steps recorded in an emitter checkpoint's ``config.json`` (``default`` if none)."""
    try:
        cfg = json.loads((emitter_dir / "config.json").read_text(encoding="utf-8"))
        return int(cfg["training"]["settings"]["diffusion_steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return default


def format_ablation(table: str, split: str, res: dict[str, Any], *, paper: bool = True) -> str:
    """The table in the paper's layout: one row per variant, then ``full`` (CrowdES), our numbers
    with the paper's (SDD) beside them when ``paper``.

    >>> r = {"full": {"density": 0.01, "frequency": 0.02, "coverage": 0.03, "population": 0.4}}
    >>> print(format_ablation("emitter", "sdd", r, paper=False).splitlines()[2])
    | CrowdES | full | 0.010 | 0.020 | 0.030 | 0.400 |
    """
    from crowdes.metrics import METRIC_TITLES

    cols = _COLUMNS[table]
    head = " | ".join(METRIC_TITLES[c] for c in cols)
    lines = [f"| {table} ablation ({split}) | key | {head} |", "|---|---|" + "---|" * len(cols)]
    for key in (*ABLATION_TABLES[table], "full"):
        if key not in res:
            continue
        cells = []
        for j, c in enumerate(cols):
            ours = f"{res[key][c]:.3f}"
            ref = PAPER_ABLATIONS[table].get(key if key != "full" or table != "states" else "B8")
            cells.append(f"{ours} ({ref[j]:.3f})" if paper and ref is not None else ours)
        lines.append(f"| {_TITLES[key]} | {key} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
