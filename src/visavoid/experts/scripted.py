"""A simple scripted driver: drive forward, veer from near obstacles, spin when blocked.

It reads the laser (or, on robots without one, the simulator's truth scan), so it is an
expert in the DESIGN sense. It is the driver of `visavoid drive` and the demo until the
learned pipelines take over; it is not the paper's VFF navigator.

>>> import numpy as np
>>> from visavoid.robot.interfaces import Observation, Truth
>>> driver = ScriptedDriver(np.linspace(-np.pi / 2, np.pi / 2, 181))
>>> driver.reset(seed=0)
>>> scan = np.full(181, 8.0, np.float32); scan[100:140] = 0.6   # obstacle front-left
>>> cmd = driver.act(Observation(0.0, {}, laser_m=scan))
>>> cmd.w_rad_s < 0   # turns right, away from it
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visavoid._validation import check_range
from visavoid.core.step import ReportingPolicy
from visavoid.experts import read_scan
from visavoid.robot.interfaces import Command, Observation


@dataclass
class ScriptedDriver(ReportingPolicy):
    """Reactive laser driver.

    Args:
        angles_rad: (n,) beam angles of the scan it reads, rad (0 = forward, + = left).
        speed_m_s: cruise speed, m/s.
        yaw_rate_max_deg_s: steering limit, °/s.
        stop_m: spin on the spot when anything within ±35° is closer than this, m.
        influence_m: obstacles farther than this are ignored for steering, m.
        wander_deg_s: amplitude of a slow seeded random steering drift, °/s.
        gain: steering per unit of mean repulsion, rad/s.
    """

    angles_rad: np.ndarray
    speed_m_s: float = 0.2
    yaw_rate_max_deg_s: float = 30.0
    stop_m: float = 0.55
    influence_m: float = 1.8
    wander_deg_s: float = 4.0
    gain: float = 3.0

    name = "scripted"
    expert = True  # it reads the laser or simulator truth

    def __post_init__(self) -> None:
        self.angles_rad = np.asarray(self.angles_rad, dtype=np.float64)
        check_range("ScriptedDriver", "speed_m_s", self.speed_m_s, 0.0, low_open=True)
        check_range("ScriptedDriver", "stop_m", self.stop_m, 0.0, low_open=True)
        check_range("ScriptedDriver", "influence_m", self.influence_m, self.stop_m, low_open=True)
        self.info: dict = {}
        self.reset(seed=0)

    def reset(self, seed: int | None = None) -> None:
        """Forget the spin direction and restart the wander drift from `seed`."""
        self._rng = np.random.default_rng(seed)
        self._spin = 0.0
        self._drift = 0.0

    def _act(self, obs: Observation) -> Command:
        """The command for the scan."""
        scan = read_scan(obs, self.angles_rad, "ScriptedDriver")
        w_max = math.radians(self.yaw_rate_max_deg_s)
        front = np.abs(self.angles_rad) < math.radians(35)
        if scan[front].min() < self.stop_m:
            if self._spin == 0.0:  # choose once, keep it until the way is clear
                left = scan[self.angles_rad > 0].mean()
                right = scan[self.angles_rad < 0].mean()
                self._spin = 1.0 if left >= right else -1.0
            self.info = {"mode": "spin", "front_m": float(scan[front].min())}
            return Command(0.0, self._spin * w_max)
        self._spin = 0.0
        # Repulsion: near beams on the left push right and vice versa.
        near = np.clip(1.0 / scan - 1.0 / self.influence_m, 0.0, None)
        push = -float(np.mean(near * np.sin(self.angles_rad))) * self.gain
        self._drift = 0.95 * self._drift + 0.05 * self._rng.normal()
        w = push + math.radians(self.wander_deg_s) * self._drift * 4
        w = float(np.clip(w, -w_max, w_max))
        self.info = {"mode": "drive", "push": push}
        return Command(self.speed_m_s, w)
