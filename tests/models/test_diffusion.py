"""GaussianDiffusion: schedule, forward-process statistics, antithetic timesteps, DDPM/DDIM on a toy law."""

from __future__ import annotations

import pytest
import torch

from dexgys.models.diffusion import GaussianDiffusion

ATOMS = torch.tensor([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]], dtype=torch.float64)


def _exact_x0(diff: GaussianDiffusion):
    """E[x0 | x_t] for x0 uniform over ATOMS: the exact x0 predictor of that law."""

    def fn(x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = diff.alphas_cumprod.to(x_t)[t][:, None, None]
        atoms = ATOMS.to(x_t)[None]
        logp = -((x_t[:, None] - a.sqrt() * atoms) ** 2).sum(-1) / (2 * (1 - a[..., 0]))
        return (logp.softmax(-1)[..., None] * atoms).sum(1)

    return fn


def test_schedule_matches_the_release() -> None:
    d = GaussianDiffusion()
    assert (
        d.betas.shape == (100,)
        and d.betas[0].item() == pytest.approx(1e-4)
        and d.betas[-1].item() == pytest.approx(0.01)
    )
    assert d.alphas_cumprod[-1].item() == pytest.approx(0.6017, abs=1e-3)  # x_T still carries ~78 % of x0
    assert d.posterior_variance[0].item() == 0.0
    assert "betas" not in d.state_dict()


def test_q_sample_statistics() -> None:
    d = GaussianDiffusion()
    g = torch.Generator().manual_seed(0)
    n = 20000
    x0 = torch.full((n, 3), 0.7)
    t = torch.full((n,), 60, dtype=torch.long)
    xt = d.q_sample(x0, t, torch.randn(n, 3, generator=g))
    a = d.alphas_cumprod[60].item()
    assert xt.mean().item() == pytest.approx(0.7 * a**0.5, abs=0.01)
    assert xt.var().item() == pytest.approx(1 - a, rel=0.03)
    assert torch.equal(d.q_sample(x0[:2], t[:2], torch.zeros(2, 3)), x0[:2] * d.sqrt_alphas_cumprod[60].float())


@pytest.mark.parametrize("batch", [1, 6, 7])
def test_antithetic_pairs(batch: int) -> None:
    d = GaussianDiffusion(steps=100)
    t = d.antithetic_timesteps(batch, torch.Generator().manual_seed(1))
    assert t.shape == (batch,) and t.dtype == torch.long and (t >= 0).all() and (t < 100).all()
    h = (batch + 1) // 2
    assert torch.equal(t[h:], 99 - t[: batch // 2])
    again = d.antithetic_timesteps(batch, torch.Generator().manual_seed(1))
    assert torch.equal(t, again)


def test_posterior_is_consistent() -> None:
    """With the true x0, the DDPM posterior mean is the exact mix of x0 and x_t; at t = 0 it is x0."""
    d = GaussianDiffusion()
    x0, xt = torch.randn(4, 2, dtype=torch.float64), torch.randn(4, 2, dtype=torch.float64)
    mean, var, _ = d.posterior(x0, xt, torch.zeros(4, dtype=torch.long))
    assert torch.allclose(mean, x0) and (var == 0).all()
    eps = d.predict_noise(d.q_sample(x0, torch.full((4,), 30), xt), torch.full((4,), 30), x0)
    assert torch.allclose(eps, xt)


def _check_toy(samples: torch.Tensor, tol: float = 0.05) -> None:
    dist = torch.cdist(samples.double(), ATOMS)
    near, which = dist.min(1)
    assert (near < tol).float().mean() > 0.97
    freq = torch.bincount(which, minlength=4).double() / len(samples)
    assert (freq - 0.25).abs().max() < 0.06


def test_ddpm_reproduces_a_toy_law() -> None:
    d = GaussianDiffusion()
    out = d.ddpm_sample(_exact_x0(d), (2000, 2), torch.Generator().manual_seed(2), dtype=torch.float64)
    _check_toy(out)


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_ddim_reproduces_a_toy_law(eta: float) -> None:
    d = GaussianDiffusion()
    out = d.ddim_sample(
        _exact_x0(d), (2000, 2), steps=20, eta=eta, generator=torch.Generator().manual_seed(3), dtype=torch.float64
    )
    _check_toy(out)


def test_sampling_is_seeded_and_clip_works() -> None:
    d = GaussianDiffusion(steps=20)
    calls = []

    def big(x, t):
        calls.append(int(t[0]))
        return torch.full_like(x, 3.0)

    a = d.ddpm_sample(big, (5, 2), torch.Generator().manual_seed(4), clip_x0=True)
    b = d.ddpm_sample(big, (5, 2), torch.Generator().manual_seed(4), clip_x0=True)
    assert torch.equal(a, b) and calls[:3] == [19, 18, 17] and calls[19] == 0
    assert torch.allclose(a, torch.ones(5, 2))  # the last step returns the clipped x0
    ts = d.ddim_timesteps(5)
    assert ts[0] == 19 and ts[-1] == 0 and len(ts) == 5
    assert torch.allclose(
        d.ddim_sample(big, (5, 2), steps=5, generator=torch.Generator().manual_seed(0)), torch.full((5, 2), 3.0)
    )
    traj = d.ddpm_sample(big, (5, 2), torch.Generator().manual_seed(4), return_trajectory=True)
    assert traj.shape == (21, 5, 2)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        GaussianDiffusion(steps=0)
    with pytest.raises(ValueError):
        GaussianDiffusion(beta_start=0.1, beta_end=0.01)
    with pytest.raises(ValueError):
        GaussianDiffusion(steps=10).ddim_timesteps(11)
