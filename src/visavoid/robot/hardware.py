"""The robot agent's hardware backend: cameras (OpenCV `VideoCapture`, or Picamera2 when it is
installed) and the serial motor controller.

>>> import tempfile, cv2, numpy as np, pathlib
>>> path = str(pathlib.Path(tempfile.mkdtemp()) / "clip.avi")
>>> out = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24))
>>> for _ in range(3): _ = out.write(np.zeros((24, 32, 3), np.uint8))
>>> out.release()
>>> camera = OpenCVCamera(path, width=32, height=24)
>>> camera.read().shape
(24, 32, 3)
>>> camera.close()
"""

from __future__ import annotations

import numpy as np

from visavoid.errors import VisavoidError
from visavoid.robot.interfaces import Command


class CameraError(VisavoidError, RuntimeError):
    """A camera cannot be opened or stops delivering frames."""


class OpenCVCamera:
    """A camera (or a video file, for tests) through OpenCV's `VideoCapture`.

    Args:
        source: a device index (0 for /dev/video0), a device path or a video file.
        width, height: the frame size asked for, px; frames of another size are resized.
        grayscale: deliver grey frames (as three equal channels).
    """

    def __init__(self, source=0, *, width: int = 320, height: int = 240, grayscale=False):
        import cv2

        self.cap = cv2.VideoCapture(source)
        if not self.cap.isOpened():
            raise CameraError(
                f"Cannot open camera {source!r}: check that it is connected and not in use "
                "(`v4l2-ctl --list-devices` lists cameras), or give another --camera."
            )
        self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self.source, self.size, self.grayscale = source, (width, height), grayscale

    def read(self) -> np.ndarray:
        """The next frame, (height, width, 3) uint8 RGB."""
        import cv2

        ok, bgr = self.cap.read()
        if not ok or bgr is None:
            raise CameraError(f"Camera {self.source!r} delivered no frame.")
        if (bgr.shape[1], bgr.shape[0]) != self.size:
            bgr = cv2.resize(bgr, self.size, interpolation=cv2.INTER_AREA)
        if self.grayscale:
            grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
            return np.repeat(grey[:, :, None], 3, axis=2)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        self.cap.release()


class Picamera2Camera:
    """The Raspberry Pi camera through Picamera2 (installed with the OS on a Pi)."""

    def __init__(self, *, width: int = 320, height: int = 240, grayscale=False):
        try:
            from picamera2 import Picamera2
        except ImportError:
            raise CameraError(
                "Picamera2 is not installed: on Raspberry Pi OS `sudo apt install "
                "python3-picamera2`, or use an OpenCV camera (--camera 0)."
            ) from None
        self.cam = Picamera2()
        config = self.cam.create_video_configuration(
            main={"size": (width, height), "format": "RGB888"}
        )
        self.cam.configure(config)
        self.cam.start()
        self.grayscale = grayscale

    def read(self) -> np.ndarray:  # pragma: no cover - needs a Pi
        frame = np.ascontiguousarray(self.cam.capture_array()[:, :, :3])
        if self.grayscale:
            grey = frame.mean(axis=2).astype(np.uint8)
            return np.repeat(grey[:, :, None], 3, axis=2)
        return frame

    def close(self) -> None:  # pragma: no cover - needs a Pi
        self.cam.stop()


class LeptonUVCCamera:
    """A FLIR Lepton 3 on a USB (UVC) breakout board, radiometric: 160x120 frames of 16-bit
    centikelvin through OpenCV (`CAP_PROP_CONVERT_RGB` off, Y16).

    Args:
        source: the device index or path (`v4l2-ctl --list-devices`).
        fps: the frames per second the agent sends (the Lepton delivers about 9).
    """

    def __init__(self, source=1, *, fps: float = 9.0):
        import cv2

        self.cap = cv2.VideoCapture(source)
        if not self.cap.isOpened():
            raise CameraError(
                f"Cannot open the thermal camera {source!r}: check that it is connected "
                "(`v4l2-ctl --list-devices`), or leave --thermal out."
            )
        self.cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*"Y16 "))
        self.cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        self.source, self.fps = source, fps

    @staticmethod
    def to_celsius(raw: np.ndarray) -> np.ndarray:
        """(H, W) float32 degrees C of a radiometric frame in centikelvin.

        >>> LeptonUVCCamera.to_celsius(np.array([[29315, 30815]], np.uint16)).tolist()
        [[20.0, 35.0]]

        Raises:
            CameraError: the frame is not 16-bit single-channel (radiometry is off).
        """
        raw = np.asarray(raw)
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise CameraError(
                f"The thermal camera sent {raw.dtype} {raw.shape} frames, not 16-bit "
                "radiometric ones: enable radiometry (TLinear) on the Lepton's board."
            )
        return (raw.astype(np.float32) / 100.0 - 273.15).round(2)

    def read(self) -> np.ndarray:  # pragma: no cover - needs a Lepton
        ok, raw = self.cap.read()
        if not ok or raw is None:
            raise CameraError(f"The thermal camera {self.source!r} delivered no frame.")
        return self.to_celsius(raw.reshape(raw.shape[0], -1).view(np.uint16)
                               if raw.dtype == np.uint8 else raw)  # fmt: skip

    def close(self) -> None:
        self.cap.release()


class HardwareBackend:
    """Cameras and motors of a real robot, for `RobotAgent`.

    Args:
        cameras: camera name -> camera (`OpenCVCamera`, `Picamera2Camera`).
        motors: the motor controller (`SerialMotors`), or None to drive nothing (a camera
            rig on a bench). When its config has a pan/tilt mount, the agent's camera
            commands move it.
        thermal: a thermal camera (`LeptonUVCCamera`, or anything with `read() -> degrees
            C` and `fps`), sent as the camera "thermal", or None.
    """

    def __init__(self, cameras: dict, motors=None, *, thermal=None):
        if not cameras:
            raise ValueError("HardwareBackend needs at least one camera.")
        self.cameras, self.motors, self.thermal = dict(cameras), motors, thermal
        if motors is not None and getattr(motors.config, "pan_tilt", None) is not None:
            self.point_camera = motors.point_camera
        if thermal is not None:
            self.thermal_fps = float(thermal.fps)
            self.capture_thermal = lambda: {"thermal": thermal.read()}

    def capture(self) -> dict[str, np.ndarray]:
        return {name: cam.read() for name, cam in self.cameras.items()}

    def drive(self, command: Command) -> Command:
        if self.motors is None:
            return Command(0.0, 0.0)
        return self.motors.drive(command)

    def command_now(self, command: Command) -> Command:
        """Set the motors at once (the agent calls this when a command arrives between
        cycles)."""
        return self.drive(command)

    def readings(self) -> dict[str, float]:
        return {}

    def close(self) -> None:
        for cam in self.cameras.values():
            cam.close()
        if self.thermal is not None:
            self.thermal.close()
        if self.motors is not None:
            self.motors.close()


__all__ = ["CameraError", "HardwareBackend", "LeptonUVCCamera", "OpenCVCamera", "Picamera2Camera"]
