"""A video of one closed-loop trial: what the robot saw, what it computed, where it went.

Each frame holds, left, the top-down map with the path so far, the robot's outline, its
cameras' fields of view and the arc its command would drive for the next 3 s; right, both
camera views (upscaled) with the flow field drawn on them and, below, a heading gauge with
the chosen heading rate, the policy's mode, the time and a banner once the robot collides.

The map's background (world, obstacles, axes) is drawn once with matplotlib; each frame
copies it and draws the path and pose with OpenCV through the map's world-to-pixel
transform, so a frame costs about 10 ms. The trial is the one `run_trial` runs for
the same `TrialSpec` (the same world, robot and policy factories, the same loop), so the
numbers of `VideoResult.trial` match `run_trial(spec)`'s, step times aside.

Flow arrows are the policy's own flow when it reports one (`info["vectors"]`, the
derotated, smoothed and subsampled field its network reads, as `nnoa` does while driving);
otherwise, with `own_flow`, the video measures the same field with its own pipeline and
draws it in another colour, marked as not used by the policy.

>>> import tempfile, pathlib
>>> spec = TrialSpec(policy="scripted", world="corridor", start=0, duration_s=1.0)
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.mp4"
>>> result = record_trial(spec, out, hold_end_s=0.0)
>>> result.frames, result.trial.steps, result.collided   # a frame per step and the start
(11, 10, False)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from visavoid._validation import check_range
from visavoid.evaluation.trials import TrialResult, TrialSpec
from visavoid.tasks.ground import GroundTask

VIDEO_SUFFIXES = (".mp4", ".gif")

# colours, RGB
PATH_RGB = (230, 0, 230)  #: the path so far on the map
ROBOT_RGB = (31, 119, 180)  #: the robot's outline and heading
ARC_RGB = (0, 170, 0)  #: the arc the current command drives
POLICY_FLOW_RGB = (60, 255, 60)  #: flow the policy computed and used
OWN_FLOW_RGB = (255, 210, 40)  #: flow the video measured itself (the policy reads none)
COLLISION_RGB = (220, 30, 30)
_HUD_RGB = (28, 28, 32)
_MODE_RGB = {"drive": (90, 220, 90), "recovery": (255, 160, 40), "failsafe": (255, 160, 40)}
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_AA = cv2.LINE_AA
_SHIFT = 4  # sub-pixel bits of cv2 drawing coordinates


@dataclass(frozen=True)
class VideoResult:
    """A recorded trial.

    Attributes:
        path: the video file.
        frames: frames written (the start, one per control step, and the held last frame).
        size_px: (width, height) of a frame, px.
        fps: frames per second of the video.
        wall_s: wall time of the whole recording (simulation, drawing, encoding), s.
        trial: the trial's numbers and path, as `run_trial` returns them.
    """

    path: Path
    frames: int
    size_px: tuple[int, int]
    fps: float
    wall_s: float
    trial: TrialResult

    @property
    def collided(self) -> bool:
        return self.trial.collided

    def summary(self) -> dict:
        """JSON-able numbers: the video's, then the trial's (`TrialResult.summary()`)."""
        return {
            "video": str(self.path),
            "frames": self.frames,
            "size_px": list(self.size_px),
            "fps": self.fps,
            "video_s": round(self.frames / self.fps, 3),
            "wall_s": round(self.wall_s, 2),
            **self.trial.summary(),
        }


def subsampled_points_px(pipeline, camera: str) -> np.ndarray:
    """(rows / subsample, cols / subsample, 2) image positions of a camera's subsampled field.

    The pipeline reduces its filtered grid by block means; the positions of its vectors are
    the block means of the grid points, in the full image, px.
    """
    points = pipeline.points_px(camera)
    sub = pipeline.config.subsample
    rows, cols = points.shape[0] // sub, points.shape[1] // sub
    return cv2.resize(points, (cols, rows), interpolation=cv2.INTER_AREA)


def draw_vectors(
    image: np.ndarray,
    points_px: np.ndarray,
    vectors: np.ndarray,
    *,
    image_scale: float = 1.0,
    arrow_scale: float = 2.0,
    colour: tuple[int, int, int] = POLICY_FLOW_RGB,
) -> np.ndarray:
    """Draw flow `vectors` as arrows on `image` in place; return it.

    Like `FlowPipeline.draw_flow`, but for any field (e.g. the subsampled one a policy
    reads) and on an image upscaled by `image_scale`.

    Args:
        image: (H, W, 3) uint8, drawn on in place.
        points_px: (..., 2) arrow tails in the original image, px.
        vectors: (..., 2) flow at those points, px per frame (original image).
        image_scale: how much larger `image` is than the original.
        arrow_scale: arrow length per px of flow, in original-image px.
        colour: RGB.
    """
    tail = (np.asarray(points_px, np.float64).reshape(-1, 2) + 0.5) * image_scale - 0.5
    d = np.asarray(vectors, np.float64).reshape(-1, 2) * image_scale * arrow_scale
    head = tail + d
    # shafts and heads as polylines in one call (OpenCV's arrowedLine: one call per arrow)
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    back = -0.3 * d
    left = head + back @ np.array([[c, s], [-s, c]])
    right = head + back @ np.array([[c, -s], [s, c]])
    lines = np.stack([tail, head, left, head, right], axis=1)
    long = np.hypot(d[:, 0], d[:, 1]) >= 1.0
    one = 1 << _SHIFT
    if long.any():
        pts = (lines[long] * one).round().astype(np.int32)
        cv2.polylines(image, list(pts[:, :, None]), False, colour, 1, _AA, _SHIFT)
    for p in (tail[~long] * one).round().astype(int):  # under a pixel: a dot
        cv2.circle(image, tuple(p), one, colour, -1, _AA, _SHIFT)
    return image


class FrameComposer:
    """Draws the frames of a trial's video for one world and robot.

    Args:
        world: the world; its map is drawn once, here.
        robot_config: the ground robot (its cameras and footprint).
        title: text above the map.
        camera_scale: camera views are this many times their image size.
        height_px: frame height, px (at least the camera views plus a 120 px panel).
        gauge_deg_s: the heading gauge spans ± this, °/s.

    >>> from visavoid.sim.worlds import make_world
    >>> from visavoid.robot.specs import PioneerConfig
    >>> comp = FrameComposer(make_world("office", 0), PioneerConfig())
    >>> comp.size_px  # the map, then two 384x288 camera views above the panel
    (1616, 576)
    >>> comp.map_px([[0.0, 0.0]]).shape
    (1, 2)
    """

    def __init__(
        self,
        world,
        robot_config,
        *,
        title: str | None = None,
        camera_scale: int = 3,
        height_px: int = 576,
        gauge_deg_s: float = 20.0,
    ):
        check_range("FrameComposer", "camera_scale", camera_scale, 1, kind=int)
        check_range("FrameComposer", "gauge_deg_s", gauge_deg_s, 0.0, low_open=True)
        self.world, self.config = world, robot_config
        self.cameras = tuple(robot_config.cameras)
        if not self.cameras:
            raise ValueError(f"{robot_config.name} has no cameras; a trial video needs one.")
        self.scale = camera_scale
        self.gauge_deg_s = float(gauge_deg_s)
        self.view_w = [c.width_px * camera_scale for c in self.cameras]
        self.view_h = max(c.height_px for c in self.cameras) * camera_scale
        min_h = self.view_h + 120
        check_range("FrameComposer", "height_px", height_px, min_h, kind=int)
        height = height_px + height_px % 2
        x0, y0, x1, y1 = world.bounds_m
        aspect = (x1 - x0 + 1.0) / (y1 - y0 + 1.0)
        self.map_w = round(height * min(max(aspect, 0.8), 1.6) / 2) * 2
        right_w = sum(self.view_w)
        width = self.map_w + right_w + (self.map_w + right_w) % 2
        self.size_px = (width, height)
        self.hud_h = height - self.view_h
        self._background = self._draw_background(title or f"{world.name} (seed {world.seed})")

    # ----------------------------------------------------------------- public
    def map_px(self, xy_m) -> np.ndarray:
        """(N, 2) float pixel positions (column, row) in the frame of world points (N, 2+), m."""
        xy = np.asarray(xy_m, np.float64).reshape(-1, np.shape(xy_m)[-1])[:, :2]
        return xy * self._px_per_m + self._px_offset

    def frame(
        self,
        obs,
        path_m: np.ndarray,
        *,
        info: dict | None = None,
        command=None,
        flow: np.ndarray | None = None,
        flow_points: dict[str, np.ndarray] | None = None,
        flow_is_policy: bool = True,
        label: str = "",
        duration_s: float | None = None,
        distance_m: float = 0.0,
        collided_at_s: float | None = None,
    ) -> np.ndarray:
        """One frame, (height, width, 3) uint8 RGB.

        Args:
            obs: the observation shown (its images and, for the pose, its truth).
            path_m: (k, 2+) poses so far, m (the last one is the robot's).
            info: the policy's `info` after choosing `command` from `obs`.
            command: the command chosen from `obs`, or None (the trial's last frame).
            flow: (rows, n_cameras * cols, 2) field, cameras side by side, px per frame.
            flow_points: camera name -> (rows, cols, 2) positions of the field's vectors.
            flow_is_policy: whether `flow` is what the policy read (else the video's own).
            label: the policy's name, for the panel.
            duration_s: the trial's length, s.
            distance_m: distance driven so far, m.
            collided_at_s: time of the collision, s, or None.
        """
        info = info or {}
        width, height = self.size_px
        out = np.empty((height, width, 3), np.uint8)
        out[:, : self.map_w] = self._background
        out[:, self.map_w :] = _HUD_RGB
        self._draw_path(out, np.asarray(path_m), command, collided_at_s is not None)
        x = self.map_w
        colour = POLICY_FLOW_RGB if flow_is_policy else OWN_FLOW_RGB
        for i, (cam, vw) in enumerate(zip(self.cameras, self.view_w, strict=True)):
            view = cv2.resize(
                obs.images[cam.name], None, fx=self.scale, fy=self.scale, interpolation=0
            )
            if flow is not None and flow_points is not None:
                cols = flow.shape[1] // len(self.cameras)
                draw_vectors(
                    view,
                    flow_points[cam.name],
                    flow[:, i * cols : (i + 1) * cols],
                    image_scale=self.scale,
                    colour=colour,
                )
            _text(view, f"{cam.name} camera", (6, 20), 0.55)
            out[: view.shape[0], x : x + vw] = view
            x += vw
        self._draw_hud(
            out, info, command, flow, flow_is_policy, label, obs.t_s, duration_s, distance_m
        )
        if collided_at_s is not None:
            self._banner(out, f"COLLISION at t = {collided_at_s:.1f} s")
        return out

    # ----------------------------------------------------------------- helpers
    def _draw_background(self, title: str) -> np.ndarray:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from visavoid.evaluation.plots import draw_map

        h = self.size_px[1]
        fig = Figure(figsize=(self.map_w / 100, h / 100), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        draw_map(ax, self.world, starts=False)
        ax.set_title(title, fontsize=10)
        fig.tight_layout()
        canvas.draw()
        rgb = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        # data -> display (origin bottom left) after the layout and the equal aspect
        x0, y0, x1, y1 = self.world.bounds_m
        (dx0, dy0), (dx1, dy1) = ax.transData.transform([[x0, y0], [x1, y1]])
        sx, sy = (dx1 - dx0) / (x1 - x0), (dy1 - dy0) / (y1 - y0)
        self._px_per_m = np.array([sx, -sy])
        self._px_offset = np.array([dx0 - sx * x0, (h - dy0) + sy * y0])
        return rgb

    def _draw_path(self, out: np.ndarray, path: np.ndarray, command, collided: bool) -> None:
        one = 1 << _SHIFT
        px = (self.map_px(path) * one).round().astype(np.int32)
        if len(px) > 1:
            cv2.polylines(out, [px.reshape(-1, 1, 2)], False, PATH_RGB, 2, _AA, _SHIFT)
        cv2.circle(out, tuple(px[0]), 4 * one, (0, 0, 0), -1, _AA, _SHIFT)
        x, y, yaw = (float(v) for v in path[-1, :3])
        for cam in self.cameras:  # fields of view, 1.5 m long
            c, half = yaw + math.radians(cam.yaw_deg), math.radians(cam.hfov_deg) / 2
            ends = [
                [x + 1.5 * math.cos(c + s * half), y + 1.5 * math.sin(c + s * half)]
                for s in (-1, 1)
            ]
            tri = (self.map_px([[x, y], *ends]) * one).round().astype(np.int32)
            cv2.polylines(out, [tri.reshape(-1, 1, 2)], True, (255, 150, 0), 1, _AA, _SHIFT)
        if command is not None and abs(command.v_m_s) > 1e-3:  # the arc of the next 3 s
            t = np.linspace(0.0, 3.0, 31)
            w, v = command.w_rad_s, command.v_m_s
            if abs(w) < 1e-6:
                ax_, ay_ = x + v * t * math.cos(yaw), y + v * t * math.sin(yaw)
            else:
                ax_ = x + v / w * (np.sin(yaw + w * t) - math.sin(yaw))
                ay_ = y - v / w * (np.cos(yaw + w * t) - math.cos(yaw))
            arc = (self.map_px(np.stack([ax_, ay_], 1)) * one).round().astype(np.int32)
            cv2.polylines(out, [arc.reshape(-1, 1, 2)], False, ARC_RGB, 2, _AA, _SHIFT)
        centre = tuple((self.map_px([[x, y]])[0] * one).round().astype(int))
        radius = round(float(self.config.footprint_radius_m * self._px_per_m[0] * one))
        cv2.circle(out, centre, radius, ROBOT_RGB, 2, _AA, _SHIFT)
        nose = self.map_px([[x + 0.45 * math.cos(yaw), y + 0.45 * math.sin(yaw)]])[0]
        cv2.line(out, centre, tuple((nose * one).round().astype(int)), ROBOT_RGB, 2, _AA, _SHIFT)
        if collided:
            cx, cy = (round(float(v) / one) for v in centre)
            for d in (-1, 1):
                cv2.line(out, (cx - 9, cy - 9 * d), (cx + 9, cy + 9 * d), COLLISION_RGB, 3, _AA)

    def _draw_hud(
        self, out, info, command, flow, flow_is_policy, label, t_s, duration_s, distance_m
    ) -> None:
        top, left = self.view_h, self.map_w
        hud_w = self.size_px[0] - left
        # the yaw rate the policy chose: its command's (a recovery turn reports heading 0 but
        # turns); on the trial's last frame, the last heading it reported
        heading = info.get("heading_deg_s")
        if command is not None:
            heading = math.degrees(command.w_rad_s)
        # the gauge: a half dial, + (left turns) to the left as seen from the robot
        r = int(min(self.hud_h * 0.62, hud_w * 0.18))
        cx, cy = left + 30 + r, top + 18 + r
        cv2.ellipse(out, (cx, cy), (r, r), 0, 180, 360, (120, 120, 130), 2, _AA)
        g = self.gauge_deg_s
        step = 5.0 if g <= 30 else 10.0
        for tick in np.arange(-math.floor(g / step) * step, g + 1e-9, step):
            a = float(tick) / g * math.pi / 2
            p = (cx - r * math.sin(a), cy - r * math.cos(a))
            q = (cx - (r - 8) * math.sin(a), cy - (r - 8) * math.cos(a))
            cv2.line(out, _pt(p), _pt(q), (170, 170, 180), 1, _AA)
        _text(out, "L", (cx - r - 22, cy + 5), 0.5)
        _text(out, "R", (cx + r + 8, cy + 5), 0.5)
        if heading is not None:
            a = float(np.clip(heading, -g, g)) / g * math.pi / 2
            tip = (cx - (r - 4) * math.sin(a), cy - (r - 4) * math.cos(a))
            cv2.line(out, (cx, cy), _pt(tip), (255, 255, 255), 3, _AA)
            _text(out, f"{heading:+.1f} deg/s", (cx - 48, cy + 26), 0.6)
            if command is not None and abs(command.v_m_s) < 1e-3 and abs(heading) > 0.05:
                _text(out, "turning on the spot", (cx - 70, cy + 50), 0.5, (255, 160, 40))
        cv2.circle(out, (cx, cy), 5, (255, 255, 255), -1, _AA)
        _text(
            out,
            f"heading rate (+ turns left, dial +-{g:g})",
            (left + 12, top + self.hud_h - 10),
            0.42,
        )
        # text
        mode = info.get("mode", "-") if command is not None else "end"
        tx, ty = cx + r + 40, top + 28
        lines = [
            (f"{label}", (255, 255, 255), 0.65),
            (f"t = {t_s:5.1f} s" + (f" / {duration_s:g} s" if duration_s else ""), None, 0.55),
            (f"mode: {mode}", _MODE_RGB.get(mode, (200, 200, 200)), 0.6),
        ]
        if command is not None:
            lines.append(
                (
                    f"command: {command.v_m_s:.2f} m/s, {math.degrees(command.w_rad_s):+.1f} deg/s",
                    None,
                    0.5,
                )
            )
        lines.append((f"distance: {distance_m:.2f} m", None, 0.5))
        if "unmatched" in info:
            lines.append((f"unmatched flow points: {info['unmatched']}", None, 0.5))
        if flow is not None:
            what = "the policy's input flow" if flow_is_policy else "flow (policy reads none)"
            colour = POLICY_FLOW_RGB if flow_is_policy else OWN_FLOW_RGB
            lines.append((f"arrows: {what}", colour, 0.45))
        for text, colour, size in lines:
            _text(out, text, (tx, ty), size, colour or (220, 220, 220))
            ty += int(34 * size + 8)

    def _banner(self, out: np.ndarray, text: str) -> None:
        """A red band across the top of the frame."""
        band = out[:40]
        band[:] = (band * 0.3 + np.array(COLLISION_RGB) * 0.7).astype(np.uint8)
        (tw, _), _ = cv2.getTextSize(text, _FONT, 0.9, 2)
        x = (self.size_px[0] - tw) // 2
        cv2.putText(out, text, (x, 29), _FONT, 0.9, (255, 255, 255), 2, _AA)


def _pt(p) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))


def _text(img, text, org, size, colour=(255, 255, 255)) -> None:
    """Text with a dark outline, legible on camera images and on the panel."""
    x, y = org
    for dx, dy in ((-1, -1), (1, -1), (-1, 1), (1, 1)):
        cv2.putText(img, text, (x + dx, y + dy), _FONT, size, (0, 0, 0), 1, _AA)
    cv2.putText(img, text, org, _FONT, size, colour, 1, _AA)


class _Sink:
    """Writes RGB frames to an MP4 (OpenCV, 'mp4v') or a GIF (Pillow, at the end)."""

    def __init__(self, path: Path, fps: float, size_px: tuple[int, int]):
        self.path, self.fps = path, fps
        self._gif: list | None = None
        self._mp4 = None
        if path.suffix.lower() == ".gif":
            self._gif = []
            return
        self._mp4 = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size_px)
        if not self._mp4.isOpened():
            raise RuntimeError(
                f"OpenCV cannot write {path} with the 'mp4v' codec; install an OpenCV built "
                "with FFmpeg (`pip install opencv-python-headless`) or write a .gif."
            )

    def write(self, rgb: np.ndarray) -> None:
        if self._mp4 is not None:
            self._mp4.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            return
        from PIL import Image

        # a palette per frame, kept at one byte a pixel until the file is written
        self._gif.append(
            Image.fromarray(rgb).quantize(
                256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
            )
        )

    def close(self) -> None:
        """Finish the file (once; later calls do nothing)."""
        if self._mp4 is not None:
            self._mp4.release()
            self._mp4 = None
        elif self._gif:
            self._gif[0].save(
                self.path,
                save_all=True,
                append_images=self._gif[1:],
                duration=round(1000 / self.fps),
                loop=0,
            )
            self._gif = None


class _Film:
    """The rollout hook of `record_trial`: one frame per step, of the observation the
    policy acted on, with its info, its command and the path so far."""

    def __init__(self, composer, sink, spec, points, video_flow, period: float):
        self.composer, self.sink, self.spec = composer, sink, spec
        self.points, self.video_flow, self.period = points, video_flow, period
        self.frames, self.distance, self.info = 0, 0.0, {}

    def on_start(self, obs) -> None:
        self.poses = [obs.truth.pose.copy()]
        self.prev_gyro = float(obs.gyro_rad_s[2])
        self.obs = obs

    def own_field(self, obs):
        """The video's own flow up to `obs` (None without `own_flow`)."""
        if self.video_flow is None:
            return None
        gyro = float(obs.gyro_rad_s[2])
        field = self.video_flow.step(obs.images, (gyro + self.prev_gyro) / 2, self.period)
        self.prev_gyro = gyro
        return None if field is None else field.vectors

    def on_step(self, step) -> None:
        obs, info = step.observation, dict(step.info)
        mine = self.own_field(obs)
        flow, is_policy = info.get("vectors"), True
        if flow is None:
            flow, is_policy = mine, False
        self.sink.write(
            self.composer.frame(
                obs,
                np.array(self.poses),
                info=info,
                command=step.action,
                flow=flow,
                flow_points=self.points,
                flow_is_policy=is_policy,
                label=self.spec.name,
                duration_s=self.spec.duration_s,
                distance_m=self.distance,
            )
        )
        self.frames += 1
        pose = step.next_observation.truth.pose.copy()
        self.distance += float(np.linalg.norm(pose[:2] - self.poses[-1][:2]))
        self.poses.append(pose)
        self.info, self.obs = info, step.next_observation


def check_video_path(path: str | Path) -> Path:
    """`path` as a Path, when it names an .mp4 or .gif file.

    Raises:
        ValueError: for another suffix, naming the fix.
    """
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(
            f"The video path must end in .mp4 or .gif. Got {str(path)!r}; "
            f"pass e.g. {str(path.with_suffix('.mp4'))!r}."
        )
    return path


def record_trial(
    spec: TrialSpec,
    path: str | Path,
    *,
    fps: float = 10.0,
    camera_scale: int = 3,
    height_px: int = 576,
    hold_end_s: float = 1.0,
    own_flow: bool = True,
    progress: bool = False,
) -> VideoResult:
    """Run one closed-loop trial and write its video (MP4, or GIF when `path` ends in .gif).

    One frame per control step plus the start; at 10 fps a 0.1 s control period plays in
    real time. The last frame is held for `hold_end_s`.

    Args:
        spec: the trial (a ground robot).
        path: the video file, `.mp4` or `.gif`; missing folders are made.
        fps: frames per second.
        camera_scale: camera views are this many times their image size.
        height_px: frame height, px.
        hold_end_s: the last frame is repeated for this long, s.
        own_flow: when the policy reports no flow (`info["vectors"]`), draw the flow the
            video measures itself (the same pipeline settings as the policy's, if it has
            one, else the defaults), marked as not used.
        progress: show a progress bar.

    Returns:
        The video's path and frame count, and the trial's result.

    Raises:
        ValueError: for a path that is not .mp4 or .gif, `fps` <= 0, a negative
            `hold_end_s`, `camera_scale` below 1, a `height_px` without room for the
            camera views and the panel, or a robot that is not a ground robot.
        RuntimeError: when OpenCV cannot write MP4 here.
    """
    from tqdm import tqdm

    from visavoid.flow.optical_flow import FlowConfig, FlowPipeline
    from visavoid.policies import make_policy
    from visavoid.robot.specs import DiffDriveConfig, robot_config
    from visavoid.runtime import Progress, rollout
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    path = check_video_path(path)
    check_range("record_trial", "fps", fps, 0.0, low_open=True)
    check_range("record_trial", "hold_end_s", hold_end_s, 0.0)
    check_range("record_trial", "camera_scale", camera_scale, 1, kind=int)
    if not isinstance(robot_config(spec.robot), DiffDriveConfig):
        raise ValueError(
            f"record_trial drives ground robots (pioneer, fumebot). Got robot {spec.robot!r}; "
            "pass a TrialSpec with robot='pioneer' or 'fumebot'."
        )
    t_start = time.perf_counter()
    world = make_world(spec.world, spec.world_seed, **spec.world_options)
    robot = make_sim_robot(world, spec.robot, seed=spec.seed, start=spec.start)
    sink = None
    try:
        policy = make_policy(spec.policy, robot.config, **spec.policy_options)
        policy.reset(spec.seed)
        policy_flow = getattr(policy, "flow", None)
        policy_flow = policy_flow if isinstance(policy_flow, FlowPipeline) else None
        video_flow = None
        if own_flow:
            config = policy_flow.config if policy_flow is not None else FlowConfig()
            video_flow = FlowPipeline(robot.config.cameras, config)
        grid = policy_flow or video_flow
        points = (
            None
            if grid is None
            else {c.name: subsampled_points_px(grid, c.name) for c in robot.config.cameras}
        )
        composer = FrameComposer(
            world,
            robot.config,
            title=f"{spec.name} in {spec.world} (seed {spec.world_seed})",
            camera_scale=camera_scale,
            height_px=height_px,
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        sink = _Sink(path, float(fps), composer.size_px)
        task = GroundTask(spec, world, robot.config)
        film = _Film(composer, sink, spec, points, video_flow, robot.config.control_period_s)
        bar = tqdm(total=task.n_steps, unit="step", desc=f"video {spec.name}", disable=not progress)
        with bar:
            trial = rollout(robot, policy, task, hooks=[film, Progress(bar)])
        obs = film.obs
        mine = film.own_field(obs)  # the policy is not asked: its own flow is not measured
        last = composer.frame(
            obs,
            np.array(film.poses),
            info=film.info,
            flow=mine if policy_flow is None else None,
            flow_points=points,
            flow_is_policy=False,
            label=spec.name,
            duration_s=spec.duration_s,
            distance_m=film.distance,
            collided_at_s=None
            if task.collided_at is None
            else task.collided_at * robot.config.control_period_s,
        )
        frames = film.frames
        for _ in range(1 + round(hold_end_s * fps)):
            sink.write(last)
            frames += 1
    finally:
        if sink is not None:
            sink.close()
        robot.close()
    return VideoResult(
        path=path,
        frames=frames,
        size_px=composer.size_px,
        fps=float(fps),
        wall_s=time.perf_counter() - t_start,
        trial=trial,
    )
