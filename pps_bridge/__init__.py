"""The Drone Programmable Protocol Stack: run any policy on PX4/ArduPilot drones (or our emulator)."""
