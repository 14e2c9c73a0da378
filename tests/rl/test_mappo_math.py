"""MAPPO/IPPO pieces against hand-computed values: GAE, the clipped surrogate, masked sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from controllers.mappo_actor import Actor, ActorShape, env_continuous  # noqa: E402
from experiments.rl.mappo_loss import clipped_surrogate, normalize  # noqa: E402
from experiments.rl.mappo_nets import RunningNorm  # noqa: E402
from experiments.rl.mappo_rollout import gae  # noqa: E402
from swarm_env.wrappers.rl_layout import RLLayout  # noqa: E402


def test_gae_matches_a_hand_computed_two_step_case():
    rewards = np.array([[1.0], [2.0]])
    values = np.array([[0.5], [1.0], [2.0]])  # the last one bootstraps the truncated episode
    adv, ret = gae(rewards, values, gamma=0.9, lam=0.8)
    delta1 = 2.0 + 0.9 * 2.0 - 1.0  # 2.8
    delta0 = 1.0 + 0.9 * 1.0 - 0.5  # 1.4
    assert adv[:, 0] == pytest.approx([delta0 + 0.9 * 0.8 * delta1, delta1])  # 3.416, 2.8
    assert ret[:, 0] == pytest.approx([3.416 + 0.5, 2.8 + 1.0])


def test_gae_with_lambda_one_is_the_discounted_return_minus_the_value():
    rng = np.random.default_rng(0)
    r, v = rng.normal(size=(6, 3)), rng.normal(size=(7, 3))
    adv, ret = gae(r, v, gamma=0.95, lam=1.0)
    mc = np.array([sum(0.95 ** (k - t) * r[k] for k in range(t, 6)) + 0.95 ** (6 - t) * v[6] for t in range(6)])
    np.testing.assert_allclose(ret, mc, rtol=1e-12)
    np.testing.assert_allclose(adv, mc - v[:-1], rtol=1e-12)


def test_clipped_surrogate_matches_hand_computed_values():
    ratios = torch.tensor([1.5, 0.5, 1.1, 0.5])
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    old = torch.zeros(4)
    loss, kl, clip_frac = clipped_surrogate(ratios.log(), old, adv, clip=0.2)
    # min(r A, clip(r) A): 1.2 (clipped above), 0.5 (unclipped: the pessimistic side), -1.1, -0.8 (clipped)
    assert float(loss) == pytest.approx(-(1.2 + 0.5 - 1.1 - 0.8) / 4)
    assert float(clip_frac) == pytest.approx(3 / 4)  # 1.5, 0.5, 0.5 lie outside [0.8, 1.2]
    expected_kl = np.mean([(r - 1) - math.log(r) for r in (1.5, 0.5, 1.1, 0.5)])
    assert float(kl) == pytest.approx(expected_kl, rel=1e-6)


def test_clipped_surrogate_gradient_vanishes_where_clipped():
    logp = torch.log(torch.tensor([1.5, 1.0])).requires_grad_(True)
    loss, _, _ = clipped_surrogate(logp, torch.zeros(2), torch.tensor([1.0, 1.0]), clip=0.2)
    loss.backward()
    assert logp.grad.tolist() == pytest.approx([0.0, -0.5])  # d(-mean(r A))/dlogp = -r A / 2 where unclipped


def test_advantage_normalization():
    out = normalize(torch.tensor([1.0, 2.0, 3.0]))
    assert float(out.mean()) == pytest.approx(0.0, abs=1e-7)
    assert float(out.std()) == pytest.approx(1.0, rel=1e-6)


def _actor(layout: RLLayout, keep_bias: float = 0.0, seed: int = 0) -> Actor:
    torch.manual_seed(seed)
    return Actor(ActorShape.of(layout, hidden=32, keep_bias=keep_bias))


@pytest.mark.parametrize("band", [0, 4])
def test_masked_sampling_never_picks_a_masked_out_next_hop(band):
    layout = RLLayout(neighbor_slots=6, session_slots=3, message_size=2, sub_band_choices=band)
    actor = _actor(layout, keep_bias=-5.0)  # keep is unlikely: the sampler must go to the allowed slots
    gen = torch.Generator().manual_seed(1)
    B = 4000
    obs = torch.randn(B, layout.observation_size, generator=gen)
    mask = (torch.rand(B, 3, 7, generator=gen) < 0.3).to(torch.int8)
    mask[..., -1] = 1  # keep is always allowed
    cont, disc, logp = actor.act(obs, mask, generator=gen)
    hops = disc[:, :3]
    assert bool(mask.gather(2, hops[..., None]).all()), "a masked-out next hop was sampled"
    assert (hops != layout.keep_hop).float().mean() > 0.5  # the allowed neighbour slots were used
    if band:
        assert disc.shape == (B, 4) and int(disc[:, 3].max()) < band
    det = actor.act(obs, mask, deterministic=True)[1][:, :3]
    assert bool(mask.gather(2, det[..., None]).all())
    # the stored log prob is the one the PPO update evaluates
    again, _, _ = actor.evaluate(obs, mask, cont, disc)
    torch.testing.assert_close(again, logp, rtol=1e-5, atol=1e-4)


def test_only_keep_allowed_always_keeps():
    layout = RLLayout(4, 2, 0, 0)
    actor = _actor(layout, keep_bias=-10.0)
    mask = torch.zeros(50, 2, 5, dtype=torch.int8)
    mask[..., -1] = 1
    _, disc, logp = actor.act(torch.randn(50, layout.observation_size), mask)
    assert bool((disc == layout.keep_hop).all()) and bool(torch.isfinite(logp).all())


def test_untrained_actor_starts_near_the_neutral_action():
    layout = RLLayout(8, 4, 8, 0)
    actor = _actor(layout, keep_bias=3.0)
    obs = torch.randn(200, layout.observation_size)
    mask = torch.ones(200, 4, 9, dtype=torch.int8)
    cont, disc, _ = actor.act(obs, mask, deterministic=True)
    assert bool((disc == layout.keep_hop).all())
    env_cont = env_continuous(cont.numpy(), layout, deadzone=0.2)
    sl = layout.continuous_slices()
    assert not env_cont[:, sl["power_step"]].any() and not env_cont[:, sl["velocity"]].any()
    assert not env_cont[:, sl["rate_step"]].any()  # exactly 0: AIMD keeps the rates


def test_running_norm_matches_numpy_over_batches():
    rng = np.random.default_rng(3)
    data = rng.normal(2.0, 3.0, size=(500, 4))
    norm = RunningNorm((4,))
    for chunk in np.array_split(data, 7):
        norm.update(chunk)
    np.testing.assert_allclose(norm.mean, data.mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(norm.var, data.var(axis=0), rtol=1e-4)
