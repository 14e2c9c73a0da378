"""RadioModel: positions, powers and channel plan in, gains/SINR/goodput/capacity matrices out.

The one numeric radio world used by the environment, the controllers' local models and the
reference solver. It composes the pure functions of the sibling modules (path loss, obstacles,
shadowing/fading, noise, SINR, GMSK, capacity) and adds what only a stateful object can do:

* frozen shadowing drawn at :meth:`reset`;
* the static boxes in an exact slab-test scene (:class:`SlabObstacleScene`, the same crossings as
  the reference :func:`segment_box_crossings_slab`), and a per-pair NLOS cache so that pairs whose
  endpoints did not move (by more than 1 mm, see :class:`PairLossCache`) are not re-cast;
* a cache of the deterministic gain matrix, reused while no node moves (hold mode).

dtypes: ``gain`` is float32 (distance law and shadowing have no meaning beyond 7 digits);
interference, SINR and goodput are float64 (the interference sum removes a link's own signal by
subtraction, which needs the headroom); capacity is float32 (see
:func:`swarm_env.radio.capacity.shannon_capacity_bps`). Returned arrays are read-only because
cached matrices are shared between calls.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.radio.capacity import fit_gap, shannon_capacity_bps
from swarm_env.radio.fading import draw_rician_power_gain, draw_shadowing_db
from swarm_env.radio.gmsk import gmsk_goodput_bps
from swarm_env.radio.noise import noise_w
from swarm_env.radio.obstacles import (
    PairLossCache,
    PyBulletObstacleScene,
    SlabObstacleScene,
    resolve_obstacle_losses_db,
    validate_boxes,
)
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.pathloss import distance_gain, distance_independent_loss_db, squared_distance_m2
from swarm_env.radio.sinr import (
    channel_leakage_matrix,
    check_radio_inputs,
    interferer_mask,
    link_interference_w,
    received_power_per_channel_w,
    signal_power_w,
    sinr_from_interference,
)

NLOS_BACKENDS = ("slab", "pybullet")
# below this many nodes the N² work is too small to be worth handing to threads
_MIN_NODES_FOR_THREADS = 192


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class RadioState:
    """One radio evaluation. Matrices are (N, N), indexed [transmitter i, receiver k], diagonal 0."""

    gain: np.ndarray  # linear channel gain, float32
    noise_w: float  # thermal + background, W
    interference_w: np.ndarray  # interference link i→k sees, W, float64
    sinr: np.ndarray  # linear, float64
    goodput_bps: np.ndarray  # GMSK truth, float64
    capacity_bps: np.ndarray  # smooth model with the fitted gap, float32


def checked_boxes(obstacles_min_m: ArrayLike, obstacles_max_m: ArrayLike, obstacle_loss_db: ArrayLike,
                  params: ChannelParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(box minima, maxima, each box's loss in dB with the channel's default filled in), checked."""
    box_min, box_max, box_loss = validate_boxes(obstacles_min_m, obstacles_max_m, obstacle_loss_db)
    return box_min, box_max, resolve_obstacle_losses_db(box_loss, params)


def channel_constants(params: ChannelParams) -> tuple[float, float, float]:
    """(noise power W, the capacity model's gap, the distance-independent linear gain): what every
    evaluation of one channel reuses."""
    return noise_w(params), fit_gap(params).gap_linear, 10.0 ** (-distance_independent_loss_db(params) / 10.0)


