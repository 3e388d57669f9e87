"""Thermal images in the simulator, from per-object temperatures.

Every geom gets one temperature (`geom_temperatures`): an obstacle its own
`Obstacle.temperature_c` when the world sets one (a person, a radiator, a hot machine), and
otherwise the room's ambient temperature plus what the world's temperature sources
(`SensorSource("temperature_c", ...)`, the same sources the simulated environmental sensors
read) add at its position; walls take the sources at their nearest point, the floor sits a
degree under ambient, an outdoor sky far below. A thermal frame is the segmentation render
of the thermal camera looked up in that table, blurred by the optics and given the sensor's
noise (`ThermalCameraConfig`).
"""

from __future__ import annotations

import math

import numpy as np

AMBIENT_C = 21.0  #: indoor air, degrees C (the simulated temperature sensor's ambient)
FLOOR_OFFSET_C = -1.0  #: the floor against the air, degrees C
SKY_C = -20.0  #: a clear sky's apparent temperature, degrees C
ROBOT_C = 30.0  #: the robot's own parts (electronics, motors), degrees C


def _heat(x: float, y: float, sources) -> float:
    return sum(
        s.peak * math.exp(-((x - s.x_m) ** 2 + (y - s.y_m) ** 2) / (2 * s.radius_m**2))
        for s in sources
        if s.sensor == "temperature_c"
    )


def _nearest_on_segment(px, py, a, b) -> tuple[float, float]:
    (ax, ay), (bx, by) = a, b
    dx, dy = bx - ax, by - ay
    t = ((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-12)
    t = min(max(t, 0.0), 1.0)
    return ax + t * dx, ay + t * dy


def geom_temperatures(sim, *, ambient_c: float = AMBIENT_C, sources=()) -> np.ndarray:
    """(ngeom + 1,) float32 temperature of every geom of `sim`, degrees C; the last entry is
    what a pixel that sees no geom shows (the sky outdoors, the air indoors)."""
    import mujoco

    m, world = sim.model, sim.world
    table = np.full(m.ngeom + 1, ambient_c, np.float32)
    table[-1] = SKY_C if world.outdoor else ambient_c
    temperature_sources = [s for s in sources if s.sensor == "temperature_c"]
    for gid in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
        if sim.robot_geom[gid]:
            table[gid] = ROBOT_C
        elif gid == sim.floor_geom:
            table[gid] = ambient_c + FLOOR_OFFSET_C
        elif name.startswith("ob"):
            ob = world.obstacles[int(name[2:])]
            own = getattr(ob, "temperature_c", None)
            table[gid] = (
                own if own is not None else ambient_c + _heat(*ob.pos_m[:2], temperature_sources)
            )
        elif name.startswith("wall"):
            wall = world.walls[int(name[4:])]
            heat = max(
                (_heat(*_nearest_on_segment(s.x_m, s.y_m, wall.start_m, wall.end_m), [s])
                 for s in temperature_sources),
                default=0.0,
            )  # fmt: skip
            table[gid] = ambient_c + heat
    return table


class ThermalRenderer:
    """Renders a robot's thermal camera (`DiffDriveConfig.thermal`) in a `Sim`.

    Args:
        sim: the scene.
        config: the `ThermalCameraConfig`.
        sources: the world's `SensorSource`s (temperature sources warm what is near them).
        ambient_c: the air temperature, degrees C.
        seed: seeds the sensor noise.
    """

    def __init__(self, sim, config, *, sources=(), ambient_c: float = AMBIENT_C, seed: int = 0):
        self.sim, self.config = sim, config
        self.table = geom_temperatures(sim, ambient_c=ambient_c, sources=sources)
        self.rng = np.random.default_rng(seed)

    def render(self) -> np.ndarray:
        """(H, W) float32 temperatures, degrees C, of what the thermal camera sees now."""
        import cv2

        cam = self.config.camera
        geoms = self.sim.render_geoms(cam.name, cam.height_px, cam.width_px)
        image = self.table[geoms]  # -1 (no geom) takes the last entry
        if self.config.blur_px > 0:
            image = cv2.GaussianBlur(image, (0, 0), self.config.blur_px)
        if self.config.noise_c > 0:
            image = image + self.rng.normal(0.0, self.config.noise_c, image.shape)
        return image.astype(np.float32)


__all__ = [
    "AMBIENT_C",
    "FLOOR_OFFSET_C",
    "ROBOT_C",
    "SKY_C",
    "ThermalRenderer",
    "geom_temperatures",
]
