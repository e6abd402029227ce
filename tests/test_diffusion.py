"""Noise schedule, sampling loop and denoiser network of the emitter."""

from __future__ import annotations

import pytest
import torch

from crowdes.errors import ValidationError
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.scheduler import (
    AgentDiffusionPipeline,
    DDIMScheduler,
    DPMSolverMultistepScheduler,
    SchedulerConfig,
)

SMALL = DenoiserConfig(d_model=32, n_heads=4, n_layers=2, cond_channels=12)


def _net(seed: int = 0) -> AgentDenoiser:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        net = AgentDenoiser(SMALL)
        # the output layer starts at zero: randomise it so that outputs depend on the inputs
        torch.nn.init.normal_(net.out.weight, std=0.5)
    return net.eval()


def _inputs(b: int = 2, n: int = 6, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    cond = torch.rand((b, 12, 32, 32), generator=g)
    x = torch.randn((b, n, 7), generator=g)
    t = torch.randint(0, 50, (b,), generator=g)
    glob = torch.randn((b, 4), generator=g)
    return cond, x, t, glob


_PADDED = torch.tensor([[1, 1, 1, 0, 0, 0], [1, 1, 1, 1, 1, 1]], dtype=torch.bool)
"""(2, 6) agent mask for :func:`_inputs`: window 0 has 3 real agents and 3 padded slots."""


def test_schedule_properties() -> None:
    s = DDIMScheduler()
    ab = s.alphas_cumprod
    assert ab.shape == (50,)
    assert torch.all(ab[1:] < ab[:-1])
    assert ab[0] > 0.99 and ab[-1] < 1e-3
    assert s.set_timesteps(50).tolist() == list(range(49, -1, -1))
    assert s.set_timesteps(10).tolist() == [49, 44, 39, 34, 29, 24, 19, 14, 9, 4]
    lin = DDIMScheduler(SchedulerConfig(beta_schedule="linear"))
    assert torch.all(lin.betas[1:] > lin.betas[:-1])
    for bad in (0, 51, 2.5, True):
        with pytest.raises(ValidationError):
            s.set_timesteps(bad)  # type: ignore[arg-type]


def test_add_noise_matches_forward_process() -> None:
    s = DDIMScheduler()
    x0 = torch.randn(4, 3, 7, dtype=torch.float64)
    noise = torch.randn(4, 3, 7, dtype=torch.float64)
    t = torch.tensor([0, 10, 30, 49])
    xt = s.add_noise(x0, noise, t)
    for i, ti in enumerate(t.tolist()):
        ab = s.alphas_cumprod[ti]
        assert torch.allclose(xt[i], ab.sqrt() * x0[i] + (1 - ab).sqrt() * noise[i])


class _Oracle(torch.nn.Module):
    """Predicts the exact noise for a known clean sample x0: DDIM must then return x0."""

    def __init__(self, x0: torch.Tensor, sched: DDIMScheduler) -> None:
        super().__init__()
        self.x0, self.sched = x0, sched
        self.config = DenoiserConfig()

    def encode_condition(self, cond: torch.Tensor) -> torch.Tensor:
        return cond  # unused by the oracle

    def prepare(self, mask, cond, anchor):  # type: ignore[no-untyped-def]
        return None

    def time_terms(self, t, glob):  # type: ignore[no-untyped-def]
        return list(t)  # (S, B) -> S rows of (B,) timesteps

    def denoise(self, x, prep, t):  # type: ignore[no-untyped-def]
        ab = self.sched.alphas_cumprod[t].to(x.dtype).view(-1, 1, 1)
        return (x - ab.sqrt() * self.x0) / (1 - ab).sqrt()


@pytest.mark.parametrize("steps", [50, 20, 10, 5, 1])
def test_ddim_loop_recovers_clean_sample_with_oracle(steps: int) -> None:
    sched = DDIMScheduler(SchedulerConfig(clip_sample=None))
    x0 = torch.randn(2, 5, 7)
    mask = torch.ones(2, 5, dtype=torch.bool)
    pipe = AgentDiffusionPipeline(_Oracle(x0, sched), sched)
    out = pipe(torch.zeros(2, 1), torch.zeros(2, 4), mask, num_inference_steps=steps,
               generator=torch.Generator().manual_seed(0))
    assert torch.allclose(out, x0, atol=1e-3)


@pytest.mark.parametrize("steps", [45, 20, 5, 4, 1])
def test_dpm_solver_recovers_clean_sample_with_oracle(steps: int) -> None:
    sched = DPMSolverMultistepScheduler(SchedulerConfig(clip_sample=None))
    x0 = torch.randn(2, 5, 7)
    pipe = AgentDiffusionPipeline(_Oracle(x0, sched), sched)
    out = pipe(torch.zeros(2, 1), torch.zeros(2, 4), torch.ones(2, 5, dtype=torch.bool), num_inference_steps=steps,
               generator=torch.Generator().manual_seed(0))
    assert torch.allclose(out, x0, atol=1e-4)


def test_dpm_solver_schedule_and_errors() -> None:
    s = DPMSolverMultistepScheduler()
    ab = s.alphas_cumprod
    t0 = s.start_timestep
    assert ab[t0] / (1 - ab[t0]) >= 0.02 > ab[t0 + 1] / (1 - ab[t0 + 1])
    assert s.set_timesteps(5).tolist() == [44, 35, 26, 17, 8]
    for bad in (0, t0 + 2, 2.5, True):
        with pytest.raises(ValidationError):
            s.set_timesteps(bad)  # type: ignore[arg-type]
    s.set_timesteps(3)
    x = torch.randn(1, 2, 7)
    with pytest.raises(ValidationError, match="eta"):
        s.step(x, 44, x, eta=0.5)
    with pytest.raises(ValidationError, match="order"):
        s.step(x, 30, x)


def _gaussian_eps(x: torch.Tensor, t: int, ab: torch.Tensor, mu: float, sd: float) -> torch.Tensor:
    """Exact noise prediction E[eps | x_t] for data x0 ~ N(mu, sd^2)."""
    a, sg = float(ab[t]) ** 0.5, (1.0 - float(ab[t])) ** 0.5
    x0 = mu + sd**2 * a * (x - a * mu) / (a * a * sd**2 + sg * sg)
    return (x - a * x0) / sg


def test_dpm_solver_is_more_accurate_than_ddim_on_the_same_grid() -> None:
    """Gaussian data: the probability-flow ODE has a closed form, x_t = alpha mu + (alpha^2 sd^2 +
    sigma^2)^(1/2) z. Up to the last timestep (the final jump to sigma = 0 returns x0 in both), the
    second-order solver's error is far below DDIM's on the same grid and shrinks with the steps."""
    mu, sd = 1.5, 0.3
    cfg = SchedulerConfig(clip_sample=None)
    x_start = torch.randn(1, 64, 7, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    errs: dict[tuple[str, int], float] = {}
    for steps in (4, 8, 16):
        for name, sched in (("dpm", DPMSolverMultistepScheduler(cfg)), ("ddim", DDIMScheduler(cfg))):
            grid = DPMSolverMultistepScheduler(cfg).set_timesteps(steps)
            if name == "dpm":
                sched.set_timesteps(steps)
            else:
                sched.timesteps = grid
            ab = sched.alphas_cumprod.tolist()

            def scale(t: int) -> float:
                return (ab[t] * sd**2 + 1.0 - ab[t]) ** 0.5  # noqa: B023

            z = (x_start - ab[int(grid[0])] ** 0.5 * mu) / scale(int(grid[0]))
            x = x_start
            for t in grid[:-1].tolist():
                x, _ = sched.step(_gaussian_eps(x, t, sched.alphas_cumprod, mu, sd), t, x)
            t_last = int(grid[-1])
            errs[name, steps] = float((x - (ab[t_last] ** 0.5 * mu + scale(t_last) * z)).abs().max())
    assert errs["dpm", 4] < errs["ddim", 4]
    assert errs["dpm", 8] < 0.25 * errs["ddim", 8] and errs["dpm", 16] < 0.25 * errs["ddim", 16]
    assert errs["dpm", 16] < errs["dpm", 8] < 0.5 * errs["dpm", 4]


def test_ddpm_ancestral_sampling_with_oracle_is_close() -> None:
    sched = DDIMScheduler(SchedulerConfig(clip_sample=None))
    x0 = torch.randn(1, 4, 7)
    pipe = AgentDiffusionPipeline(_Oracle(x0, sched), sched)
    out = pipe(torch.zeros(1, 1), torch.zeros(1, 4), torch.ones(1, 4, dtype=torch.bool),
               num_inference_steps=50, eta=1.0, generator=torch.Generator().manual_seed(1))
    assert torch.allclose(out, x0, atol=1e-3)


def test_denoiser_shapes_and_padding_zero() -> None:
    net = _net()
    cond, x, t, glob = _inputs()
    mask = _PADDED.clone()
    with torch.no_grad():
        tok = net.encode_condition(cond)
        eps = net(x, t, mask, tok, glob)
    assert tok.tokens.shape == (2, 64, 32)  # (32 / 4)^2 tokens
    assert eps.shape == x.shape
    assert torch.all(eps[0, 3:] == 0)
    assert torch.isfinite(eps).all()
    assert eps[0, :3].abs().sum() > 0


def test_padded_agents_cannot_influence_real_ones() -> None:
    net = _net()
    cond, x, t, glob = _inputs()
    mask = torch.tensor([[1, 1, 0, 0, 0, 0], [1, 1, 1, 1, 0, 0]], dtype=torch.bool)
    with torch.no_grad():
        tok = net.encode_condition(cond)
        a = net(x, t, mask, tok, glob)
        x2 = x.clone()
        x2[~mask] = torch.randn(int((~mask).sum()), 7) * 100.0
        b = net(x2, t, mask, tok, glob)
        # a real agent does influence the others (self-attention is active)
        x3 = x.clone()
        x3[0, 1] += 3.0
        c = net(x3, t, mask, tok, glob)
    assert torch.equal(a[mask], b[mask])
    assert not torch.allclose(a[0, 0], c[0, 0])
    # the same holds when the padded set is evaluated alone (batch of one, no padding)
    with torch.no_grad():
        alone = net(x[:1, :2], t[:1], mask[:1, :2], tok._replace(tokens=tok.tokens[:1], features=tok.features[:1],
                                                                maps=tok.maps[:1]), glob[:1])
    assert torch.allclose(alone[0], a[0, :2], atol=1e-5)


def test_denoiser_is_permutation_equivariant_and_conditioned() -> None:
    net = _net()
    cond, x, t, glob = _inputs(b=1, n=5)
    mask = torch.ones(1, 5, dtype=torch.bool)
    perm = torch.tensor([3, 0, 4, 1, 2])
    with torch.no_grad():
        tok = net.encode_condition(cond)
        a = net(x, t, mask, tok, glob)
        b = net(x[:, perm], t, mask, tok, glob)
        c = net(x, t, mask, net.encode_condition(torch.rand_like(cond)), glob)
        d = net(x, (t + 20) % 50, mask, tok, glob)
    assert torch.allclose(a[:, perm], b, atol=1e-5)
    assert not torch.allclose(a, c, atol=1e-4)
    assert not torch.allclose(a, d, atol=1e-4)


def test_all_padded_window_is_finite() -> None:
    net = _net()
    cond, x, t, glob = _inputs(b=1, n=3)
    with torch.no_grad():
        out = net(x, t, torch.zeros(1, 3, dtype=torch.bool), net.encode_condition(cond), glob)
    assert torch.equal(out, torch.zeros_like(out))


def test_pipeline_determinism_with_generator() -> None:
    net = _net()
    pipe = AgentDiffusionPipeline(net, DDIMScheduler())
    cond, _, _, glob = _inputs(b=1)
    mask = torch.ones(1, 4, dtype=torch.bool)
    a = pipe(cond, glob, mask, num_inference_steps=5, generator=torch.Generator().manual_seed(3))
    b = pipe(cond, glob, mask, num_inference_steps=5, generator=torch.Generator().manual_seed(3))
    c = pipe(cond, glob, mask, num_inference_steps=5, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_cached_condition_gives_the_same_noise_prediction() -> None:
    """The sampling loop's cached cross-attention keys/values change nothing but the speed."""
    net = _net()
    cond, x, t, glob = _inputs()
    mask = _PADDED.clone()
    with torch.no_grad():
        tok = net.encode_condition(cond)
        a = net(x, t, mask, tok, glob)
        b = net(x, t, mask, net.cache_condition(tok), glob)
    assert torch.allclose(a, b, atol=1e-6)
    assert torch.all(b[0, 3:] == 0)


def test_pipeline_num_samples_shares_the_condition() -> None:
    net = _net()
    pipe = AgentDiffusionPipeline(net, DDIMScheduler())
    cond, _, _, glob = _inputs(b=1)
    mask = torch.ones(1, 4, dtype=torch.bool)
    one = pipe(cond, glob, mask, num_inference_steps=5, generator=torch.Generator().manual_seed(3))
    many = pipe(cond, glob, mask, num_inference_steps=5, generator=torch.Generator().manual_seed(3), num_samples=3)
    assert one.shape == (1, 4, 7) and many.shape == (3, 4, 7)
    assert not torch.allclose(many[1], many[2])


def test_start_anchor_is_an_input_of_the_denoiser() -> None:
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = AgentDenoiser(SMALL.model_copy(update={"start_anchor": True}))
        torch.nn.init.normal_(net.out.weight, std=0.5)
    net.eval()
    cond, x, t, glob = _inputs()
    mask = _PADDED.clone()
    anc = torch.randn(2, 6, 2, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        tok = net.encode_condition(cond)
        a = net(x, t, mask, tok, glob, anchor=anc)
        b = net(x, t, mask, tok, glob, anchor=anc + 1.0)
        anc2 = anc.clone()
        anc2[0, 3:] = 50.0  # padded agents' proposals are never read
        c = net(x, t, mask, tok, glob, anchor=anc2)
        with pytest.raises(ValueError, match="anchor"):
            net(x, t, mask, tok, glob)
    assert not torch.allclose(a, b)
    assert torch.equal(a[mask], c[mask]) and torch.all(a[0, 3:] == 0)
    pipe = AgentDiffusionPipeline(net, DDIMScheduler())
    out = pipe(cond[:1], glob[:1], torch.ones(1, 4, dtype=torch.bool), num_inference_steps=3,
               generator=torch.Generator().manual_seed(0), num_samples=2, anchor=torch.zeros(2, 4, 2))
    assert out.shape == (2, 4, 7) and torch.isfinite(out).all()


def test_prepared_sampling_path_matches_forward_and_shares_the_condition() -> None:
    """The sampling loop's hoisted terms (prepare / time_terms / denoise) and k samples sharing one
    condition (no repeated condition tensors) give forward's numbers."""
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = AgentDenoiser(SMALL.model_copy(update={"start_anchor": True}))
        torch.nn.init.normal_(net.out.weight, std=0.5)
    net.eval()
    g = torch.Generator().manual_seed(2)
    cond = torch.rand((1, 12, 32, 32), generator=g)
    x = torch.randn((3, 5, 7), generator=g)
    glob = torch.randn((1, 4), generator=g).expand(3, -1)
    anc = torch.randn((3, 5, 2), generator=g)
    ts = torch.tensor([40, 25, 3])
    for mask in (torch.ones(3, 5, dtype=torch.bool), torch.rand((3, 5), generator=g) > 0.4):
        with torch.no_grad():
            enc = net.encode_condition(cond)
            rep = enc._replace(tokens=enc.tokens.expand(3, -1, -1), features=enc.features.expand(3, -1, -1, -1),
                               maps=enc.maps.expand(3, -1, -1, -1))
            prep = net.prepare(mask, enc, anc)
            assert prep.group == 3
            terms = net.time_terms(ts[:, None].expand(-1, 3), glob)
            for t, tt in zip(ts.tolist(), terms, strict=True):
                ref = net(x, torch.full((3,), t), mask, rep, glob, anchor=anc)
                out = net.denoise(x, prep, tt)
                assert torch.allclose(out, ref, atol=1e-5)
                assert torch.all(out[~mask] == 0)


def test_training_after_inference_mode_sampling() -> None:
    """Cached constants made under inference_mode must not break a later backward pass (generate, then train)."""
    net = AgentDenoiser(DenoiserConfig(d_model=16, n_layers=1))
    maps = torch.zeros(1, net.config.cond_channels, 24, 24)  # a map size no other test uses: fresh cache entry
    with torch.inference_mode():
        net.encode_condition(maps)
    eps = net(torch.zeros(1, 3, net.config.agent_dim), torch.tensor([3]), torch.ones(1, 3, dtype=torch.bool),
              net.encode_condition(maps), torch.zeros(1, net.config.global_dim))
    eps.sum().backward()
    assert net.out.weight.grad is not None
