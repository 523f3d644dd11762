"""Gaussian diffusion of DexGYSGrasp's IDGC: linear betas, an x0-predicting network, DDPM and DDIM samplers.

The release's schedule (T = 100, betas 1e-4 -> 0.01) is short: alpha_bar_T is about 0.60, so x_T still holds
~78 % of x0 while sampling starts from N(0, I); this is the release's behaviour and is kept as the default.
All randomness comes from an explicit torch.Generator; noise is drawn on the generator's device and then moved,
so a seeded run gives the same numbers whatever device the model is on.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

DenoiseFn = Callable[[Tensor, Tensor], Tensor]  # (x_t [B, ...], t [B] long) -> predicted x0 [B, ...]


def randn(shape: tuple[int, ...] | torch.Size, generator: torch.Generator | None, like: Tensor) -> Tensor:
    """Standard normal noise of `shape` from `generator` (on its device), on like's device and dtype."""
    dev = generator.device if generator is not None else like.device
    return torch.randn(tuple(shape), generator=generator, device=dev, dtype=like.dtype).to(like.device)


class GaussianDiffusion(nn.Module):
    """The DDPM forward process q(x_t | x0) and its reverse samplers for a network that predicts x0."""

    # Buffers registered in __init__ (float64 [T]); declared so their type is Tensor, not Tensor | Module.
    betas: Tensor
    alphas_cumprod: Tensor
    alphas_cumprod_prev: Tensor
    sqrt_alphas_cumprod: Tensor
    sqrt_one_minus_alphas_cumprod: Tensor
    posterior_variance: Tensor
    posterior_log_variance: Tensor
    posterior_mean_coef_x0: Tensor
    posterior_mean_coef_xt: Tensor

    def __init__(self, steps: int = 100, beta_start: float = 1e-4, beta_end: float = 0.01) -> None:
        super().__init__()
        if steps < 1 or not 0.0 < beta_start <= beta_end < 1.0:
            raise ValueError(
                f"need steps >= 1 and 0 < beta_start <= beta_end < 1, got {steps}, {beta_start}, {beta_end}"
            )
        self.steps = int(steps)
        self.beta_start, self.beta_end = float(beta_start), float(beta_end)
        betas = torch.linspace(beta_start, beta_end, steps, dtype=torch.float64)
        ab = torch.cumprod(1.0 - betas, 0)
        ab_prev = torch.cat([ab.new_ones(1), ab[:-1]])
        var = betas * (1.0 - ab_prev) / (1.0 - ab)
        # Derived from the three numbers above, so not part of a checkpoint (persistent=False).
        for name, value in {
            "betas": betas,
            "alphas_cumprod": ab,
            "alphas_cumprod_prev": ab_prev,
            "sqrt_alphas_cumprod": ab.sqrt(),
            "sqrt_one_minus_alphas_cumprod": (1.0 - ab).sqrt(),
            "posterior_variance": var,
            # Clipped because the variance is 0 at t = 0 and its log would be -inf.
            "posterior_log_variance": var.clamp_min(1e-20).log(),
            "posterior_mean_coef_x0": betas * ab_prev.sqrt() / (1.0 - ab),
            "posterior_mean_coef_xt": (1.0 - ab_prev) * (1.0 - betas).sqrt() / (1.0 - ab),
        }.items():
            self.register_buffer(name, value, persistent=False)

    @staticmethod
    def at_step(buf: Tensor, t: Tensor, x: Tensor) -> Tensor:
        """A per-step schedule value (one of the registered buffers, [T]) at timesteps t [B], shaped
        [B, 1, ...] to broadcast against x, in x's dtype and device."""
        v = buf.to(x.device)[t.to(x.device)].to(x.dtype)
        return v.reshape(v.shape + (1,) * (x.ndim - 1))

    def q_sample(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) noise, for t [B] in [0, T)."""
        a, s = self.at_step(self.sqrt_alphas_cumprod, t, x0), self.at_step(self.sqrt_one_minus_alphas_cumprod, t, x0)
        return a * x0 + s * noise

    def antithetic_timesteps(
        self, batch: int, generator: torch.Generator | None = None, device: torch.device | str | None = None
    ) -> Tensor:
        """t [batch] long: the first ceil(batch/2) uniform in [0, T), the rest T-1-t of the first (release's 'half')."""
        dev = generator.device if generator is not None else device
        first = torch.randint(0, self.steps, ((batch + 1) // 2,), generator=generator, device=dev)
        t = torch.cat([first, self.steps - 1 - first[: batch // 2]])
        return t.to(device) if device is not None else t

    def predict_noise(self, x_t: Tensor, t: Tensor, x0: Tensor) -> Tensor:
        """The noise eps implied by x_t and a predicted x0."""
        a, s = self.at_step(self.sqrt_alphas_cumprod, t, x_t), self.at_step(self.sqrt_one_minus_alphas_cumprod, t, x_t)
        return (x_t - a * x0) / s

    def posterior(self, x0: Tensor, x_t: Tensor, t: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Mean, variance and (clipped) log variance of q(x_{t-1} | x_t, x0)."""
        mean = (
            self.at_step(self.posterior_mean_coef_x0, t, x_t) * x0
            + self.at_step(self.posterior_mean_coef_xt, t, x_t) * x_t
        )
        return mean, self.at_step(self.posterior_variance, t, x_t), self.at_step(self.posterior_log_variance, t, x_t)

    @staticmethod
    def _prior(
        shape: tuple[int, ...],
        generator: torch.Generator | None,
        like: Tensor | None,
        device: torch.device | str | None,
        dtype: torch.dtype | None,
    ) -> Tensor:
        ref = like if like is not None else torch.empty(0, device=device, dtype=dtype or torch.float32)
        return randn(shape, generator, ref)

    @torch.no_grad()
    def ddpm_sample(
        self,
        denoise_fn: DenoiseFn,
        shape: tuple[int, ...],
        generator: torch.Generator | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
        clip_x0: bool = False,
        x_T: Tensor | None = None,
        return_trajectory: bool = False,
    ) -> Tensor:
        """Ancestral DDPM sampling over all T steps from x_T ~ N(0, I); returns x0 [shape] (or [T+1, *shape]).

        `clip_x0` clamps each predicted x0 to [-1, 1] before the posterior step (the release does not; the
        normalised pose can legitimately leave [-1, 1] a little, e.g. translations beyond 0.22 m).
        """
        x = x_T if x_T is not None else self._prior(shape, generator, None, device, dtype)
        traj = [x]
        for i in reversed(range(self.steps)):
            t = torch.full((x.shape[0],), i, dtype=torch.long, device=x.device)
            x0 = denoise_fn(x, t)
            if clip_x0:
                x0 = x0.clamp(-1.0, 1.0)
            mean, _, logvar = self.posterior(x0, x, t)
            x = mean + (0.5 * logvar).exp() * randn(x.shape, generator, x) if i > 0 else mean
            traj.append(x)
        return torch.stack(traj) if return_trajectory else x

    def ddim_timesteps(self, steps: int) -> list[int]:
        """`steps` timesteps from T-1 down to 0, evenly spaced (both ends included)."""
        if not 1 <= steps <= self.steps:
            raise ValueError(f"DDIM steps must be in [1, {self.steps}], got {steps}")
        seq = torch.linspace(self.steps - 1, 0, steps, dtype=torch.float64).round().long().tolist()
        return list(dict.fromkeys(seq))

    @torch.no_grad()
    def ddim_sample(
        self,
        denoise_fn: DenoiseFn,
        shape: tuple[int, ...],
        steps: int = 10,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
        clip_x0: bool = False,
        x_T: Tensor | None = None,
    ) -> Tensor:
        """DDIM (Song et al. 2021) over `steps` of the T timesteps; eta = 0 is deterministic given x_T.

        The last step returns the predicted x0 itself. `clip_x0` as in `ddpm_sample` (the implied noise is then
        recomputed from the clipped x0).
        """
        x = x_T if x_T is not None else self._prior(shape, generator, None, device, dtype)
        seq = self.ddim_timesteps(steps)
        ab = self.alphas_cumprod
        for k, i in enumerate(seq):
            t = torch.full((x.shape[0],), i, dtype=torch.long, device=x.device)
            x0 = denoise_fn(x, t)
            if clip_x0:
                x0 = x0.clamp(-1.0, 1.0)
            if k == len(seq) - 1:
                x = x0
                break
            eps = self.predict_noise(x, t, x0)
            a_t, a_prev = float(ab[i]), float(ab[seq[k + 1]])
            sigma = eta * ((1.0 - a_prev) / (1.0 - a_t) * (1.0 - a_t / a_prev)) ** 0.5
            x = a_prev**0.5 * x0 + max(1.0 - a_prev - sigma**2, 0.0) ** 0.5 * eps
            if sigma > 0:
                x = x + sigma * randn(x.shape, generator, x)
        return x

    def config_dict(self) -> dict:
        """The arguments that rebuild this schedule."""
        return {"steps": self.steps, "beta_start": self.beta_start, "beta_end": self.beta_end}

    def extra_repr(self) -> str:
        return f"steps={self.steps}, beta_start={self.beta_start}, beta_end={self.beta_end}"
