"""The robot agent: the program on the robot that serves camera frames and telemetry over the
link and drives the motors with the commands it receives.

Each cycle (at `rate_hz`) the agent takes the newest valid command (velocity or WASD keys),
drives the motors with it, or stops them when no valid command arrived for `watchdog_s`
(0.5 s), then captures a frame per camera and publishes the frames and a telemetry message
(the executed command, the watchdog state, the backend's readings).

A backend is the robot's hardware behind three calls: `capture() -> {camera: RGB image}`,
`drive(Command) -> Command` (returns what the motors execute) and `readings() -> {name:
number}`, plus `close()`. Optional: `point_camera(pan_deg, tilt_deg)` for a pan/tilt mount
(the link's "camera" commands), and `capture_thermal() -> {camera: temperatures, degrees C}`
with `thermal_fps` for a thermal camera (sent as grey PNG frames with their scale, at that
rate). `SimBackend` wraps a simulated robot, so the whole path runs on one machine; in its
readings it also reports the simulator's truth (pose, collision) for evaluation.

A "capture" command sets the frames sent: their size (resized on the robot), grey or
colour (grey frames go as one-channel images, about a third smaller), and frames per
second (at most the cycle rate; the motors still run every cycle).

The agent needs only numpy, OpenCV and pyzmq, plus the backend's own packages: importing
this module imports neither MuJoCo nor the simulator (`SimBackend` imports them when made).
"""

from __future__ import annotations

import logging
import time
from typing import Protocol

import numpy as np

from visavoid.errors import ConfigError
from visavoid.robot.fumebot_keys import keys_command
from visavoid.robot.interfaces import Command
from visavoid.robot.link import AgentLink, Message
from visavoid.robot.specs import AerialConfig, robot_config

log = logging.getLogger("visavoid.agent")

STOP = Command(0.0, 0.0)


class Backend(Protocol):
    """The robot's cameras and motors."""

    def capture(self) -> dict[str, np.ndarray]: ...

    def drive(self, command: Command) -> Command: ...

    def readings(self) -> dict[str, float]: ...

    def close(self) -> None: ...


def command_of(msg: Message, config=None) -> Command:
    """The motor command a link command asks for (a manoeuvre is for the aerial robot)."""
    h = msg.header
    if h["kind"] == "velocity":
        return Command(float(h["v_m_s"]), float(h["w_rad_s"]))
    if h["kind"] == "keys":
        return keys_command(h["keys"], config)
    if h["kind"] in ("stop", "release"):  # a release ends the client's session, stopped
        return STOP
    raise ValueError(f"A ground robot cannot fly manoeuvre {h.get('manoeuvre')!r}.")


class Watchdog:
    """Expires when `feed` was not called for `timeout_s` (from the start too)."""

    def __init__(self, timeout_s: float = 0.5, clock=time.monotonic):
        if not timeout_s > 0:
            raise ConfigError(f"The watchdog timeout must be above 0 s. Got {timeout_s}.")
        self.timeout_s, self.clock = timeout_s, clock
        self.last = -float("inf")

    def feed(self) -> None:
        self.last = self.clock()

    @property
    def expired(self) -> bool:
        return self.clock() - self.last > self.timeout_s


