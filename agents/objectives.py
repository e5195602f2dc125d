"""The three policy objectives, side by side. Each returns a loss to MINIMISE (minus the
objective the paper maximises), averaged over the samples.

    vanilla actor-critic (eq. 16):   log pi(a|s)                        * q
    hybrid, the seed's (eq. 21):     log clip(pi/pi_old, 1-eps, 1+eps)  * q
    PPO-clip (eq. 20):               min(rho * A, clip(rho, 1-eps, 1+eps) * A)

`logp` is log pi_theta(a|s) (with gradient), `logp_old` the same under theta_old (no
gradient), `multiplier` q_w(s,a) or an advantage (no gradient).
"""

from __future__ import annotations

import torch


def vanilla_ac_loss(logp: torch.Tensor, multiplier: torch.Tensor) -> torch.Tensor:
    return -(logp * multiplier).mean()


def hybrid_loss(logp: torch.Tensor, logp_old: torch.Tensor, multiplier: torch.Tensor, clip_eps: float) -> torch.Tensor:
    # grad log clip(rho) = grad log pi inside the clip range and exactly 0 outside, for
    # either sign of the multiplier: the vanilla step on samples that have not yet moved.
    ratio = torch.exp(logp - logp_old)
    return -(torch.log(torch.clamp(ratio, 1.0 - clip_eps, 1.0 + clip_eps)) * multiplier).mean()


def ppo_clip_loss(logp: torch.Tensor, logp_old: torch.Tensor, advantage: torch.Tensor, clip_eps: float) -> torch.Tensor:
    # The min keeps the importance-weighted gradient on the side where clipping would help
    # the objective less: one-sided, unlike the hybrid.
    ratio = torch.exp(logp - logp_old)
    return -torch.min(ratio * advantage, torch.clamp(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantage).mean()


@torch.no_grad()
def ratio_diagnostic_tensors(logp: torch.Tensor, logp_old: torch.Tensor, clip_eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(approx KL(old||new) by the low-variance estimator (rho - 1) - log rho, clip fraction),
    as 0-d tensors (read them in one go: each `.item()` is a synchronisation)."""
    log_ratio = logp - logp_old
    ratio = log_ratio.exp()
    return ((ratio - 1) - log_ratio).mean(), ((ratio - 1.0).abs() > clip_eps).float().mean()


def ratio_diagnostics(logp: torch.Tensor, logp_old: torch.Tensor, clip_eps: float) -> tuple[float, float]:
    """`ratio_diagnostic_tensors` as floats."""
    approx_kl, clipfrac = ratio_diagnostic_tensors(logp, logp_old, clip_eps)
    return approx_kl.item(), clipfrac.item()
