"""Geofence geometry: the uploaded fence (mission_type FENCE) as regions of the local horizontal plane.

MAVLink's fence items: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION (param1 = the
polygon's vertex count, consecutive items one polygon), MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION /
_EXCLUSION (param1 = radius, m) and MAV_CMD_NAV_FENCE_RETURN_POINT. A point is inside the fence when
it lies in every inclusion region's union (if there are any) and in no exclusion region.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
POLYGON_COMMANDS = (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
CIRCLE_COMMANDS = (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
FENCE_COMMANDS = (*POLYGON_COMMANDS, *CIRCLE_COMMANDS, M.MAV_CMD_NAV_FENCE_RETURN_POINT)


@dataclass
class Fence:
    """Inclusion/exclusion polygons (vertex arrays, local x east / y north, m) and circles (centre, radius)."""

    include_polygons: list[np.ndarray] = field(default_factory=list)
    exclude_polygons: list[np.ndarray] = field(default_factory=list)
    include_circles: list[tuple[np.ndarray, float]] = field(default_factory=list)
    exclude_circles: list[tuple[np.ndarray, float]] = field(default_factory=list)

    @property
    def empty(self) -> bool:
        return not (self.include_polygons or self.exclude_polygons or self.include_circles or self.exclude_circles)

    def contains(self, xy: Sequence[float]) -> bool:
        p = np.asarray(xy, dtype=float)[:2]
        if self.include_polygons or self.include_circles:
            inside = any(_in_polygon(p, poly) for poly in self.include_polygons) or any(
                float(np.linalg.norm(p - c)) <= r for c, r in self.include_circles)
            if not inside:
                return False
        if any(_in_polygon(p, poly) for poly in self.exclude_polygons):
            return False
        return not any(float(np.linalg.norm(p - c)) < r for c, r in self.exclude_circles)


def _in_polygon(p: np.ndarray, vertices: np.ndarray) -> bool:
    """Even-odd ray casting (points on an edge count as inside or outside, either way)."""
    x, y = p
    inside = False
    n = len(vertices)
    for i in range(n):
        x1, y1 = vertices[i]
        x2, y2 = vertices[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def check_fence_items(items: Sequence) -> str | None:
    """Why a list of fence items is not a fence (None: it is): polygons need >= 3 vertices, each
    polygon's items consecutive with the same count; circles a radius > 0."""
    i = 0
    while i < len(items):
        item = items[i]
        if item.command in POLYGON_COMMANDS:
            count = int(item.param1) if item.param1 == item.param1 else 0
            if count < 3 or i + count > len(items):
                return f"polygon at item {i}: {count} vertices (needs >= 3, all uploaded)"
            group = items[i:i + count]
            if any(g.command != item.command or int(g.param1) != count for g in group):
                return f"polygon at item {i}: its {count} vertices are not consecutive items of one polygon"
            i += count
            continue
        if item.command in CIRCLE_COMMANDS and not item.param1 > 0:
            return f"circle at item {i}: radius {item.param1!r} (needs > 0 m)"
        i += 1
    return None


def fence_from_items(items: Sequence, to_local: Callable[[float, float], np.ndarray]) -> Fence:
    """The fence of checked items; ``to_local(lat_deg, lon_deg)`` maps a vertex to local x, y (m)."""
    fence = Fence()
    i = 0
    while i < len(items):
        item = items[i]
        if item.command in POLYGON_COMMANDS:
            count = int(item.param1)
            vertices = np.array([to_local(g.lat_deg, g.lon_deg)[:2] for g in items[i:i + count]])
            target = fence.include_polygons if item.command == POLYGON_COMMANDS[0] else fence.exclude_polygons
            target.append(vertices)
            i += count
            continue
        if item.command in CIRCLE_COMMANDS:
            circle = (to_local(item.lat_deg, item.lon_deg)[:2], float(item.param1))
            (fence.include_circles if item.command == CIRCLE_COMMANDS[0] else fence.exclude_circles).append(circle)
        i += 1
    return fence
