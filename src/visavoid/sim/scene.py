"""A world plus a robot, compiled into one MuJoCo model, with named accessors.

`Sim` owns the model, its data and one renderer per image size (MuJoCo renderers leak a
little memory each time one is made, so they are made once and kept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visavoid.sim.render import CameraRenderer, import_mujoco
from visavoid.sim.worlds.base import Obstacle, ObstacleClass, World

ROBOT_GROUP = 3  #: geom group of robot parts: invisible to cameras and lasers
DECOR_GROUP = 2  #: geom group of a world's decor: seen by cameras, not by lasers
TIMESTEP_S = 0.002  #: physics step; at 5 ms the chassis pitched enough to add false flow


@dataclass(frozen=True)
class RobotMJCF:
    """The MJCF pieces a robot adds to a world.

    Attributes:
        body: `<body>` element(s) for the worldbody, placed at the start pose.
        actuators: `<actuator>` children.
        sensors: `<sensor>` children.
        root_body: name of the robot's root body.
    """

    body: str
    actuators: str = ""
    sensors: str = ""
    root_body: str = "robot"


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _box_faces(half, per_m: float = 1.0) -> tuple[list, list, list]:
    """(vertices, texture coordinates in metres times `per_m`, triangle indices) of a box
    of half sizes `half` centred at the origin."""
    verts, uvs, faces = [], [], []
    # (normal axis, sign, tangent axes t1, t2) with t1 x t2 = outward normal
    for axis, sign, t1, t2 in (
        (0, 1, 1, 2),
        (0, -1, 2, 1),
        (1, 1, 2, 0),
        (1, -1, 0, 2),
        (2, 1, 0, 1),
        (2, -1, 1, 0),
    ):
        base = len(verts)
        for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            v = [0.0, 0.0, 0.0]
            v[axis] = sign * half[axis]
            v[t1], v[t2] = a * half[t1], b * half[t2]
            verts.append(v)
            uvs.append(((a + 1) * half[t1] * per_m, (b + 1) * half[t2] * per_m))
        faces += [base, base + 1, base + 2, base, base + 2, base + 3]
    return verts, uvs, faces


def _mesh(name: str, verts, uvs, faces) -> str:
    return (
        f'<mesh name="{name}" vertex="{_fmt(np.ravel(verts))}" '
        f'texcoord="{_fmt(np.ravel(uvs))}" face="{" ".join(map(str, faces))}"/>'
    )


def _box_mesh(name: str, half: tuple[float, float, float], per_m: float = 1.0) -> str:
    """A box mesh whose texture coordinates are in metres, so textures never streak."""
    return _mesh(name, *_box_faces(half, per_m))


def decor_groups(decor: list[Obstacle]) -> list[tuple[str, ObstacleClass, list[Obstacle]]]:
    """A world's decor by (material, class), in order of first appearance: each group is one
    mesh geom, `decor{k}` (a geom costs the renderer as much as a few thousand pixels)."""
    groups: dict[tuple, list[Obstacle]] = {}
    for ob in decor:
        if ob.shape != "box" or any(ob.euler_rad[:2]):
            raise ValueError(f"Decor must be boxes turned about z only. Got {ob!r}.")
        groups.setdefault((ob.material, ob.klass), []).append(ob)
    return [(material, klass, obs) for (material, klass), obs in groups.items()]


def _decor_mesh(name: str, boxes: list[Obstacle]) -> str:
    """One mesh of `boxes` in world coordinates (its geom has no pose of its own)."""
    verts, uvs, faces = [], [], []
    for ob in boxes:
        v, uv, f = _box_faces(ob.size_m)
        c, s = math.cos(ob.euler_rad[2]), math.sin(ob.euler_rad[2])
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        faces += [i + len(verts) for i in f]
        verts += list(np.asarray(v) @ rot.T + np.asarray(ob.pos_m))
        uvs += uv
    return _mesh(name, verts, uvs, faces)


def _obstacle_geom(i: int, ob: Obstacle) -> tuple[str, str]:
    """(asset xml, geom xml) for obstacle `i`."""
    pose = f'pos="{_fmt(ob.pos_m)}" euler="{_fmt(ob.euler_rad)}"'
    name = f"ob{i}"
    if ob.shape == "box":
        return (
            _box_mesh(name, ob.size_m),
            f'<geom name="{name}" type="mesh" mesh="{name}" {pose} material="{ob.material}"/>',
        )
    return "", (
        f'<geom name="{name}" type="{ob.shape}" size="{_fmt(ob.size_m)}" {pose} '
        f'material="{ob.material}"/>'
    )


def _rgb(values) -> str:
    return " ".join(f"{v:.4g}" for v in values)


def _lights_mjcf(world: World) -> tuple[str, str, int]:
    """(the `<light>` elements, the headlight's attributes, the shadow map size)."""
    lit = world.lighting
    if lit is None:  # the plain world: one white sun without shadows, a grey headlight
        lx, ly, lz = world.light_dir
        dif = world.light_diffuse
        sun = (
            f'<light name="sun" directional="true" castshadow="false" dir="{lx:.6g} {ly:.6g} '
            f'{lz:.6g}"\n           diffuse="{dif:.6g} {dif:.6g} {dif:.6g}" specular="0 0 0"/>'
        )
        return sun, 'ambient="0.35 0.35 0.35" diffuse="0.25 0.25 0.25"', 0
    lights = [
        f'<light name="{"sun" if k == 0 else f"light{k}"}" directional="true" '
        f'castshadow="{str(light.castshadow).lower()}" dir="{_fmt(light.dir)}"\n'
        f'           diffuse="{_rgb(light.diffuse_rgb)}" specular="{_rgb([light.specular] * 3)}"/>'
        for k, light in enumerate(lit.lights)
    ]
    d = lit.headlight_diffuse
    head = f'ambient="{_rgb(lit.ambient_rgb)}" diffuse="{d:.4g} {d:.4g} {d:.4g}"'
    return "\n    ".join(lights), head, lit.shadow_size_px


def world_mjcf(world: World, robot: RobotMJCF, *, offscreen: tuple[int, int] = (640, 480)) -> str:
    """The complete MJCF document of `world` with `robot` in it."""
    assets, geoms = [world.textures.mjcf()], []
    x0, y0, x1, y1 = world.bounds_m
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half = max(x1 - x0, y1 - y0) / 2 + (40.0 if world.outdoor else 1.0)
    # A plane's third size is its render grid spacing: few large quads render fastest.
    grid = 20 if world.outdoor else 2
    geoms.append(
        f'<geom name="floor" type="plane" pos="{cx:.6g} {cy:.6g} 0" '
        f'size="{half:.6g} {half:.6g} {grid}" material="{world.floor_material}"/>'
    )
    for i, wall in enumerate(world.walls):
        (ax, ay), (bx, by) = wall.start_m, wall.end_m
        dx, dy = (bx - ax) / wall.length_m, (by - ay) / wall.length_m
        geoms.append(
            f'<geom name="wall{i}" type="plane" pos="{(ax + bx) / 2:.6g} {(ay + by) / 2:.6g} '
            f'{wall.height_m / 2:.6g}" size="{wall.length_m / 2:.6g} {wall.height_m / 2:.6g} 2" '
            f'xyaxes="{-dx:.6g} {-dy:.6g} 0 0 0 1" material="{wall.material}"/>'
        )
    for i, ob in enumerate(world.obstacles):
        asset, geom = _obstacle_geom(i, ob)
        if asset:
            assets.append(asset)
        geoms.append(geom)
    for k, (material, _, boxes) in enumerate(decor_groups(world.decor)):
        assets.append(_decor_mesh(f"decor{k}", boxes))
        geoms.append(
            f'<geom name="decor{k}" type="mesh" mesh="decor{k}" material="{material}" '
            f'contype="0" conaffinity="0" group="{DECOR_GROUP}"/>'
        )
    if world.outdoor:
        sky = "0.55 0.72 0.95", "0.95 0.97 1"
        if world.lighting is not None:
            sky = tuple(_rgb(c) for c in world.lighting.sky_rgb)
        assets.append(
            f'<texture name="sky" type="skybox" builtin="gradient" '
            f'rgb1="{sky[0]}" rgb2="{sky[1]}" width="64" height="64"/>'
        )
    lights, headlight, shadow_px = _lights_mjcf(world)
    shadow_map = ""
    if shadow_px:  # the shadow map spans the world (statistic extent 10 m), not 2 x 10 m
        shadow_map = f' shadowclip="{min(1.0, math.hypot(x1 - x0, y1 - y0) / 2 / 10):.4g}"'
    w, h = offscreen
    return f"""<mujoco model="{world.name}-{world.seed}">
  <compiler angle="radian"/>
  <option timestep="{TIMESTEP_S}" integrator="implicitfast" cone="elliptic"
          noslip_iterations="3"/>
  <statistic extent="10" center="{cx:.6g} {cy:.6g} 0"/>
  <visual>
    <quality offsamples="0" shadowsize="{shadow_px}" numslices="10" numstacks="3" numquads="1"/>
    <global offwidth="{w}" offheight="{h}"/>
    <headlight {headlight} specular="0 0 0"/>
    <map znear="0.002" zfar="20"{shadow_map}/>
  </visual>
  <asset>
{chr(10).join(assets)}
  </asset>
  <worldbody>
    {lights}
{chr(10).join(geoms)}
{robot.body}
  </worldbody>
  <actuator>{robot.actuators}</actuator>
  <sensor>{robot.sensors}</sensor>
</mujoco>"""


class Sim:
    """A compiled scene with named accessors.

    Attributes:
        world: what was built.
        model, data: the MuJoCo model and data.
        geom_class: (ngeom,) uint8 `ObstacleClass` of every geom (robot and floor: NONE;
            decor: its own `klass`, NONE on floors and WALL on walls).
        robot_geom: (ngeom,) bool, True for geoms of the robot.
        decor_geom: (ngeom,) bool, True for the world's decor (neither solid nor seen by
            lasers).
        floor_geom: id of the floor plane.
    """

    def __init__(self, world: World, robot: RobotMJCF, *, offscreen=(640, 480)):
        mujoco = import_mujoco()
        self.world = world
        self.xml = world_mjcf(world, robot, offscreen=offscreen)
        self.model = mujoco.MjModel.from_xml_string(self.xml, assets=world.textures.assets())
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.root_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, robot.root_body)
        root_of = m.body_rootid[m.geom_bodyid]
        self.robot_geom = (root_of == self.root_body) & (self.root_body > 0)
        self.floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.geom_class = np.zeros(m.ngeom + 1, np.uint8)  # last entry: "no geom" (-1)
        self.decor_geom = np.zeros(m.ngeom, bool)
        decor_class = [klass for _, klass, _ in decor_groups(world.decor)]
        for gid in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
            if name.startswith("ob"):
                self.geom_class[gid] = world.obstacles[int(name[2:])].klass
            elif name.startswith("wall"):
                self.geom_class[gid] = ObstacleClass.WALL
            elif name.startswith("decor"):
                self.geom_class[gid] = decor_class[int(name[5:])]
                self.decor_geom[gid] = True
        self._renderers: dict[tuple[int, int], CameraRenderer] = {}
        self._camera_ids: dict[str, int] = {}
        self._ray_group = np.ones(6, np.uint8)
        self._ray_group[[ROBOT_GROUP, DECOR_GROUP]] = 0
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------ rendering
    def renderer(self, height: int, width: int):
        """The shared renderer of this size (made on first use)."""
        key = (height, width)
        if key not in self._renderers:
            self._renderers[key] = CameraRenderer(self.model, height, width)
        return self._renderers[key]

    def render(self, camera: str, height: int, width: int, *, labels: bool = False):
        """Render `camera`: (H, W, 3) uint8 RGB, and with `labels` also (H, W) uint8 classes."""
        rgb, geoms = self._render(camera, height, width, labels)
        return rgb, None if geoms is None else self.geom_class[geoms]

    def render_geoms(self, camera: str, height: int, width: int) -> np.ndarray:
        """(H, W) int32 id of the geom each pixel of `camera` sees (-1 for none)."""
        return self._render(camera, height, width, True)[1]

    def _render(self, camera: str, height: int, width: int, segmentation: bool):
        if camera not in self._camera_ids:
            import mujoco

            self._camera_ids[camera] = mujoco.mj_name2id(
                self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera
            )
            if self._camera_ids[camera] < 0:
                raise ValueError(f"The scene has no camera {camera!r}.")
        return self.renderer(height, width).render(
            self.data, self._camera_ids[camera], segmentation=segmentation
        )

    # ------------------------------------------------------------------ sensing
    def ray_scan(self, origin: np.ndarray, directions: np.ndarray, max_range_m: float):
        """Cast rays from `origin` (3,) along unit `directions` (n, 3), ignoring the robot.

        Returns:
            (ranges (n,) float64 m, capped at `max_range_m`; geom ids (n,) int32, -1 for none).
        """
        mujoco = import_mujoco()
        n = len(directions)
        dist = np.empty(n)
        geomid = np.empty(n, np.int32)
        mujoco.mj_multiRay(
            self.model,
            self.data,
            np.asarray(origin, np.float64),
            np.ascontiguousarray(directions, np.float64).ravel(),
            self._ray_group,
            True,
            -1,
            geomid,
            dist,
            None,
            n,
            max_range_m,
        )
        dist[(geomid < 0) | (dist > max_range_m)] = max_range_m
        return dist, geomid

    def robot_collision(self) -> bool:
        """True when a robot geom touches anything except the floor and the robot itself."""
        ncon = self.data.ncon
        if ncon == 0:
            return False
        g = self.data.contact.geom[:ncon]
        robot = self.robot_geom[g]
        other = np.where(robot[:, 0], g[:, 1], g[:, 0])
        hit = (robot[:, 0] ^ robot[:, 1]) & (other != self.floor_geom)
        return bool(hit.any())

    def body_pose(self) -> np.ndarray:
        """(3,) `[x_m, y_m, yaw_rad]` of the robot's root body."""
        pos = self.data.xpos[self.root_body]
        xmat = self.data.xmat[self.root_body]
        return np.array([pos[0], pos[1], math.atan2(xmat[3], xmat[0])])

    def close(self) -> None:
        """Free the renderers."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
