"""PPO's clipped surrogate, split out of the trainer so it can be checked against hand-computed values."""

from __future__ import annotations

import torch


def normalize(adv: torch.Tensor) -> torch.Tensor:
    """Advantages to zero mean, unit std (per minibatch, as MAPPO/PPO implementations do)."""
    return (adv - adv.mean()) / (adv.std() + 1e-8) if adv.numel() > 1 else adv - adv.mean()


def clipped_surrogate(logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor, clip: float
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(loss, approx KL, clip fraction) of PPO's clipped objective, ``-mean(min(r A, clip(r) A))``
    with ``r = exp(logp - old_logp)``; ``adv`` is used as given (normalize it first if wanted)."""
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    loss = -torch.min(ratio * adv, ratio.clamp(1.0 - clip, 1.0 + clip) * adv).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()  # Schulman's k3 estimator, >= 0
        clip_fraction = ((ratio - 1.0).abs() > clip).float().mean()
    return loss, approx_kl, clip_fraction