class RobotAgent:
    """Serve a backend over an `AgentLink`.

    Args:
        backend: the robot's cameras and motors.
        link: the agent end of the link (its address, token or keys).
        rate_hz: cycles per second (frames per camera per second).
        watchdog_s: stop the motors when no valid command came for this long, s.
        encoding: frame encoding ("jpeg" or "png").
        motion_config: the robot config for WASD keys (FumeBot's motions by default).
        monitor: an `AlertMonitor` fed every cycle's readings (its notifiers run on the
            robot); the telemetry then carries `alerts_active`.
        clock: the monotonic clock of the cycles and the watchdog, s (tests pass a fake one).
        sleep: waits out what is left of a cycle once the link's wait for commands returns
            (nothing on the real clock; a fake clock's `sleep` moves it).

    Raises:
        ConfigError: (a ValueError) `rate_hz` outside (0, 200] or `watchdog_s` not above 0.
    """

    def __init__(
        self,
        backend: Backend,
        link: AgentLink,
        *,
        rate_hz: float = 20.0,
        watchdog_s: float = 0.5,
        encoding: str = "jpeg",
        motion_config=None,
        monitor=None,
        clock=time.monotonic,
        sleep=time.sleep,
    ):
        if not 0 < rate_hz <= 200:
            raise ConfigError(f"rate_hz must be in (0, 200]. Got {rate_hz}.")
        self.backend, self.link = backend, link
        self.period_s = 1.0 / rate_hz
        self.clock, self.sleep = clock, sleep
        self.watchdog = Watchdog(watchdog_s, clock=clock)
        self.encoding, self.motion_config, self.monitor = encoding, motion_config, monitor
        self.rate_hz = float(rate_hz)
        self._t0 = clock()
        self.command = STOP
        self.executed = STOP
        self.frame = 0
        self.stops = 0  # cycles driven with the motors stopped by the watchdog
        #: the frames sent: size (None: as captured), grey or colour, frames per second
        self.capture = {"width": None, "height": None, "grayscale": False, "fps": self.rate_hz}
        self.camera_target: tuple[float, float] | None = None  # the mount's last target
        self.thermal_frames = 0

    def _take(self, msg: Message) -> Command | None:
        """Obey one valid command: a motion command is returned (it feeds the watchdog); a
        camera or capture command is carried out here and None returned."""
        kind = msg.header["kind"]
        if kind == "camera":
            point = getattr(self.backend, "point_camera", None)
            if point is None:
                log.warning("camera command not obeyed: this robot has no pan/tilt mount")
                return None
            try:
                self.camera_target = point(msg.header["pan_deg"], msg.header["tilt_deg"])
            except ValueError as exc:
                log.warning("camera command not obeyed: %s", exc)
            return None
        if kind == "capture":
            h = msg.header
            fps = min(float(h["fps"]), self.rate_hz)
            self.capture = {"width": h["width"], "height": h["height"],
                            "grayscale": h["grayscale"], "fps": fps}  # fmt: skip
            log.info("capture set to %s", self.capture)
            return None
        try:
            return command_of(msg, self.motion_config)
        except ValueError as exc:
            log.warning("command not obeyed: %s", exc)
            return None

    def _due(self, fps: float) -> bool:
        """Whether this cycle sends a frame of a stream at `fps` (evenly spread over cycles)."""
        ratio = min(1.0, fps / self.rate_hz)
        return int((self.frame + 1) * ratio) > int(self.frame * ratio)

    def _prepare(self, image: np.ndarray) -> np.ndarray:
        import cv2

        c = self.capture
        if c["width"] and (image.shape[1], image.shape[0]) != (c["width"], c["height"]):
            image = cv2.resize(image, (c["width"], c["height"]), interpolation=cv2.INTER_AREA)
        if c["grayscale"] and image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return image

    def _send_frames(self, now: float) -> None:
        if self._due(self.capture["fps"]):
            for camera, image in self.backend.capture().items():
                self.link.send_frame(self._prepare(image), camera=camera, frame=self.frame,
                                     capture_t=now, encoding=self.encoding)  # fmt: skip
        thermal = getattr(self.backend, "capture_thermal", None)
        if thermal is not None and self._due(float(getattr(self.backend, "thermal_fps", 9.0))):
            from visavoid.robot.thermal import to_grey

            for camera, temperature in thermal().items():
                grey, scale = to_grey(temperature)
                self.link.send_frame(grey, camera=camera, frame=self.frame, capture_t=now,
                                     encoding="png", scale_c=scale)  # fmt: skip
                self.thermal_frames += 1

    def step(self) -> Command:
        """One cycle: commands in, motors, frames and telemetry out; returns what executed."""
        while (msg := self.link.recv_command(0.0)) is not None:
            command = self._take(msg)
            if command is not None:
                self.command = command
                self.watchdog.feed()
        stopped = self.watchdog.expired
        if stopped:
            self.command = STOP
            self.stops += 1
        self.executed = self.backend.drive(self.command)
        self._send_frames(time.time())
        readings = dict(self.backend.readings())
        readings["watchdog_stopped"] = float(stopped)
        if self.monitor is not None:
            self.monitor.update(readings, t_s=self.clock() - self._t0)
            readings["alerts_active"] = float(len(self.monitor.active))
        self.link.send_telemetry(
            readings,
            executed={
                "v_m_s": self.executed.v_m_s,
                "w_rad_s": self.executed.w_rad_s,
                "frame": self.frame,
            },
        )
        self.frame += 1
        return self.executed

    def _between_cycles(self, t_next: float) -> None:
        """Until `t_next`: take commands as they come. A backend with `command_now` (real
        motors) is commanded at once, without waiting for the next cycle; a telemetry
        message (`executed` with `"frame": None`) says when."""
        while (left := t_next - self.clock()) > 0:
            msg = self.link.recv_command(left)
            if msg is None:  # the link waited `left`; on a fake clock no time passed yet
                self.sleep(max(0.0, t_next - self.clock()))
                return
            command = self._take(msg)
            if command is None:
                continue
            self.command = command
            self.watchdog.feed()
            now = getattr(self.backend, "command_now", None)
            executed = now(command) if now is not None else command
            self.link.send_telemetry(
                {"between_cycles": 1.0},
                executed={"v_m_s": executed.v_m_s, "w_rad_s": executed.w_rad_s, "frame": None},
            )

    def run(self, *, seconds: float | None = None, stop=None) -> None:
        """Cycle at `rate_hz` for `seconds` (None: until `stop()` returns True or Ctrl-C).

        A cycle that ends late starts the next one at once and drops the ones it missed
        instead of running them back to back: the streams never go faster than their rates
        (a busy machine sends fewer frames, not a burst of them)."""
        t_end = None if seconds is None else self.clock() + seconds
        t_next = self.clock()
        try:
            while (t_end is None or self.clock() < t_end) and not (stop and stop()):
                self.step()
                t_next = max(t_next + self.period_s, self.clock())
                self._between_cycles(t_next)
        except KeyboardInterrupt:  # pragma: no cover - interactive
            log.info("agent stopped by the user")
        finally:
            self.backend.drive(STOP)


