"""`RemoteRobot`: the `Robot` protocol over the link, so any camera policy drives a robot
agent (`visavoid robot-agent`) on another machine, or the simulated one on this machine.

`observe()` returns the newest complete cycle the agent published: one frame of every camera
of the robot config with the same frame index, and that cycle's telemetry (gyro, odometry;
from a simulated agent also the true pose and collision). `apply(command)` sends the command
and returns what the motors executed in the next cycle. There is no laser over the link:
laser policies (vff, scripted) need the robot itself.

One client drives a robot at a time. When another authenticated client takes the robot over,
the agent says so (a `session` notice on the link) and the next `observe` or `apply` raises
`RemoteRobotError`; `close` releases the robot, so the next client may drive at once.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from visavoid.errors import VisavoidError
from visavoid.robot.interfaces import Command, Observation, Odometry, Truth
from visavoid.robot.link import ClientLink, LinkError


class RemoteRobotError(VisavoidError, RuntimeError):
    """The robot agent does not answer, or answers with something this robot cannot use."""


class RemoteRobot:
    """A robot behind a link.

    Args:
        address: the agent's `tcp://HOST:PORT`.
        config: the robot's config (its cameras' names must be the agent's).
        token, server_public, client_key: the link's authentication (see `ClientLink`).
        timeout_s: how long `observe` and `apply` wait for the agent.
    """

    def __init__(
        self,
        address: str,
        config,
        *,
        token: str | None = None,
        server_public=None,
        client_key=None,
        timeout_s: float = 2.0,
    ):
        self.config = config
        self.cameras = tuple(c.name for c in config.cameras)
        self.timeout_s = timeout_s
        self.link = ClientLink(
            address, token=token, server_public=server_public, client_key=client_key
        )
        self._frames: dict[int, dict[str, np.ndarray]] = {}
        self._telemetry: dict[int, dict] = {}
        self._latest: int | None = None
        self._t0: float | None = None
        self._drove = False  # whether the agent named this robot's session as the driver

    # -- receiving -------------------------------------------------------------------
    def _pump(self, timeout_s: float) -> None:
        """Take in what arrived; keep the last few cycles."""
        msg = self.link.recv(timeout_s)
        while msg is not None:
            h = msg.header
            if msg.type == "frame" and h["camera"] in self.cameras:
                with contextlib.suppress(LinkError):  # an image that does not decode: lost
                    self._frames.setdefault(h["frame"], {})[h["camera"]] = msg.image()
            elif msg.type == "telemetry" and isinstance(h.get("executed"), dict):
                ex = h["executed"]
                frame = ex.get("frame")
                if isinstance(frame, int) and all(
                    isinstance(ex.get(k), (int, float)) for k in ("v_m_s", "w_rad_s")
                ):
                    self._telemetry[frame] = h
            elif msg.type == "session":
                self._drove |= self.link.controlling
            msg = self.link.recv(0.0)
        complete = [k for k, v in self._frames.items()
                    if len(v) == len(self.cameras) and k in self._telemetry]  # fmt: skip
        if complete:
            self._latest = max(complete)
        for store in (self._frames, self._telemetry):
            for k in [k for k in store if k < (self._latest or 0) - 5]:
                del store[k]

    def _check_control(self) -> None:
        other = self.link.superseded_by
        if self._drove and other is not None:
            raise RemoteRobotError(
                f"The robot agent says another client took over the robot (session {other}); "
                "this RemoteRobot no longer drives it. Make a new one to drive again."
            )

    def _wait(self, after: int | None) -> int:
        deadline = time.monotonic() + self.timeout_s
        while True:
            self._pump(0.02)
            self._check_control()
            if self._latest is not None and (after is None or self._latest > after):
                return self._latest
            if time.monotonic() > deadline:
                raise RemoteRobotError(
                    f"No complete cycle (frames of {list(self.cameras)} and telemetry) from "
                    f"the robot agent within {self.timeout_s} s: is it running, at this "
                    "address, with the same token or keys and cameras?"
                )

    def observe(self) -> Observation:
        """The newest complete cycle (waits for the first one).

        Raises:
            RemoteRobotError: no cycle came in time, or another client took the robot over.
        """
        self._pump(0.0)
        self._check_control()
        k = self._wait(None) if self._latest is None else self._latest
        return self._observation(k)

    def _observation(self, k: int) -> Observation:
        h = self._telemetry[k]
        r = h["readings"]
        if self._t0 is None:
            self._t0 = r.get("sim_t_s", h["t"])
        t_s = r.get("sim_t_s", h["t"]) - self._t0
        odometry = None
        if "odometry_v_m_s" in r:
            odometry = Odometry(r["odometry_v_m_s"], r.get("odometry_w_rad_s", 0.0))
        truth = None
        if "truth_x_m" in r:
            pose = np.array([r["truth_x_m"], r["truth_y_m"], r["truth_yaw_rad"]])
            truth = Truth(pose=pose, collision=bool(r.get("truth_collision", 0.0)))
        gyro = np.array([0.0, 0.0, r.get("gyro_z_rad_s", 0.0)], np.float32)
        return Observation(
            t_s=round(float(t_s), 9),
            images=dict(self._frames[k]),
            gyro_rad_s=gyro,
            odometry=odometry,
            truth=truth,
        )

    def apply(self, command: Command) -> Command:
        """Send `command`; return what the motors executed in the next complete cycle."""
        if not isinstance(command, Command):
            raise TypeError(f"A remote ground robot takes a Command; got {type(command).__name__}.")
        self._pump(0.0)
        self._check_control()
        before = self._latest
        self.link.send_command("velocity", v_m_s=command.v_m_s, w_rad_s=command.w_rad_s)
        k = self._wait(before)
        ex = self._telemetry[k]["executed"]
        return Command(float(ex["v_m_s"]), float(ex["w_rad_s"]))

    def close(self) -> None:
        try:
            self.link.send_command("stop")
        finally:
            self.link.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["RemoteRobot", "RemoteRobotError"]
