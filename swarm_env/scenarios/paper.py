"""The paper's scenarios (Bertizzolo et al., INFOCOM 2020, §II-D and §IV) as data.

The paper's figures are blank in our copy, so the geometries are the ones proposed in MATH.md §5,
each built so that the mechanism the paper reports can appear. All share the paper's physical layer:
2.4 GHz, 500 kHz, GMSK at 2 samples/symbol (250 kbit/s raw), 1024-byte packets, two TCP sessions,
single-path routing. Calibration attenuation ``extra_attenuation_db`` (cables, low USRP gain) is
chosen per scenario so that a source cannot reach its destination directly at full power — the
traffic must go multi-hop, as in the paper.
"""

from __future__ import annotations

from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Bounds, FlightLimits, Node, Obstacle, Scenario, Session
from swarm_env.scenarios.registry import register

# Channel plan used by the multi-hop scenarios: hop index mod K with K = the longest path (MATH.md §1),
# so hops of one path are orthogonal while the two sessions share channels and interfere.
_FDM2 = {"num_channels": 2}
_FDM3 = {"num_channels": 3}


def toy() -> Scenario:
    """The §II-D toy network: sources A and B reach the sink E only through relays C or D.

    Open sky, free-space propagation (n = 2), one shared band (K = 1) as in eq. (1). A, B and E are
    in hold mode (fixed by the operator); C and D are free. The relays sit between the sources and E
    so that every source–relay and relay–E link is inside radio range at full power (13–15 dB SNR
    over the 12 dB range rule) while A→E and B→E (12.4 m) are not (8.6 dB): each source must pick a
    relay — the x_AC/x_AD choice of the paper's example.
    """
    channel = ChannelParams(path_loss_exponent=2.0, extra_attenuation_db=48.5)
    nodes = (
        Node("A", "source", (0.0, 0.0, 3.0), hold=True),
        Node("B", "source", (0.0, 6.0, 3.0), hold=True),
        Node("C", "relay", (6.0, 1.5, 3.0)),
        Node("D", "relay", (6.0, 4.5, 3.0)),
        Node("E", "destination", (12.0, 3.0, 3.0), hold=True),
    )
    sessions = (Session("A-E", "A", "E"), Session("B-E", "B", "E"))
    return Scenario(
        name="toy", nodes=nodes, sessions=sessions,
        bounds=Bounds((-4.0, -4.0, 0.0), (16.0, 10.0, 8.0), kind="open_sky"),
        channel=channel, description="Paper §II-D toy example: A, B → {C, D} → E.",
    )


def _office_nodes() -> tuple[Node, ...]:
    return (
        Node("S1", "source", (1.0, 4.0, 1.5), hold=True),
        Node("S2", "source", (1.0, 11.0, 1.5), hold=True),
        Node("R1", "relay", (10.0, 1.0, 2.0), hold=True),
        Node("R2", "relay", (10.0, 6.5, 2.0), hold=True),
        Node("R3", "relay", (10.0, 8.5, 2.0), hold=True),
        Node("R4", "relay", (10.0, 14.0, 2.0), hold=True),
        Node("D1", "destination", (19.0, 4.0, 1.5), hold=True),
        Node("D2", "destination", (19.0, 11.0, 1.5), hold=True),
    )


def office_sessions() -> tuple[Session, ...]:
    return (Session("session1", "S1", "D1"), Session("session2", "S2", "D2"))


OFFICE_PARTITIONS = (
    # drywall partitions between the two sessions' source and destination areas (5 dB each);
    # the door-wide gap in the middle leaves the relays' area open
    Obstacle("partition_west", (2.5, 7.4, 0.0), (7.0, 7.6, 3.0), loss_db=5.0),
    Obstacle("partition_east", (13.0, 7.4, 0.0), (17.5, 7.6, 3.0), loss_db=5.0),
)