class SimBackend:
    """A simulated ground robot as the agent's hardware (one control step per `drive`).

    Args:
        world: the world.
        robot: "pioneer", "fumebot" or a ground robot config.
        seed, start: as for `make_sim_robot`.
        sources: `SensorSource`s in the world; the readings then hold every environmental
            sensor at the robot's position.
    """

    def __init__(self, world, robot="pioneer", *, seed: int = 0, start=None, sources=()):
        from visavoid.sim.sim_robot import make_sim_robot  # the simulator, only when asked for

        config = robot_config(robot) if isinstance(robot, str) else robot
        if isinstance(config, AerialConfig):
            raise ConfigError("SimBackend drives a ground robot (pioneer or fumebot).")
        self.robot = make_sim_robot(world, config, seed=seed, start=start)
        self.sources = tuple(sources)
        self.obs = self.robot.observe()
        if config.pan_tilt is not None:
            self.point_camera = self.robot.point_camera
        if config.thermal is not None:
            self.thermal_fps = config.thermal.fps
            self.capture_thermal = lambda: {
                config.thermal.camera.name: self.robot.thermal_image(self.sources)
            }

    def capture(self) -> dict[str, np.ndarray]:
        return dict(self.obs.images)

    def drive(self, command: Command) -> Command:
        executed = self.robot.apply(command)
        self.obs = self.robot.observe()
        return executed

    def readings(self) -> dict[str, float]:
        obs = self.obs
        out = {"sim_t_s": float(obs.t_s)}
        if obs.odometry is not None:
            out["odometry_v_m_s"] = float(obs.odometry.v_m_s)
            out["odometry_w_rad_s"] = float(obs.odometry.w_rad_s)
        out["gyro_z_rad_s"] = float(obs.gyro_rad_s[2])
        angles = self.robot.camera_angles_deg
        if angles is not None:
            out["camera_pan_deg"], out["camera_tilt_deg"] = angles
        if obs.truth is not None:
            x, y, yaw = (float(v) for v in obs.truth.pose)
            out.update(truth_x_m=x, truth_y_m=y, truth_yaw_rad=yaw,
                       truth_collision=float(obs.truth.collision))  # fmt: skip
            if self.sources:
                from visavoid.robot.telemetry import simulated_readings

                out.update(simulated_readings(x, y, self.sources))
        return out

    def close(self) -> None:
        self.robot.close()


__all__ = ["STOP", "Backend", "RobotAgent", "SimBackend", "Watchdog", "command_of", "keys_command"]
