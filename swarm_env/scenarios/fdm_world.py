"""The paper's scenarios redesigned for the paper's MAC (FDM, eq. 1), registered as ``<name>_fdm``.

The registered ``toy``, ``s1`` … ``s6`` (`swarm_env.scenarios.paper`) were designed for the
random-access world, where capture was free and power control had no room; their geometries were
chosen by the mechanism each scheme was expected to win by (MATH.md §5 withdraws that framing).
These redesigns state what each scenario tests and meet physical criteria computed from gains
alone — never from how any scheme scores: `swarm_env.scenarios.calibration` prints the figures and
checks the criteria (``python -m swarm_env.scenarios.calibration s3_fdm``), and a test asserts them
on each designed geometry (mean gains; the count over shadowing draws is printed beside). All share
the paper's physical layer and MAC: 2.4 GHz, 500 kHz sub-bands (K = 3: the channel plan is
conflict-free by construction for two sessions), GMSK at 2 samples/symbol (250 kbit/s raw),
1024-byte packets, two TCP sessions, single-path routing, every radio with traffic on the air. The
calibration attenuation ``extra_attenuation_db`` keeps every direct source→destination link below the
50 % packet-error SINR at full power, so the traffic must go multi-hop, as in the paper.

They replace the registered names once the controllers are adapted to this world (issue 17).
"""

from __future__ import annotations

from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Bounds, FlightLimits, Node, Obstacle, Scenario, Session
from swarm_env.scenarios import paper
from swarm_env.scenarios.registry import register

# The paper's MAC (FDM, every radio with traffic on the air, eq. 1) with K = 3 sub-bands: the channel
# plan (hop index mod K, two in-links of one receiver never on one band) is conflict-free by
# construction for two sessions (K >= S(S-1)+1, swarm_env.network.channels).
_FDM3 = {"num_channels": 3, "mac": "fdm"}


def toy() -> Scenario:
    """The §II-D toy network of `swarm_env.scenarios.paper.toy` on K = 3 sub-bands of the FDM MAC.

    Same nodes and calibration: A and B reach E only through C or D (source–relay and relay–E links
    13–15 dB at full power, A→E and B→E 8.6 dB). With one band, as in the random-access toy, the two
    in-links of E would share it; three bands let the plan keep them apart.
    """
    base = paper.toy()
    return base.with_changes(channel=ChannelParams(**{**base.channel.to_dict(), **_FDM3}))


def _office_nodes() -> tuple[Node, ...]:
    return (
        Node("S1", "source", (1.0, 4.0, 1.5), hold=True),
        Node("S2", "source", (1.0, 11.0, 1.5), hold=True),
        Node("R1", "relay", (10.0, 1.0, 2.0), hold=True),
        Node("R2", "relay", (10.0, 6.8, 2.0), hold=True),
        Node("R3", "relay", (10.0, 8.2, 2.0), hold=True),
        Node("R4", "relay", (10.0, 14.0, 2.0), hold=True),
        Node("D1", "destination", (19.0, 4.0, 1.5), hold=True),
        Node("D2", "destination", (19.0, 11.0, 1.5), hold=True),
    )


_OFFICE_OBSTACLES = (
    *paper.OFFICE_PARTITIONS,  # drywall between the two sessions' areas (5 dB each)
    # cubicle blocks (steel filing cabinets and desks, 15 dB) on each session's straight line: the direct
    # links and the middle of the room are NLOS; the corridors (y = 1, y = 14) and the gap
    # between the blocks (y = 6.8–8.2) are open
    Obstacle("cubicles_south", (7.5, 2.5, 0.0), (12.5, 5.5, 2.5), loss_db=15.0),
    Obstacle("cubicles_north", (7.5, 9.5, 0.0), (12.5, 12.5, 2.5), loss_db=15.0),
)


def s1() -> Scenario:
    """Scenario 1: dense indoor office, 8 drones in hold mode, two parallel sessions.

    Tests routing around obstacles and interference. 20 × 15 × 4 m office, ITU-office-like exponent
    n = 3.0, furniture as 6 dB log-normal shadowing, −95 dBm background. S1 (1, 4) → D1 (19, 4) and
    S2 (1, 11) → D2 (19, 11); cubicle blocks (15 dB) on both straight lines and two drywall
    partitions (5 dB) between the sessions. Relays on x = 10: R1 and R4 in the outer corridors
    (y = 1, 14), R2 and R3 in the 1.4 m gap between the blocks (y = 6.8, 8.2). Each session has
    routes through its corridor relay or the central ones; the central relays are each other's
    strongest interferers, so the candidate routes differ in interference cost (calibration:
    route_choice).
    """
    channel = ChannelParams(
        path_loss_exponent=3.0, shadowing_sigma_db=6.0, background_interference_dbm=-95.0,
        extra_attenuation_db=20.0, **_FDM3,
    )
    return Scenario(
        name="s1", nodes=_office_nodes(), sessions=paper.office_sessions(),
        bounds=Bounds((0.0, 0.0, 0.0), (20.0, 15.0, 4.0)), obstacles=_OFFICE_OBSTACLES,
        channel=channel, description="Paper Scenario 1: dense indoor, NLOS, background interference.",
    )


