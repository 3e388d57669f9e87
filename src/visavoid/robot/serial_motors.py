"""The motor backend of a real differential-drive robot: wheel speeds over a serial line to
its microcontroller (FumeBot: a Raspberry Pi talking UART to an Arduino driving steppers).

Protocol (ASCII lines, `\\n`-terminated; the microcontroller's firmware implements the
other end):

- `M <left_rpm> <right_rpm>`: run the wheels at these speeds (signed, rpm, 2 decimals);
  the reply is `OK <left_rpm> <right_rpm>` with what the wheels now run, or
  `ERR <reason>`;
- `S`: stop both wheels; the reply is `OK 0 0`;
- `P <pan_deg> <tilt_deg>`: move the camera mount's two servos (FumeBot: SG90s on the same
  microcontroller) to these angles (signed, degrees, 1 decimal, 0 0 looks straight ahead);
  the reply is `OK <pan_deg> <tilt_deg>` with the angles the servos were sent to.

The wheel speeds come from eq. A1 (`visavoid.robot.kinematics.wheel_speeds`) with the
robot's wheel-speed limit, both wheels scaled together. POSIX only (termios); no pyserial.
"""

from __future__ import annotations

import logging
import math
import os
import select
import time

from visavoid.errors import VisavoidError
from visavoid.robot.interfaces import Command
from visavoid.robot.kinematics import body_speeds, rpm, wheel_speeds

log = logging.getLogger("visavoid.serial")

BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400)


class SerialMotorsError(VisavoidError, RuntimeError):
    """The microcontroller does not answer, or answers what the protocol does not allow."""


class SerialMotors:
    """Drive the wheels through a serial device.

    Args:
        device: the serial device, e.g. /dev/ttyACM0 (or a pseudo-terminal in tests).
        config: the robot's differential-drive config (wheel radius, half axle, limits).
        baud: line speed, one of `BAUD_RATES`.
        timeout_s: how long to wait for a reply.

    With a config whose `pan_tilt` is set, `point_camera` drives the camera mount too.
    """

    def __init__(self, device: str, config, *, baud: int = 115200, timeout_s: float = 0.2):
        import termios
        import tty

        if baud not in BAUD_RATES:
            raise ValueError(f"baud must be one of {BAUD_RATES}. Got {baud}.")
        try:
            self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise SerialMotorsError(
                f"Cannot open the motor controller's serial device {device} ({exc.strerror}); "
                "check the cable and that this user may use it (group dialout)."
            ) from None
        tty.setraw(self.fd)
        attrs = termios.tcgetattr(self.fd)
        speed = getattr(termios, f"B{baud}")
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        self.device, self.config, self.timeout_s = device, config, timeout_s
        self._buffer = b""

    def _request(self, line: str) -> str:
        os.write(self.fd, (line + "\n").encode())
        deadline = time.monotonic() + self.timeout_s
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                raise SerialMotorsError(
                    f"No reply from the motor controller on {self.device} within "
                    f"{self.timeout_s} s to {line!r}."
                )
            try:
                chunk = os.read(self.fd, 256)
            except BlockingIOError:
                continue
            self._buffer += chunk
            if len(self._buffer) > 1024:
                raise SerialMotorsError(f"{self.device}: a reply line longer than 1 KiB.")
        reply, _, self._buffer = self._buffer.partition(b"\n")
        return reply.decode("ascii", errors="replace").strip()

    def _wheels(self, reply: str, expected: str = "'OK <left_rpm> <right_rpm>'"):
        parts = reply.split()
        if len(parts) == 3 and parts[0] == "OK":
            try:
                left, right = float(parts[1]), float(parts[2])
            except ValueError:
                pass
            else:
                if math.isfinite(left) and math.isfinite(right):
                    return left, right
        if parts and parts[0] == "ERR":
            raise SerialMotorsError(f"The motor controller refused: {reply[4:]!r}.")
        raise SerialMotorsError(
            f"Unexpected reply {reply!r} from the motor controller; expected {expected}."
        )

    def drive(self, command: Command) -> Command:
        """Run the wheels for `command`; return the body motion they execute (from the
        wheel speeds the controller reports)."""
        left, right, _ = wheel_speeds(command, self.config)
        if left == 0.0 and right == 0.0:
            return self.stop()
        got = self._wheels(self._request(f"M {rpm(left):.2f} {rpm(right):.2f}"))
        to_rad_s = 2.0 * math.pi / 60.0
        return body_speeds(got[0] * to_rad_s, got[1] * to_rad_s, self.config)

    def stop(self) -> Command:
        """Stop both wheels."""
        got = self._wheels(self._request("S"))
        if got != (0.0, 0.0):
            raise SerialMotorsError(f"The motor controller did not stop: it reports {got} rpm.")
        return Command(0.0, 0.0)

    def point_camera(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """Send the pan/tilt servos to these angles (clipped to the mount's range); return
        the angles the controller reports.

        Raises:
            SerialMotorsError: the robot config has no pan/tilt mount, or the controller
                refused or did not answer.
        """
        mount = getattr(self.config, "pan_tilt", None)
        if mount is None:
            raise SerialMotorsError(
                f"The {self.config.name} config has no pan/tilt mount (pan_tilt is None)."
            )
        if not (math.isfinite(pan_deg) and math.isfinite(tilt_deg)):
            raise ValueError(f"Pan and tilt must be finite degrees. Got {pan_deg}, {tilt_deg}.")
        pan, tilt = mount.clip(float(pan_deg), float(tilt_deg))
        return self._wheels(self._request(f"P {pan:.1f} {tilt:.1f}"), "'OK <pan_deg> <tilt_deg>'")

    def close(self) -> None:
        try:
            self.stop()
        except SerialMotorsError as exc:
            log.warning("could not stop the motors on close: %s", exc)
        finally:
            os.close(self.fd)


__all__ = ["BAUD_RATES", "SerialMotors", "SerialMotorsError"]
