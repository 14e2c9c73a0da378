"""The radio model over a batch of B independent worlds: (B, N, N) gains, interference, SINR,
GMSK goodput and capacity in one pass of array operations.

Why a second class: `swarm_env.radio.model.RadioModel` evaluates one world, split into row blocks
for threads. Here the world axis leads every array and the same pure functions run once over the
whole batch: `squared_distance_m2`, `distance_gain`, `signal_power_w`,
`received_power_per_channel_w`, `link_interference_w`, `sinr_from_interference`, `gmsk_goodput_bps`
and `shannon_capacity_bps`. Those are the single world's formulas, written for leading axes. Only
what is random or geometric per world stays a loop over worlds, with the single model's own
functions and in its order of draws:

- the frozen shadowing;
- the Rician generator spawned at reset;
- each world's NLOS pair cache over one shared exact slab scene.

Given the same generator per world, each world's arrays therefore equal a `RadioModel`'s. The
float32 gain is bit for bit the same. Sums over transmitters can differ in the last bits only where
the single model adds thread partials (N ≥ 192).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.batched.worlds import check_num_worlds
from swarm_env.errors import ActionError, SwarmEnvError, field_error
from swarm_env.radio.capacity import shannon_capacity_bps
from swarm_env.radio.fading import draw_rician_power_gain, draw_shadowing_db
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.model import RadioState, channel_constants, checked_boxes
from swarm_env.radio.obstacles import PairLossCache, SlabObstacleScene
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.pathloss import distance_gain, squared_distance_m2
from swarm_env.radio.sinr import (
    interferer_mask,
    link_interference_w,
    received_power_per_channel_w,
    signal_power_w,
    sinr_from_interference,
)


@dataclass(frozen=True)
class BatchedRadioState:
    """One evaluation of B worlds; every matrix is (B, N, N), [world, transmitter i, receiver k]."""

    gain: np.ndarray  # float32
    noise_w: float
    interference_w: np.ndarray  # float64
    sinr: np.ndarray  # float64
    goodput_bps: np.ndarray  # float64
    capacity_bps: np.ndarray  # float32

    def world(self, k: int) -> RadioState:
        """World k's state in the single model's form (views, not copies)."""
        return RadioState(gain=self.gain[k], noise_w=self.noise_w, interference_w=self.interference_w[k],
                          sinr=self.sinr[k], goodput_bps=self.goodput_bps[k], capacity_bps=self.capacity_bps[k])


class BatchedRadioModel:
    """B worlds of one channel and one set of static boxes; see the module docstring."""

    def __init__(
        self,
        params: ChannelParams,
        obstacles_min_m: ArrayLike,
        obstacles_max_m: ArrayLike,
        obstacle_loss_db: ArrayLike,
        num_worlds: int,
    ) -> None:
        params.validate()
        self.params = params
        self.num_worlds = check_num_worlds(num_worlds)
        box_min, box_max, self.obstacle_loss_db = checked_boxes(obstacles_min_m, obstacles_max_m, obstacle_loss_db,
                                                                params)
        self.noise_w, self.gap_linear, self._base_gain = channel_constants(params)
        # the slab scene holds only the boxes: one serves every world's pair cache
        self._scene = SlabObstacleScene(box_min, box_max) if box_min.shape[0] else None
        self._nlos: list[PairLossCache] = []
        self._num_nodes: int | None = None
        self._shadowing_db: np.ndarray | None = None  # (B, N, N) or None
        self._fading_rngs: list[np.random.Generator] | None = None
        self._pair_factor: np.ndarray | None = None  # (B, N, N) float32 or None
        self._pair_factor_stale = True

    def reset(self, num_nodes: int, rngs: Sequence[np.random.Generator]) -> None:
        """Start every world: world k draws its frozen shadowing from ``rngs[k]`` (and spawns its
        fading generator from it), exactly as `RadioModel.reset` does with that generator."""
        if not (isinstance(num_nodes, (int, np.integer)) and num_nodes >= 0):
            raise field_error("num_nodes", num_nodes, "an integer >= 0", SwarmEnvError)
        if len(rngs) != self.num_worlds:
            raise field_error("rngs", f"{len(rngs)} generators", f"one per world ({self.num_worlds})", SwarmEnvError)
        n = int(num_nodes)
        sigma = self.params.shadowing_sigma_db
        rician = self.params.fading == "rician"
        shadowing, fading = [], []
        for rng in rngs:
            if sigma > 0:
                shadowing.append(draw_shadowing_db(n, sigma, rng))
            if rician:
                fading.append(rng.spawn(1)[0])
        self._shadowing_db = np.stack(shadowing) if shadowing else None
        self._fading_rngs = fading if rician else None
        self._nlos = ([PairLossCache(self._scene, self.obstacle_loss_db) for _ in rngs]
                      if self._scene is not None else [])
        self._num_nodes = n
        self._pair_factor_stale = True

    def reset_worlds(self, worlds: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Start only the listed worlds again, each with its generator (in order): the same draws as
        `reset` gives that world; the others keep their shadowing, fading and NLOS caches."""
        if self._num_nodes is None:
            raise RuntimeError("BatchedRadioModel.reset(num_nodes, rngs) must be called before reset_worlds")
        index = np.asarray(worlds, dtype=np.int64).reshape(-1)
        if len(rngs) != index.size:
            raise field_error("rngs", f"{len(rngs)} generators", f"one per world reset ({index.size})", SwarmEnvError)
        n = self._num_nodes
        sigma = self.params.shadowing_sigma_db
        for k, rng in zip(index, rngs, strict=True):
            if sigma > 0:
                self._shadowing_db[k] = draw_shadowing_db(n, sigma, rng)
            if self._fading_rngs is not None:
                self._fading_rngs[k] = rng.spawn(1)[0]
            if self._nlos:
                self._nlos[k] = PairLossCache(self._scene, self.obstacle_loss_db)
        self._pair_factor_stale = True

    @property
    def num_nodes(self) -> int | None:
        return self._num_nodes

    # ------------------------------------------------------------------ gains
    def _positions(self, positions_m: ArrayLike) -> np.ndarray:
        if self._num_nodes is None:
            raise RuntimeError("BatchedRadioModel.reset(num_nodes, rngs) must be called before use")
        pos = np.asarray(positions_m, dtype=np.float64)
        shape = (self.num_worlds, self._num_nodes, 3)
        if pos.shape != shape:
            raise field_error("positions_m.shape", pos.shape, f"{shape} (world, node, xyz)", ActionError)
        if not np.all(np.isfinite(pos)):
            raise field_error("positions_m", "a non-finite value", "finite metres", ActionError)
        return pos

    def _update_pair_factor(self, pos: np.ndarray) -> None:
        """(B, N, N) float32 10^(−(X + L_nlos)/10), the single model's operations per element."""
        updates = [cache.update(pos[k]) for k, cache in enumerate(self._nlos)]
        if not (self._pair_factor_stale or any(changed for _, changed in updates)):
            return
        self._pair_factor_stale = False
        if self._shadowing_db is None and not updates:
            self._pair_factor = None
            return
        n = pos.shape[1]
        offset_db = np.zeros((self.num_worlds, n, n), dtype=np.float32)
        if self._shadowing_db is not None:
            offset_db += self._shadowing_db
        if updates:
            offset_db += np.stack([loss for loss, _ in updates])
        offset_db *= np.float32(-np.log(10.0) / 10.0)
        self._pair_factor = np.exp(offset_db, out=offset_db)

    def gain(self, positions_m: ArrayLike, rngs: Sequence[np.random.Generator] | None = None) -> np.ndarray:
        """(B, N, N) float32 linear gain with zero diagonals; Rician fading drawn per world from
        ``rngs`` or else the generators spawned at reset."""
        pos = self._positions(positions_m)
        self._update_pair_factor(pos)
        pos32 = pos.astype(np.float32)
        gain = squared_distance_m2(pos32, pos32)
        distance_gain(gain, self.params, self._base_gain, overwrite_input=True)
        if self._pair_factor is not None:
            gain *= self._pair_factor
        nodes = np.arange(pos.shape[1])
        gain[:, nodes, nodes] = 0.0
        if self._fading_rngs is not None:
            generators = rngs if rngs is not None else self._fading_rngs
            if len(generators) != self.num_worlds:
                raise field_error("rngs", f"{len(generators)} generators", f"one per world ({self.num_worlds})",
                                  SwarmEnvError)
            fading = np.stack([draw_rician_power_gain(pos.shape[1], self.params.rician_k_db, g) for g in generators])
            gain = np.multiply(gain, fading, out=fading)
        return gain

    # ------------------------------------------------------------------ evaluation
    def _radio_inputs(self, tx_power_w: ArrayLike, transmitting: ArrayLike,
                      channel: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        shape = (self.num_worlds, self._num_nodes)
        power = np.asarray(tx_power_w, dtype=np.float64)
        if power.shape != shape:
            raise field_error("tx_power_w.shape", power.shape, f"{shape} (world, node)", ActionError)
        bad = ~(np.isfinite(power) & (power >= 0.0))
        if bad.any():
            k, i = (int(v) for v in np.argwhere(bad)[0])
            raise field_error(f"tx_power_w[{k}, {i}]", float(power[k, i]), "a finite power >= 0 (W)", ActionError)
        active = np.asarray(transmitting)
        if active.shape != shape:
            raise field_error("transmitting.shape", active.shape, f"{shape} (world, node)", ActionError)
        chan = np.asarray(channel)
        if chan.shape != shape or (chan.size and not np.issubdtype(chan.dtype, np.integer)):
            raise field_error("channel", f"{chan.dtype}{chan.shape}", f"an int array of shape {shape}", ActionError)
        out_of_plan = (chan < 0) | (chan >= self.params.num_channels)
        if out_of_plan.any():
            k, i = (int(v) for v in np.argwhere(out_of_plan)[0])
            raise field_error(f"channel[{k}, {i}]", int(chan[k, i]), f"0 .. {self.params.num_channels - 1}",
                              ActionError)
        return power, active.astype(bool), chan.astype(np.intp)

    def evaluate(
        self,
        positions_m: ArrayLike,
        tx_power_w: ArrayLike,
        transmitting: ArrayLike,
        channel: ArrayLike,
        rngs: Sequence[np.random.Generator] | None = None,
    ) -> BatchedRadioState:
        """Every world's gains, interference, SINR, GMSK goodput and model capacity."""
        pos = self._positions(positions_m)
        power, active, chan = self._radio_inputs(tx_power_w, transmitting, channel)
        gain = self.gain(pos, rngs)
        interferers = interferer_mask(active, self.params)
        nodes = np.arange(pos.shape[1])
        signal = signal_power_w(gain, power)
        per_channel = received_power_per_channel_w(signal, interferers, chan, self.params)
        interference = link_interference_w(per_channel, signal, interferers, chan)
        interference[:, nodes, nodes] = 0.0
        sinr = sinr_from_interference(signal, interference, self.noise_w, out=signal)
        sinr[:, nodes, nodes] = 0.0
        goodput = gmsk_goodput_bps(sinr, self.params)
        capacity = shannon_capacity_bps(sinr, self.gap_linear, self.params, dtype=np.float32)
        return BatchedRadioState(gain=gain, noise_w=self.noise_w, interference_w=interference, sinr=sinr,
                                 goodput_bps=goodput, capacity_bps=capacity)
