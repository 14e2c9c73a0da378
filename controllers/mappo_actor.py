"""The shared MAPPO/IPPO actor: a Gaussian over the continuous action and masked categoricals.

It reads one agent's local RL observation (`controllers.rl_local.localize`) and outputs

* a Gaussian over the ``continuous`` action (state-independent log std), whose mean starts at the
  neutral action (all zero: keep power, AIMD rates, hover, a zero message) with a small std;
* one categorical per ``discrete`` entry: S next-hop choices (K neighbour slots + keep) whose logits
  are set to −inf where ``action_mask`` is 0, then the sub-band entry where the layout has one. The
  keep choice starts with a logit bonus, so the untrained policy mostly keeps routes and bands.

It lives beside the controller that runs it (`controllers.mappo_policy`); the trainer and the critic
are in `experiments.rl.mappo`. Importing this module imports torch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Normal

from swarm_env.wrappers.rl_layout import RLLayout


def mlp(inp: int, hidden: int, layers: int) -> nn.Sequential:
    """Tanh layers with orthogonal init (gain sqrt 2), PPO's usual body."""
    mods: list[nn.Module] = []
    for k in range(layers):
        lin = nn.Linear(inp if k == 0 else hidden, hidden)
        nn.init.orthogonal_(lin.weight, gain=float(np.sqrt(2)))
        nn.init.zeros_(lin.bias)
        mods += [lin, nn.Tanh()]
    return nn.Sequential(*mods)


@dataclass(frozen=True)
class ActorShape:
    """The sizes the actor is built with (stored with the model)."""

    obs_size: int
    continuous_size: int
    hop_entries: int  # S
    hop_choices: int  # K + 1
    band_choices: int  # Kb + 1, or 0 without a sub-band entry
    hidden: int = 128
    layers: int = 2
    log_std_init: float = -1.2
    keep_bias: float = 3.0

    @classmethod
    def of(cls, layout: RLLayout, **options: float) -> ActorShape:
        return cls(layout.observation_size, layout.continuous_size, layout.session_slots, layout.neighbor_slots + 1,
                   layout.sub_band_choices, **options)


class Actor(nn.Module):
    """The shared policy (module docstring)."""

    def __init__(self, shape: ActorShape) -> None:
        super().__init__()
        self.shape = shape
        self.body = mlp(shape.obs_size, shape.hidden, shape.layers)
        self.mean = nn.Linear(shape.hidden, shape.continuous_size)
        n_logits = shape.hop_entries * shape.hop_choices + shape.band_choices
        self.logits = nn.Linear(shape.hidden, n_logits)
        for head in (self.mean, self.logits):
            nn.init.orthogonal_(head.weight, gain=0.01)
            nn.init.zeros_(head.bias)
        with torch.no_grad():  # the keep choices start ahead: the untrained policy keeps what works
            bias = self.logits.bias.view(-1)
            for j in range(shape.hop_entries):
                bias[j * shape.hop_choices + shape.hop_choices - 1] = shape.keep_bias
            if shape.band_choices:
                bias[-1] = shape.keep_bias
        self.log_std = nn.Parameter(torch.full((shape.continuous_size,), float(shape.log_std_init)))

    def forward(self, obs: torch.Tensor, mask: torch.Tensor) -> tuple[Normal, Categorical, Categorical | None]:
        """The action distributions for observations (B, D) and hop masks (B, S, K+1)."""
        sh = self.shape
        h = self.body(obs)
        normal = Normal(self.mean(h), self.log_std.exp().expand(obs.shape[0], -1))
        logits = self.logits(h)
        hop = logits[:, : sh.hop_entries * sh.hop_choices].reshape(-1, sh.hop_entries, sh.hop_choices)
        hop = hop.masked_fill(mask <= 0, float("-inf"))
        band = Categorical(logits=logits[:, sh.hop_entries * sh.hop_choices:]) if sh.band_choices else None
        return normal, Categorical(logits=hop), band

    def evaluate(self, obs: torch.Tensor, mask: torch.Tensor, cont: torch.Tensor, disc: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log prob, discrete entropy, continuous entropy) of the taken actions, per sample."""
        normal, hop, band = self(obs, mask)
        sh = self.shape
        logp = normal.log_prob(cont).sum(-1) + hop.log_prob(disc[:, : sh.hop_entries]).sum(-1)
        ent_d = hop.entropy().sum(-1)
        if band is not None:
            logp = logp + band.log_prob(disc[:, sh.hop_entries])
            ent_d = ent_d + band.entropy()
        return logp, ent_d, normal.entropy().sum(-1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, mask: torch.Tensor, deterministic: bool = False,
            generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(continuous (B, C), discrete (B, S[+1]), log prob (B,)): sampled, or mean and argmax."""
        normal, hop, band = self(obs, mask)
        if deterministic:
            cont = normal.mean
            disc = hop.logits.argmax(-1)
            band_choice = band.logits.argmax(-1) if band is not None else None
        else:
            cont = normal.mean + normal.stddev * torch.randn(normal.mean.shape, generator=generator)
            disc = torch.multinomial(hop.probs.reshape(-1, self.shape.hop_choices), 1,
                                     generator=generator).reshape(hop.probs.shape[:-1])
            band_choice = torch.multinomial(band.probs, 1, generator=generator)[:, 0] if band is not None else None
        if band_choice is not None:
            disc = torch.cat([disc, band_choice[:, None]], dim=1)
        logp = normal.log_prob(cont).sum(-1) + hop.log_prob(disc[:, : self.shape.hop_entries]).sum(-1)
        if band is not None:
            logp = logp + band.log_prob(disc[:, self.shape.hop_entries])
        return cont, disc, logp


NEUTRAL_FIELDS = ("power_step", "rate_step", "velocity")  # the continuous fields a dead zone snaps to 0


def env_continuous(raw: np.ndarray, layout: RLLayout, deadzone: float) -> np.ndarray:
    """The ``continuous`` action sent to the env from the actor's raw output (..., C): clipped to
    [−1, 1], and power, rate and velocity steps within ``deadzone`` of 0 set to exactly 0 — only an
    exact 0 leaves the rate to AIMD and hovers, so the Gaussian needs a dead zone to reach them."""
    out = np.clip(np.asarray(raw, dtype=np.float32), -1.0, 1.0)
    if deadzone > 0:
        sl = layout.continuous_slices()
        for name in NEUTRAL_FIELDS:
            part = out[..., sl[name]]
            part[np.abs(part) < deadzone] = 0.0
    return out
