"""Generated swarms of any size, for scaling studies and benchmarks (8 → 1 000 nodes).

Nodes sit on a jittered square grid in open sky at a fixed spacing, so the density (and the number
of hops between far-apart nodes) stays the same as the swarm grows. Sessions join nodes on
opposite sides of the grid; sources and destinations hold, the rest are relays free to fly.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env.errors import field_error
from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Bounds, Node, Obstacle, Scenario, Session
from swarm_env.scenarios.registry import register

GRID_SPACING_M = 10.0
ALTITUDE_M = 10.0


def swarm(num_nodes: int, num_sessions: int | None = None, seed: int = 0, spacing_m: float = GRID_SPACING_M,
          num_channels: int = 3, *, num_obstacles: int = 0, hold_endpoints: bool = True) -> Scenario:
    """A ``num_nodes`` swarm with ``num_sessions`` sessions (default: one per 8 nodes, at least 1).

    Free space (n = 2.0) with a calibration attenuation that makes the radio range about 1.5 grid
    spacings at full power, so routes are multi-hop and neighbourhoods stay local.

    ``num_obstacles`` boxes (seeded by ``seed``, drawn after the nodes so the nodes do not change):
    buildings and tree clumps standing on the ground, 5–20 m on a side and 5–20 m tall, anywhere in
    the grid, each costing the channel's default NLOS penalty. ``hold_endpoints=False`` lets the
    sources and destinations fly too (every node free: the large-swarm benchmark).
    """
    if not isinstance(num_nodes, int) or num_nodes < 2:
        raise field_error("num_nodes", num_nodes, "an integer >= 2")
    sessions_wanted = max(1, num_nodes // 8) if num_sessions is None else num_sessions
    if not isinstance(sessions_wanted, int) or not 1 <= sessions_wanted <= num_nodes // 2:
        raise field_error("num_sessions", num_sessions, f"an integer in [1, {num_nodes // 2}]")
    if not isinstance(num_obstacles, int) or isinstance(num_obstacles, bool) or num_obstacles < 0:
        raise field_error("num_obstacles", num_obstacles, "an integer >= 0")
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(num_nodes))
    cells = np.array([(i % side, i // side) for i in range(num_nodes)], dtype=float)
    jitter = rng.uniform(-0.2, 0.2, size=(num_nodes, 2))
    xy = (cells + 0.5 + jitter) * spacing_m
    z = ALTITUDE_M + rng.uniform(-1.0, 1.0, size=num_nodes)
    extent = side * spacing_m
    # pair the west-most column with the east-most, walking inwards
    order = np.argsort(xy[:, 0] + 1e-3 * xy[:, 1])
    sources = order[:sessions_wanted]
    destinations = order[::-1][:sessions_wanted]
    endpoint = set(sources.tolist()) | set(destinations.tolist())
    roles = ["relay"] * num_nodes
    for i in sources:
        roles[i] = "source"
    for i in destinations:
        roles[i] = "destination"
    nodes = tuple(
        Node(f"n{i:04d}", roles[i], (float(xy[i, 0]), float(xy[i, 1]), float(z[i])),
             hold=hold_endpoints and i in endpoint)
        for i in range(num_nodes)
    )
    obstacles = []
    for j in range(num_obstacles):
        centre = rng.uniform(0.0, extent, 2)
        half = rng.uniform(2.5, 10.0, 2)
        height = rng.uniform(5.0, 20.0)
        low = np.maximum(centre - half, 0.0)
        high = np.minimum(centre + half, extent)
        obstacles.append(Obstacle(f"box{j:02d}", (float(low[0]), float(low[1]), 0.0),
                                  (float(high[0]), float(high[1]), float(height))))
    sessions = tuple(
        Session(f"flow{j}", f"n{sources[j]:04d}", f"n{destinations[j]:04d}") for j in range(sessions_wanted)
    )
    # range: SNR at +10 dBm equals 10 dB at 1.5 spacings, over the -109 dBm noise floor:
    # A_att = p_max - SNR - N - PL0 - 20 log10(1.5 s)
    range_m = 1.5 * spacing_m
    attenuation_db = 10.0 - 10.0 + 109.0 - 40.05 - 20.0 * math.log10(range_m)
    channel = ChannelParams(path_loss_exponent=2.0, extra_attenuation_db=round(attenuation_db, 2),
                            num_channels=num_channels)
    return Scenario(
        name=f"swarm{num_nodes}", nodes=nodes, sessions=sessions,
        bounds=Bounds((0.0, 0.0, 0.0), (extent, extent, 2 * ALTITUDE_M), kind="open_sky"),
        obstacles=tuple(obstacles), channel=channel,
        description=f"Generated {num_nodes}-node grid swarm with {sessions_wanted} sessions"
                    + (f" and {num_obstacles} obstacles." if num_obstacles else "."),
    )


def _sized(n: int):
    def factory() -> Scenario:
        return swarm(n)

    factory.__doc__ = f"A generated {n}-node swarm on a 10 m jittered grid, one session per 8 nodes (seed 0)."
    return factory


for _n in (32, 128):
    register(f"swarm{_n}", _sized(_n))