def s1() -> Scenario:
    """Scenario 1: dense indoor office, 8 drones in hold mode, two parallel sessions.

    20 × 15 × 4 m office, ITU-office-like exponent n = 3.0, furniture as 6 dB log-normal
    shadowing, two drywall partitions (5 dB NLOS each) and −95 dBm background interference.
    S1 (1, 4) → D1 (19, 4) and S2 (1, 11) → D2 (19, 11); relays on x = 10 at y = 1, 6.5, 8.5, 14.
    The two central relays are 2 m apart and both sessions' min-hop choices, so a scheme that
    routes by hop count or by its own link alone piles co-channel traffic there; the outer relays
    give less interference. K = 2 sub-channels (hop index mod 2).
    """
    channel = ChannelParams(
        path_loss_exponent=3.0, shadowing_sigma_db=6.0, background_interference_dbm=-95.0,
        extra_attenuation_db=20.0, **_FDM2,
    )
    return Scenario(
        name="s1", nodes=_office_nodes(), sessions=office_sessions(),
        bounds=Bounds((0.0, 0.0, 0.0), (20.0, 15.0, 4.0)), obstacles=OFFICE_PARTITIONS,
        channel=channel, description="Paper Scenario 1: dense indoor, NLOS, background interference.",
    )


def s2() -> Scenario:
    """Scenario 2: Scenario 1 plus a concrete wall shadowing session 2's outer relay.

    Same office and nodes as ``s1``; a 12 dB concrete wall stands between R4 (the outer relay of
    session 2) and both S2 and D2, and the background interference rises to −92 dBm. A controller
    must now trade a NLOS hop against interference, where greedy routing picks badly.
    """
    base = s1()
    wall = Obstacle("concrete_wall", (4.0, 12.4, 0.0), (16.0, 12.8, 4.0), loss_db=12.0)
    channel = ChannelParams(**{**base.channel.to_dict(), "background_interference_dbm": -92.0})
    return base.with_changes(
        name="s2", obstacles=(*OFFICE_PARTITIONS, wall), channel=channel,
        description="Paper Scenario 2: Scenario 1 plus a concrete wall and stronger background noise.",
    )


def s3() -> Scenario:
    """Scenario 3: large obstacle-free hall, two parallel 3-hop sessions 4 m apart, hold mode.

    40 × 20 × 8 m hall, n = 2.2, 2 dB shadowing, −105 dBm background. Sources at x = 0,
    relays at x = 13 and 27, destinations at x = 40, sessions on y = 8 and y = 12. With little
    attenuation between the two parallel chains the system is interference-limited at full power,
    so power control is where the gain is. K = 3 sub-channels (hop index mod 3).
    """
    channel = ChannelParams(
        path_loss_exponent=2.2, shadowing_sigma_db=2.0, background_interference_dbm=-105.0,
        extra_attenuation_db=33.0, **_FDM3,
    )
    nodes = (
        Node("S1", "source", (0.0, 8.0, 2.0), hold=True),
        Node("S2", "source", (0.0, 12.0, 2.0), hold=True),
        Node("R1", "relay", (13.0, 8.0, 2.0), hold=True),
        Node("R2", "relay", (13.0, 12.0, 2.0), hold=True),
        Node("R3", "relay", (27.0, 8.0, 2.0), hold=True),
        Node("R4", "relay", (27.0, 12.0, 2.0), hold=True),
        Node("D1", "destination", (40.0, 8.0, 2.0), hold=True),
        Node("D2", "destination", (40.0, 12.0, 2.0), hold=True),
    )
    return Scenario(
        name="s3", nodes=nodes, sessions=office_sessions(),
        bounds=Bounds((-1.0, 0.0, 0.0), (41.0, 20.0, 8.0)), channel=channel,
        description="Paper Scenario 3: obstacle-free hall, interference-limited parallel sessions.",
    )


def s4() -> Scenario:
    """Scenario 4: two ground nodes that cannot talk, restored by six UAV relays (disaster relay).

    Ground source GS (0, 0, 0.5) and ground destination GD (45, 0, 0.5); a collapsed building
    (30 dB) blocks the direct ground path and every ground-to-high-relay path that runs through it.
    Two 2-relay chains at y = ±4 (A, C and B, D at 5 m altitude) merge at E (34, 0, 5) → F
    (40, 0, 4) → GD, so E and F carry both sessions (GS → GD, one per chain). n = 2.2 between the
    relays, 4 dB shadowing, −100 dBm background. The relays hold their positions (the paper's
    Fig. 9 compares objectives on a fixed relay layout). K = 3 (hop index mod 3).
    """
    channel = ChannelParams(
        path_loss_exponent=2.2, shadowing_sigma_db=4.0, background_interference_dbm=-100.0,
        extra_attenuation_db=31.0, **_FDM3,
    )
    nodes = (
        Node("GS", "ground", (0.0, 0.0, 0.5)),
        Node("A", "relay", (10.0, -4.0, 5.0), hold=True),
        Node("B", "relay", (10.0, 4.0, 5.0), hold=True),
        Node("C", "relay", (22.0, -4.0, 5.0), hold=True),
        Node("D", "relay", (22.0, 4.0, 5.0), hold=True),
        Node("E", "relay", (34.0, 0.0, 5.0), hold=True),
        Node("F", "relay", (40.0, 0.0, 4.0), hold=True),
        Node("GD", "ground", (45.0, 0.0, 0.5)),
    )
    sessions = (Session("chain_south", "GS", "GD"), Session("chain_north", "GS", "GD"))
    rubble = Obstacle("collapsed_building", (15.0, -2.0, 0.0), (30.0, 2.0, 4.0), loss_db=30.0)
    debris = Obstacle("debris", (36.0, -2.0, 0.0), (39.0, 2.0, 4.0), loss_db=20.0)
    return Scenario(
        name="s4", nodes=nodes, sessions=sessions,
        bounds=Bounds((-5.0, -15.0, 0.0), (50.0, 15.0, 12.0), kind="open_sky"),
        obstacles=(rubble, debris), channel=channel,
        description="Paper Scenario 4: mixed ground/aerial relay network after an infrastructure collapse.",
    )