def s2() -> Scenario:
    """Scenario 2: Scenario 1 plus a glass-and-steel partition on session 2's corridor route.

    Same office and nodes as ``s1``; a 5 dB partition (4–16 m along y = 12.4–12.8) stands between
    the north corridor relay R4 and both S2 and D2, so one of session 2's short routes pays an NLOS
    penalty while staying usable (calibration: nlos_route), and the background interference rises to
    −92 dBm (the calibration attenuation is 9 dB lower than in ``s1`` so that the corridor links stay
    in range over the stronger background). A controller trades the NLOS hop against the
    interference of the central relays.
    """
    base = s1()
    wall = Obstacle("glass_partition", (4.0, 12.4, 0.0), (16.0, 12.8, 4.0), loss_db=5.0)
    channel = ChannelParams(**{**base.channel.to_dict(), "background_interference_dbm": -92.0,
                               "extra_attenuation_db": 11.0})
    return base.with_changes(
        name="s2", obstacles=(*_OFFICE_OBSTACLES, wall), channel=channel,
        description="Paper Scenario 2: Scenario 1 plus an NLOS partition and stronger background noise.",
    )


def s3() -> Scenario:
    """Scenario 3: large obstacle-free hall, two interference-limited 3-hop sessions, hold mode.

    Tests power control. 40 × 20 × 8 m hall, n = 2.2, 1 dB shadowing (no multipath to speak of),
    −105 dBm background. Session 1 on y = 9 (S1 at x = 0, relays at 13 and 27, D1 at 40), session 2
    1.2 m away on y = 10.2 with its relays 3 m further west (10 and 24), so co-band links of the two
    sessions are unequal: at all-p_max the strong ones drown the weak ones, while some powers
    within the boxes let every link of the best routes decode (the chains were 2 m apart until
    the channel plan kept two-hop co-band reuse off: at 2 m the best routes' interference fell to
    I/N ≈ 10.0 dB, the criterion's edge; 1.2 m restores I ≫ N on 7 of 10 shadowing draws)
    (calibration: power_control — the best route pair with max-min powers carries a geometric-mean
    rate well above the best at p_max, with interference well above noise).
    """
    channel = ChannelParams(
        path_loss_exponent=2.2, shadowing_sigma_db=1.0, background_interference_dbm=-105.0,
        extra_attenuation_db=32.0, **_FDM3,
    )
    nodes = (
        Node("S1", "source", (0.0, 9.0, 2.0), hold=True),
        Node("S2", "source", (0.0, 10.2, 2.0), hold=True),
        Node("R1", "relay", (13.0, 9.0, 2.0), hold=True),
        Node("R2", "relay", (10.0, 10.2, 2.0), hold=True),
        Node("R3", "relay", (27.0, 9.0, 2.0), hold=True),
        Node("R4", "relay", (24.0, 10.2, 2.0), hold=True),
        Node("D1", "destination", (40.0, 9.0, 2.0), hold=True),
        Node("D2", "destination", (40.0, 10.2, 2.0), hold=True),
    )
    return Scenario(
        name="s3", nodes=nodes, sessions=paper.office_sessions(),
        bounds=Bounds((-1.0, 0.0, 0.0), (41.0, 20.0, 8.0)), channel=channel,
        description="Paper Scenario 3: obstacle-free hall, interference-limited parallel sessions.",
    )