class RadioModel:
    """Vectorized radio model over all node pairs; see the module docstring.

    ``num_threads`` (keyword): the N² element-wise work is split into row blocks run on this many
    threads (numpy releases the GIL); default min(2, CPU count). Small swarms always run inline.
    ``nlos`` (keyword): ``"slab"`` (default), the exact slab test of :class:`SlabObstacleScene`, or
    ``"pybullet"``, the batched ray tests this model used before (within ~1 mm of a box surface they
    may decide otherwise; kept for comparisons such as ``python -m swarm_env.benchmark --large``).
    """

    def __init__(
        self,
        params: ChannelParams,
        obstacles_min_m: ArrayLike,
        obstacles_max_m: ArrayLike,
        obstacle_loss_db: ArrayLike,
        *,
        num_threads: int | None = None,
        nlos: str = "slab",
    ) -> None:
        params.validate()
        if nlos not in NLOS_BACKENDS:
            raise ValueError(f"nlos: got {nlos!r}; allowed: {', '.join(NLOS_BACKENDS)}")
        self.params = params
        box_min, box_max, self.obstacle_loss_db = checked_boxes(obstacles_min_m, obstacles_max_m, obstacle_loss_db,
                                                                params)
        self.obstacles_min_m = box_min
        self.obstacles_max_m = box_max
        self.noise_w, self.gap_linear, self._base_gain = channel_constants(params)
        self._zeta = channel_leakage_matrix(params.num_channels, params.adjacent_channel_leakage)
        self._scene: SlabObstacleScene | PyBulletObstacleScene | None = None
        self._nlos: PairLossCache | None = None
        if box_min.shape[0]:
            self._scene = (SlabObstacleScene if nlos == "slab" else PyBulletObstacleScene)(box_min, box_max)
            self._nlos = PairLossCache(self._scene, self.obstacle_loss_db)
        if num_threads is None:
            num_threads = min(2, os.cpu_count() or 1)
        if not (isinstance(num_threads, int) and num_threads >= 1):
            raise ValueError(f"num_threads must be an integer >= 1; got {num_threads!r}")
        self.num_threads = num_threads
        self._pool: ThreadPoolExecutor | None = None
        self._num_nodes: int | None = None
        self._shadowing_db: np.ndarray | None = None
        self._fading_rng: np.random.Generator | None = None
        self._pair_factor: np.ndarray | None = None
        self._pair_factor_stale = True
        self._gain_positions_m: np.ndarray | None = None
        self._gain_cache: np.ndarray | None = None
        self._scratch: np.ndarray | None = None

    # ------------------------------------------------------------------ lifecycle
    def reset(self, num_nodes: int, rng: np.random.Generator) -> None:
        """Start a run with ``num_nodes`` nodes: draw the frozen shadowing (and seed the fading)."""
        if not (isinstance(num_nodes, (int, np.integer)) and num_nodes >= 0):
            raise ValueError(f"num_nodes must be an integer >= 0; got {num_nodes!r}")
        num_nodes = int(num_nodes)
        sigma = self.params.shadowing_sigma_db
        self._shadowing_db = draw_shadowing_db(num_nodes, sigma, rng) if sigma > 0 else None
        self._fading_rng = rng.spawn(1)[0] if self.params.fading == "rician" else None
        self._num_nodes = num_nodes
        self._pair_factor_stale = True
        self._gain_positions_m = None
        self._gain_cache = None

    def close(self) -> None:
        """Release the obstacle scene and the worker threads."""
        if self._scene is not None:
            self._scene.close()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> RadioModel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def num_nodes(self) -> int | None:
        return self._num_nodes

    @property
    def rays_cast(self) -> int:
        """Total line-of-sight segments tested so far (0 without obstacles); lets callers see the cache working."""
        return 0 if self._scene is None else self._scene.rays_cast

    # ------------------------------------------------------------------ row blocks
    def _blocks(self, num_nodes: int) -> list[slice]:
        count = self.num_threads if num_nodes >= _MIN_NODES_FOR_THREADS else 1
        edges = np.linspace(0, num_nodes, count + 1).astype(int)
        return [slice(int(a), int(b)) for a, b in itertools.pairwise(edges)]

    def _map(self, work: Callable[[slice], object], blocks: Sequence[slice]) -> list[object]:
        """Run ``work`` on each row block, on the pool when there is more than one block."""
        if len(blocks) == 1:
            return [work(blocks[0])]
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.num_threads, thread_name_prefix="radio")
        futures = [self._pool.submit(work, block) for block in blocks]
        return [f.result() for f in futures]

    # ------------------------------------------------------------------ gains
    def _positions(self, positions_m: ArrayLike) -> np.ndarray:
        if self._num_nodes is None:
            raise RuntimeError("RadioModel.reset(num_nodes, rng) must be called before use")
        pos = np.asarray(positions_m, dtype=np.float64)
        if pos.shape != (self._num_nodes, 3):
            raise ValueError(f"positions_m must have shape ({self._num_nodes}, 3); got {pos.shape}")
        if not np.all(np.isfinite(pos)):
            raise ValueError("positions_m must be finite")
        return pos

    def _update_pair_factor(self, pos: np.ndarray) -> None:
        """Per-pair float32 factor 10^(−(X + L_nlos)/10); None when there is neither term."""
        nlos_changed = False
        nlos_db = None
        if self._nlos is not None:
            nlos_db, nlos_changed = self._nlos.update(pos)
        if not (self._pair_factor_stale or nlos_changed):
            return
        self._pair_factor_stale = False
        if self._shadowing_db is None and nlos_db is None:
            self._pair_factor = None
            return
        offset_db = np.zeros((pos.shape[0], pos.shape[0]), dtype=np.float32)
        if self._shadowing_db is not None:
            offset_db += self._shadowing_db
        if nlos_db is not None:
            offset_db += nlos_db
        offset_db *= np.float32(-np.log(10.0) / 10.0)
        self._pair_factor = np.exp(offset_db, out=offset_db)

    def _deterministic_gain(self, pos: np.ndarray) -> np.ndarray:
        """Path loss · obstacles · shadowing, cached while the positions are unchanged."""
        if self._gain_cache is not None and np.array_equal(pos, self._gain_positions_m):
            return self._gain_cache
        self._update_pair_factor(pos)
        n = pos.shape[0]
        gain = np.empty((n, n), dtype=np.float32)
        pos32 = pos.astype(np.float32)
        base = self._base_gain
        factor = self._pair_factor

        def rows(block: slice) -> None:
            g = squared_distance_m2(pos32[block], pos32, out=gain[block])
            distance_gain(g, self.params, base, overwrite_input=True)
            if factor is not None:
                g *= factor[block]
            local = np.arange(g.shape[0])
            g[local, local + block.start] = 0.0

        self._map(rows, self._blocks(n))
        self._gain_positions_m = pos.copy()
        self._gain_cache = _read_only(gain)
        return self._gain_cache

    def gain(self, positions_m: ArrayLike, rng: np.random.Generator | None = None) -> np.ndarray:
        """(N, N) float32 linear gain, transmitter i → receiver k, zero diagonal; received W = G·p.

        With Rician fading a fresh draw multiplies the frozen part on every call, from ``rng`` or,
        when none is given, from a generator spawned from the reset generator.
        """
        pos = self._positions(positions_m)
        gain = self._deterministic_gain(pos)
        if self.params.fading == "rician":
            fading_rng = rng if rng is not None else self._fading_rng
            fading = draw_rician_power_gain(pos.shape[0], self.params.rician_k_db, fading_rng)
            gain = _read_only(np.multiply(gain, fading, out=fading))
        return gain

    # ------------------------------------------------------------------ evaluation
    def evaluate(
        self,
        positions_m: ArrayLike,
        tx_power_w: ArrayLike,
        transmitting: ArrayLike,
        channel: ArrayLike,
        rng: np.random.Generator | None = None,
    ) -> RadioState:
        """Gains, interference, SINR, GMSK goodput and model capacity for every node pair."""
        pos = self._positions(positions_m)
        power, active, chan = check_radio_inputs(pos.shape[0], tx_power_w, transmitting, channel, self.params)
        gain = self.gain(pos, rng)
        interferers = interferer_mask(active, self.params)
        n = pos.shape[0]
        blocks = self._blocks(n)
        sinr = np.empty((n, n))  # holds the received powers R = G·p until step 3
        interference = np.empty((n, n))
        goodput = np.zeros((n, n))  # mostly stays 0: its pages are never touched
        capacity = np.empty((n, n), dtype=np.float32)
        if self._scratch is None or self._scratch.shape != (n, n):
            self._scratch = np.empty((n, n))  # reused: fresh pages cost ~1 ms per 8 MB
        scratch = self._scratch

        def received(block: slice) -> np.ndarray:
            signal_power_w(gain[block], power[block], out=sinr[block])
            return received_power_per_channel_w(sinr[block], interferers[block], chan[block], self.params)

        partials = self._map(received, blocks)
        per_channel = partials[0] if len(partials) == 1 else np.sum(partials, axis=0)

        def rows(block: slice) -> None:
            local = np.arange(block.stop - block.start)
            diagonal = (local, local + block.start)
            signal = sinr[block]
            i_rows = link_interference_w(per_channel, signal, interferers[block], chan[block], out=interference[block])
            i_rows[diagonal] = 0.0
            s_rows = sinr_from_interference(signal, i_rows, self.noise_w, out=signal, scratch=scratch[block])
            s_rows[diagonal] = 0.0
            gmsk_goodput_bps(s_rows, self.params, out=goodput[block], out_is_zero=True)
            shannon_capacity_bps(s_rows, self.gap_linear, self.params, dtype=np.float32, out=capacity[block])

        self._map(rows, blocks)
        return RadioState(
            gain=gain,
            noise_w=self.noise_w,
            interference_w=_read_only(interference),
            sinr=_read_only(sinr),
            goodput_bps=_read_only(goodput),
            capacity_bps=_read_only(capacity),
        )