def _chamber(name: str, nodes: tuple[Node, ...], description: str, attenuation_db: float) -> Scenario:
    # Anechoic chamber: free space (n = 2), no shadowing, > 100 dB isolation (no background).
    channel = ChannelParams(path_loss_exponent=2.0, extra_attenuation_db=attenuation_db, **_FDM2)
    return Scenario(
        name=name, nodes=nodes, sessions=office_sessions(),
        bounds=Bounds((0.0, 0.0, 0.0), (15.0, 15.0, 7.0)), channel=channel,
        flight=FlightLimits(max_speed_mps=1.0, max_accel_mps2=2.0, min_separation_m=1.0),
        description=description,
    )


def s5() -> Scenario:
    """Scenario 5: anechoic-chamber flight, crossing sessions, four relays free to fly.

    15 × 15 × 7 m chamber (free space, no background). S1 (2, 2, 2) → D1 (13, 13, 2) and
    S2 (2, 13, 2) → D2 (13, 2, 2) cross on the diagonals; sources and destinations hold. The four
    relays start clustered at the centre (6.5–8.5 m, 2–3 m altitude), where they interfere with each
    other; spreading them along the diagonals and in altitude lowers interference.
    """
    nodes = (
        Node("S1", "source", (2.0, 2.0, 2.0), hold=True),
        Node("S2", "source", (2.0, 13.0, 2.0), hold=True),
        Node("R1", "relay", (6.5, 6.5, 2.0)),
        Node("R2", "relay", (8.5, 6.5, 3.0)),
        Node("R3", "relay", (6.5, 8.5, 3.0)),
        Node("R4", "relay", (8.5, 8.5, 2.0)),
        Node("D1", "destination", (13.0, 13.0, 2.0), hold=True),
        Node("D2", "destination", (13.0, 2.0, 2.0), hold=True),
    )
    return _chamber("s5", nodes, "Paper Scenario 5: chamber flight, crossing sessions, clustered relays.", 48.0)


def s6() -> Scenario:
    """Scenario 6: anechoic-chamber flight, parallel sessions, relays starting on the wrong side.

    S1 (2, 6, 2) → D1 (13, 6, 2) and S2 (2, 9, 2) → D2 (13, 9, 2) run parallel 3 m apart.
    The relays start swapped: the two near y = 9 sit on session 2's line although session 1 would
    use them under min-hop from its side, and vice versa, so re-routing plus motion is needed.
    """
    nodes = (
        Node("S1", "source", (2.0, 6.0, 2.0), hold=True),
        Node("S2", "source", (2.0, 9.0, 2.0), hold=True),
        Node("R1", "relay", (5.5, 9.0, 2.5)),
        Node("R2", "relay", (9.5, 9.0, 2.5)),
        Node("R3", "relay", (5.5, 6.0, 2.5)),
        Node("R4", "relay", (9.5, 6.0, 2.5)),
        Node("D1", "destination", (13.0, 6.0, 2.0), hold=True),
        Node("D2", "destination", (13.0, 9.0, 2.0), hold=True),
    )
    return _chamber("s6", nodes, "Paper Scenario 6: chamber flight, parallel sessions, interleaved relays.", 51.0)


for _factory in (toy, s1, s2, s3, s4, s5, s6):
    register(_factory.__name__, _factory)