def s4() -> Scenario:
    """Scenario 4: two ground nodes that cannot talk, restored by six UAV relays (disaster relay).

    Tests max-log-rate against min-power on a relay network whose one aerial hub carries both
    chains. Ground source GS (0, 0, 0.5) and ground destination GD (45, 0, 0.5); a collapsed
    building — a 7 m rubble ridge across the whole site at x = 26–30 (30 dB) — blocks every link
    that crosses it below its top. Two 2-relay chains west of it (A, C at y = −4 and B, D at
    y = +4, 5 m up) meet at E, which hovers above the ridge (28, 0, 9); F (38, 0, 4) relays on to
    GD. Every route of both sessions (GS → GD twice, one per chain) runs through E (calibration:
    shared_relay), whose two in-links the channel plan keeps on different sub-bands. n = 2.2,
    4 dB shadowing, −100 dBm background; the relays hold (the paper's Fig. 9 compares objectives on
    a fixed relay layout).
    """
    channel = ChannelParams(
        path_loss_exponent=2.2, shadowing_sigma_db=4.0, background_interference_dbm=-100.0,
        extra_attenuation_db=28.0, **_FDM3,
    )
    nodes = (
        Node("GS", "ground", (0.0, 0.0, 0.5)),
        Node("A", "relay", (8.0, -4.0, 5.0), hold=True),
        Node("B", "relay", (8.0, 4.0, 5.0), hold=True),
        Node("C", "relay", (18.0, -4.0, 5.0), hold=True),
        Node("D", "relay", (18.0, 4.0, 5.0), hold=True),
        Node("E", "relay", (28.0, 0.0, 9.0), hold=True),
        Node("F", "relay", (38.0, 0.0, 4.0), hold=True),
        Node("GD", "ground", (45.0, 0.0, 0.5)),
    )
    sessions = (Session("chain_south", "GS", "GD"), Session("chain_north", "GS", "GD"))
    rubble = Obstacle("collapsed_building", (26.0, -15.0, 0.0), (30.0, 15.0, 7.0), loss_db=30.0)
    return Scenario(
        name="s4", nodes=nodes, sessions=sessions,
        bounds=Bounds((-5.0, -15.0, 0.0), (50.0, 15.0, 12.0), kind="open_sky"),
        obstacles=(rubble,), channel=channel,
        description="Paper Scenario 4: mixed ground/aerial relay network after an infrastructure collapse.",
    )


def _chamber(name: str, nodes: tuple[Node, ...], description: str, attenuation_db: float) -> Scenario:
    # Anechoic chamber: free space (n = 2), no shadowing, > 100 dB isolation (no background).
    # seeds are real repetitions: the drones are placed by hand (10 cm per axis) and the radios'
    # readings carry 1 dB of measurement error
    channel = ChannelParams(path_loss_exponent=2.0, extra_attenuation_db=attenuation_db, measurement_noise_db=1.0,
                            **_FDM3)
    return Scenario(
        name=name, nodes=nodes, sessions=paper.office_sessions(),
        bounds=Bounds((0.0, 0.0, 0.0), (15.0, 15.0, 7.0)), channel=channel,
        flight=FlightLimits(max_speed_mps=1.0, max_accel_mps2=2.0, min_separation_m=1.0, start_jitter_m=0.1),
        description=description,
    )


def s5() -> Scenario:
    """Scenario 5: anechoic-chamber flight, crossing sessions, four relays free to fly.

    15 × 15 × 7 m chamber (free space, no background). S1 (2, 2, 2) → D1 (13, 13, 2) and
    S2 (2, 13, 2) → D2 (13, 2, 2) cross on the diagonals; sources and destinations hold. Tests
    motion: the four relays start clustered at the centre (6.5–8.5 m, 2–3 m altitude), where they
    interfere with each other; moving them raises the SINR of the routes they start on by several dB
    (calibration: motion).
    """
    nodes = paper.s5().nodes
    return _chamber("s5", nodes, "Paper Scenario 5: chamber flight, crossing sessions, clustered relays.", 48.0)


def s6() -> Scenario:
    """Scenario 6: anechoic-chamber flight, parallel sessions, relays starting in a row between them.

    Tests motion. S1 (2, 3, 2) → D1 (13, 3, 2) and S2 (2, 12, 2) → D2 (13, 12, 2) run parallel,
    9 m apart. The four relays start in a tight row on the chamber's centre line (6.5–8.5 m,
    y = 7–8, 2–3 m up), where every relay link is interfered by the others; spreading them towards
    the sessions' lines raises the SINR of the routes they start on by several dB (calibration:
    motion).
    """
    nodes = (
        Node("S1", "source", (2.0, 3.0, 2.0), hold=True),
        Node("S2", "source", (2.0, 12.0, 2.0), hold=True),
        Node("R1", "relay", (6.5, 7.0, 2.0)),
        Node("R2", "relay", (8.5, 7.0, 2.0)),
        Node("R3", "relay", (6.5, 8.0, 3.0)),
        Node("R4", "relay", (8.5, 8.0, 3.0)),
        Node("D1", "destination", (13.0, 3.0, 2.0), hold=True),
        Node("D2", "destination", (13.0, 12.0, 2.0), hold=True),
    )
    return _chamber("s6", nodes, "Paper Scenario 6: chamber flight, parallel sessions, relays in a row.", 51.0)


SUFFIX = "_fdm"


def _registered(factory):
    def build() -> Scenario:
        return factory().with_changes(name=factory.__name__ + SUFFIX)

    build.__doc__ = factory.__doc__
    return build


for _factory in (toy, s1, s2, s3, s4, s5, s6):
    register(_factory.__name__ + SUFFIX, _registered(_factory))
