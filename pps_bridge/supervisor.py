"""The supervisor: who flies the vehicle now, checked every cycle of the node's loop.

Each cycle it reads the vehicle's mode, armed state, heartbeat age and telemetry age (the motion
driver's receive thread keeps them) and the ages of the peers and of the solution, and decides:

* ``ok``: the node commands (the autopilot in OFFBOARD / GUIDED, setpoints streamed);
* ``hold``: a lost heartbeat, stale telemetry (LOCAL_POSITION_NED older than ``telemetry_timeout_s``
  while heartbeats still arrive), lost peers or a stale solution: the autopilot's own hold mode
  (LOITER), setpoints stopped; back to ``ok`` when every reason clears;
* ``land``: still unresolved ``land_after_s`` after the trouble began (trouble that clears and
  comes back within ``Watchdog.clear_after_s`` keeps the first start: a flapping link escalates);
* ``pilot``: the vehicle left the mode the node last put it in, without the node asking (a pilot's
  switch, a GCS's SET_MODE, the autopilot's own failsafe): the node stops commanding for good and
  never changes the mode again — it does not fight the pilot.

Mode changes are never waited for: a DO_SET_MODE goes out, the heartbeat says when it took, and it
is sent again every ``request_every_s`` until it does (no retry loop blocks the control period).
With no heartbeat for ``vehicle_lost_s`` the vehicle is *lost* (logged once): requests slow to
one every ``lost_request_every_s``, and once it should be landing the node's work is over. The
timings and the autopilots' own failsafes are in docs/pps_bridge.md.
"""

from __future__ import annotations

import logging
import math
import time

from pps_bridge.modes import EXTERNAL_MODE, HOLD_MODE, LAND_MODE
from pps_bridge.motion_driver import MavlinkMotionDriver
from pps_bridge.node_stats import NodeStats
from pps_bridge.oplog import log_event
from pps_bridge.safety import SAFE_HOLD, SAFE_LAND, SAFE_OK, Watchdog

SAFE_PILOT = "pilot"
SUPERVISOR_STATES = (SAFE_OK, SAFE_HOLD, SAFE_LAND, SAFE_PILOT)
log = logging.getLogger("pps_bridge.supervisor")


class Supervisor:
    """See the module docstring. ``check(...)`` once per loop cycle; ``state`` is the answer."""

    def __init__(self, driver: MavlinkMotionDriver | None, watchdog: Watchdog, stats: NodeStats, *,
                 request_every_s: float = 0.5, lost_request_every_s: float = 2.0, vehicle_lost_s: float | None = None,
                 proof_s: float = 1.2) -> None:
        self.driver, self.watchdog, self.stats = driver, watchdog, stats
        self.request_every_s, self.lost_request_every_s = float(request_every_s), float(lost_request_every_s)
        self.vehicle_lost_s = (watchdog.heartbeat_timeout_s + watchdog.land_after_s + 5.0 if vehicle_lost_s is None
                               else float(vehicle_lost_s))
        self.proof_s = float(proof_s)  # PX4 wants the setpoint stream > 1 s before OFFBOARD
        self.state = SAFE_OK
        self.reason = ""
        self.want: str | None = None  # the mode the node put (or is putting) the vehicle in
        self._confirmed = False  # the vehicle reported ``want`` since it was asked for
        self._next_request_s = -math.inf
        self.vehicle_lost = False

    @property
    def commanding(self) -> bool:
        """The node flies the vehicle now (no failsafe, no pilot)."""
        return self.state == SAFE_OK

    def take_control(self, now: float | None = None) -> None:
        """The mission starts with the vehicle in external control (what ``fly_to_start`` left it in)."""
        if self.driver is not None and self.driver.personality is not None:
            self._ask(EXTERNAL_MODE[self.driver.personality], now)

    def _ask(self, mode: str, now: float | None = None, delay_s: float = 0.0) -> None:
        now = time.monotonic() if now is None else now
        self.want, self._confirmed = mode, False
        self._next_request_s = now + delay_s

    def check(self, now: float, peer_age_s: float, solution_age_s: float) -> str:
        d = self.driver
        if self.state == SAFE_PILOT:
            return self.state
        if d is not None and self._pilot_took_over():
            self._enter(SAFE_PILOT, f"vehicle left {self.want} for {d.mode} without the node asking", now)
            return self.state
        hb_age = 0.0 if d is None else d.heartbeat_age_s()
        tel_age = 0.0 if d is None or d.telemetry is None else now - d.telemetry.received_s
        state = self.watchdog.check(now, hb_age, peer_age_s, solution_age_s, telemetry_age_s=tel_age)
        if state != self.state and not (self.state == SAFE_LAND and state != SAFE_LAND):
            self._enter(state, self.watchdog.reason, now)  # (once landing, never back by itself)
        self._request(now, hb_age)
        return self.state

    def _pilot_took_over(self) -> bool:
        d = self.driver
        assert d is not None
        if d.mode == self.want:
            self._confirmed = True
            return False
        if not self._confirmed or self.want is None:
            return False
        # landed and disarmed after a land failsafe: PX4 shows Hold then, which is no pilot's doing
        return not (self.state == SAFE_LAND and not d.armed)

    def _enter(self, state: str, reason: str, now: float) -> None:
        old, self.state, self.reason = self.state, state, reason
        self.stats.failsafe_events.append((now, state, reason))
        level = logging.INFO if state == SAFE_OK else logging.ERROR if state == SAFE_LAND else logging.WARNING
        log_event(log, level, f"supervisor_{state}", was=old, reason=reason or "cleared",
                  mode=None if self.driver is None else self.driver.mode)
        d = self.driver
        if d is None or d.personality is None:
            return
        if state == SAFE_PILOT:
            d.stop_streaming()  # hands off: no setpoint, no mode change from here on
            self.want = None
        elif state == SAFE_HOLD:
            d.stop_streaming()
            self._ask(HOLD_MODE[d.personality], now)
        elif state == SAFE_LAND:
            d.stop_streaming()
            self._ask(LAND_MODE[d.personality], now)
        elif state == SAFE_OK and old == SAFE_HOLD:  # back to external control: stream, then switch
            d.resume_streaming()
            self._ask(EXTERNAL_MODE[d.personality], now, self.proof_s if d.personality == "px4" else 0.0)

    def _request(self, now: float, heartbeat_age_s: float) -> None:
        """Send the wanted mode again where the vehicle does not show it yet (never waits)."""
        d = self.driver
        if d is None or self.want is None or d.personality is None:
            return
        lost = heartbeat_age_s > self.vehicle_lost_s
        if lost != self.vehicle_lost:
            self.vehicle_lost = lost
            log_event(log, logging.ERROR if lost else logging.INFO, "vehicle_lost" if lost else "vehicle_back",
                      heartbeat_age_s=round(heartbeat_age_s, 2), wanted=self.want)
        if d.mode == self.want or now < self._next_request_s:
            return
        d.request_mode(self.want)
        self.stats.mode_requests += 1
        self._next_request_s = now + (self.lost_request_every_s if lost else self.request_every_s)

    def finished(self) -> bool:
        """Nothing left for the node to do with its vehicle: it landed (or is lost) after a land failsafe."""
        if self.state != SAFE_LAND:
            return False
        d = self.driver
        return d is None or self.vehicle_lost or (not d.armed and d.mode in (LAND_MODE.get(d.personality or "", ""),
                                                                             HOLD_MODE.get(d.personality or "", "")))
