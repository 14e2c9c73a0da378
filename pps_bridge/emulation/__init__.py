"""The vehicle emulator's parts, one concern per module (`pps_bridge.emulator` puts them together).

* `params`: the parameter table, with each parameter's range (PARAM_SET outside it is refused).
* `mission`: the mission protocol (upload, download, clear) for missions and geofences.
* `navigation`: what the autonomous modes fly (RTL, missions, goto).
* `fence`: geofence geometry (inclusion/exclusion polygons and circles) over the local frame.
* `sticks`: RC_CHANNELS_OVERRIDE / MANUAL_CONTROL as stick inputs.
* `telemetry`: attitude from the flight state, GPS and sensor-health fields.
* `geo`: the flat-earth map between latitude/longitude and the local frame around home.
"""
