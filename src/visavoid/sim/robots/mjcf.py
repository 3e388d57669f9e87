"""The MJCF of the robots: what the simulator builds from a robot spec (`visavoid.robot.specs`).

The specs are plain data; the bodies, joints, actuators, cameras and sensors MuJoCo needs
for them are made here. Robot parts live in geom group `ROBOT_GROUP` (not drawn, not seen by
the laser).

>>> from visavoid.robot.specs import FumeBotConfig
>>> mjcf = ground_robot_mjcf(FumeBotConfig())
>>> mjcf.root_body, "camera_pan" in mjcf.body, mjcf.actuators.count("<velocity")
('robot', True, 2)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from visavoid.robot.specs import AerialConfig, CameraConfig, DiffDriveConfig
from visavoid.sim.scene import ROBOT_GROUP, RobotMJCF


def camera_mjcf(camera: CameraConfig) -> str:
    """The `<camera>` element of `camera`, placed in its body's frame."""
    yaw, pitch = math.radians(camera.yaw_deg), math.radians(camera.pitch_deg)
    fwd = np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    up = np.cross(right, fwd)
    axes = " ".join(f"{v:.6g}" for v in (*right, *up))
    pos = " ".join(f"{v:.6g}" for v in camera.pos_m)
    return (
        f'<camera name="{camera.name}" pos="{pos}" xyaxes="{axes}" fovy="{camera.fovy_deg:.6g}"/>'
    )


def ground_robot_mjcf(config: DiffDriveConfig) -> RobotMJCF:
    """The MJCF of differential-drive robot `config` at the origin; `SimRobot` places it at
    a start pose."""
    r, axle = config.wheel_radius_m, config.half_axle_m
    hx, hy, hz = config.chassis_half_m
    cz = max(r + 0.01, hz + 0.03)  # chassis centre height: its bottom clears the floor
    caster_r = 0.03
    caster_x = hx - caster_r
    g = f'group="{ROBOT_GROUP}"'
    cams = _cameras_mjcf(config)
    # Wheels collide as spheres: one contact point each. A cylinder touches the floor at
    # several points across the tyre, which scrub when turning and cut the yaw rate by up
    # to a quarter.
    wheels = []
    for side, y in (("left", axle), ("right", -axle)):
        wheels.append(f"""
      <body name="wheel_{side}" pos="0 {y:.6g} {r:.6g}">
        <joint name="wheel_{side}" type="hinge" axis="0 1 0" armature="{config.wheel_armature}"
               damping="0.01"/>
        <geom name="wheel_{side}" type="sphere" size="{r:.6g}" mass="0.6" friction="1.5"
              solref="0.004 1" {g} rgba="0.1 0.1 0.1 1"/>
      </body>""")
    body = f"""
    <body name="robot" pos="0 0 0.001">
      <freejoint name="robot_root"/>
      <geom name="chassis" type="box" size="{hx:.6g} {hy:.6g} {hz:.6g}" pos="-0.03 0 {cz:.6g}"
            mass="{config.chassis_mass_kg}" {g} rgba="0.7 0.1 0.1 1"/>
      <geom name="caster_rear" type="sphere" size="{caster_r:.6g}" pos="{-caster_x:.6g} 0
            {caster_r:.6g}" mass="0.1" condim="1" {g}/>
      <geom name="caster_front" type="sphere" size="{caster_r:.6g}" pos="{caster_x:.6g} 0
            {caster_r + 0.004:.6g}" mass="0.1" condim="1" {g}/>
      <site name="imu" pos="0 0 {cz:.6g}"/>
{cams}{"".join(wheels)}
    </body>"""
    kv = 20.0  # velocity servo gain, N m per rad/s
    limit = config.wheel_speed_max_rad_s
    acts = "".join(
        f'<velocity name="{s}" joint="wheel_{s}" kv="{kv}" ctrlrange="{-limit:.6g} {limit:.6g}"/>'
        for s in ("left", "right")
    )
    if config.pan_tilt is not None:
        kp = 0.5  # N m per rad: with the 2e-4 armature a ~50 rad/s, critically damped servo
        acts += "".join(
            f'<position name="{j}" joint="{j}" kp="{kp}" ctrlrange="{lo:.6g} {hi:.6g}"/>'
            for j, (lo, hi) in (
                ("camera_pan", np.radians(config.pan_tilt.pan_range_deg)),
                ("camera_tilt", np.radians(config.pan_tilt.tilt_range_deg)),
            )
        )
    sensors = '<gyro name="gyro" site="imu"/>'
    return RobotMJCF(body=body, actuators=acts, sensors=sensors, root_body="robot")


def _cameras_mjcf(config: DiffDriveConfig) -> str:
    """The cameras, on the pan/tilt mount's two hinges when there is one."""
    cams = config.all_cameras
    mount = config.pan_tilt
    if mount is None:
        return "\n".join(camera_mjcf(c) for c in cams)
    px, py, pz = mount.pos_m
    local = [
        camera_mjcf(replace(c, pos_m=(c.pos_m[0] - px, c.pos_m[1] - py, c.pos_m[2] - pz)))
        for c in cams
    ]
    (p0, p1), (t0, t1) = np.radians(mount.pan_range_deg), np.radians(mount.tilt_range_deg)
    # Light bodies (their inertia at the pivot: no gravity torque), armature for the servo
    # rotor, damping for a critically damped position loop.
    inertial = '<inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>'
    joint = 'armature="2e-4" damping="0.02" limited="true"'
    return f"""
      <body name="camera_pan" pos="{px:.6g} {py:.6g} {pz:.6g}">
        {inertial}
        <joint name="camera_pan" type="hinge" axis="0 0 1" range="{p0:.6g} {p1:.6g}" {joint}/>
        <body name="camera_tilt">
          {inertial}
          <joint name="camera_tilt" type="hinge" axis="0 -1 0" range="{t0:.6g} {t1:.6g}"
                 {joint}/>
          {chr(10).join(local)}
        </body>
      </body>"""


def aerial_robot_mjcf(config: AerialConfig) -> RobotMJCF:
    """The MJCF of the aerial robot: a mocap body with the camera and the hull sphere, at
    the start altitude."""
    cam = config.camera
    body = f"""
    <body name="robot" mocap="true" pos="0 0 {config.start_altitude_m:.6g}">
      {camera_mjcf(cam)}
      <geom name="hull" type="sphere" size="{config.radius_m:.6g}" contype="0" conaffinity="0"
            group="{ROBOT_GROUP}" rgba="0.2 0.2 0.8 1"/>
    </body>"""
    return RobotMJCF(body=body, root_body="robot")


__all__ = ["aerial_robot_mjcf", "camera_mjcf", "ground_robot_mjcf"]
