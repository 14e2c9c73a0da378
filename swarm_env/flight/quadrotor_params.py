"""Physical parameters of the quadrotor, read from our URDF so that the file is the one source.

Mass and inertia come from the standard ``<inertial>`` element (PyBullet is told to use them with
``URDF_USE_INERTIA_FROM_FILE``); rotor constants come from our ``<rotor_model>`` element, which
PyBullet ignores. See ``assets/quadrotor.urdf`` for how the numbers were derived.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from swarm_env.flight.base import GRAVITY_MPS2


def default_urdf_path() -> Path:
    return Path(str(resources.files("swarm_env.flight").joinpath("assets/quadrotor.urdf")))


@dataclass(frozen=True)
class QuadrotorParams:
    """Rigid body and rotor constants (SI). Rotor order: front-right, rear-left, front-left, rear-right."""

    mass_kg: float
    inertia_kgm2: tuple[float, float, float]  # principal moments about body x (forward), y (left), z (up)
    arm_length_m: float  # centre to rotor axis; motor-to-motor diagonal is twice this
    thrust_coeff_n_per_radps2: float  # k_f: T = k_f w^2
    torque_coeff_nm_per_radps2: float  # k_m: yaw reaction = k_m w^2
    max_rotor_speed_radps: float
    motor_time_constant_s: float
    drag_coeff_n_s_per_m: float  # airframe drag F = -c (1 + |v|) v (PyBullet's damping law)
    spin_directions: tuple[int, int, int, int]  # +1 = counter-clockwise seen from above

    @property
    def max_rotor_thrust_n(self) -> float:
        return self.thrust_coeff_n_per_radps2 * self.max_rotor_speed_radps**2

    @property
    def hover_rotor_thrust_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2 / 4.0

    @property
    def thrust_to_weight(self) -> float:
        return 4.0 * self.max_rotor_thrust_n / (self.mass_kg * GRAVITY_MPS2)

    @property
    def rotor_positions_m(self) -> np.ndarray:
        """(4, 3) rotor hub positions in the body frame (x forward, y left, z up), X configuration."""
        a = self.arm_length_m / math.sqrt(2.0)
        return np.array([[a, -a, 0.0], [-a, a, 0.0], [a, a, 0.0], [-a, -a, 0.0]])

    @classmethod
    def from_urdf(cls, path: str | Path | None = None) -> QuadrotorParams:
        root = ET.parse(path or default_urdf_path()).getroot()
        inertial = root.find("./link/inertial")
        rotor = root.find("./rotor_model")
        if inertial is None or rotor is None:
            raise ValueError(f"{path}: a URDF with one link's <inertial> and a <rotor_model> is required")
        mass = float(inertial.find("mass").attrib["value"])  # type: ignore[union-attr]
        inertia = inertial.find("inertia").attrib  # type: ignore[union-attr]
        spins = tuple(int(s) for s in rotor.attrib["spin_directions"].split())
        return cls(
            mass_kg=mass,
            inertia_kgm2=(float(inertia["ixx"]), float(inertia["iyy"]), float(inertia["izz"])),
            arm_length_m=float(rotor.attrib["arm_length_m"]),
            thrust_coeff_n_per_radps2=float(rotor.attrib["thrust_coeff_n_per_radps2"]),
            torque_coeff_nm_per_radps2=float(rotor.attrib["torque_coeff_nm_per_radps2"]),
            max_rotor_speed_radps=float(rotor.attrib["max_rotor_speed_radps"]),
            motor_time_constant_s=float(rotor.attrib["motor_time_constant_s"]),
            drag_coeff_n_s_per_m=float(rotor.attrib["drag_coeff_n_s_per_m"]),
            spin_directions=spins,  # type: ignore[arg-type]
        )
