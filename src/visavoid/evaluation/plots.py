"""Top-down maps and camera views (matplotlib, imported inside the functions)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from visavoid.sim.worlds.base import ObstacleClass, World

CLASS_COLOURS = {
    ObstacleClass.TREE: "#3a7d2c",
    ObstacleClass.POLE: "#6d6d6d",
    ObstacleClass.FENCE: "#b08040",
    ObstacleClass.BUILDING: "#a05a4a",
    ObstacleClass.WALL: "#444444",
    ObstacleClass.FURNITURE: "#8a6a3a",
    ObstacleClass.OBSTACLE: "#c04040",
}


def draw_map(
    ax,
    world: World,
    *,
    paths: dict[str, np.ndarray] | None = None,
    pose=None,
    scan=None,
    scan_angles=None,
    scan_origin_m=(0.0, 0.0),
    cameras=(),
    starts: bool = True,
) -> None:
    """Draw `world` from above on matplotlib axes `ax`.

    Args:
        paths: label -> (N, 2+) array of x, y positions, m, drawn as lines.
        pose: (3,) robot pose `[x, y, yaw]` to mark, or None.
        scan: (n,) ranges, m, drawn as points along `scan_angles` (rad) from the scanner at
            `scan_origin_m` (x, y in the robot frame).
        cameras: camera configs whose fields of view are drawn as wedges at `pose`.
        starts: mark the world's start poses.
    """
    from matplotlib.patches import Polygon

    for ob in sorted(world.obstacles, key=lambda o: -o.pos_m[2]):  # canopies under trunks
        colour = CLASS_COLOURS.get(ob.klass, "#c04040")
        ax.add_patch(
            Polygon(ob.footprint(), closed=True, fc=colour, ec="black", lw=0.4, alpha=0.85)
        )
    for wall in world.walls:
        (ax0, ay0), (bx, by) = wall.start_m, wall.end_m
        ax.plot([ax0, bx], [ay0, by], color=CLASS_COLOURS[ObstacleClass.WALL], lw=2.5)
    if starts:
        for x, y, _ in world.starts:
            ax.plot(x, y, "o", color="#1f77b4", ms=3, alpha=0.5)
    if world.goal_m is not None:
        ax.plot(*world.goal_m, "*", color="gold", mec="black", ms=12, label="goal")
    for label, path in (paths or {}).items():
        path = np.asarray(path)
        ax.plot(path[:, 0], path[:, 1], lw=1.5, label=label)
        ax.plot(path[0, 0], path[0, 1], "o", color="black", ms=4)
    if pose is not None:
        x, y, yaw = (float(v) for v in pose[:3])
        if scan is not None and scan_angles is not None:
            a = yaw + np.asarray(scan_angles)
            ox = x + math.cos(yaw) * scan_origin_m[0] - math.sin(yaw) * scan_origin_m[1]
            oy = y + math.sin(yaw) * scan_origin_m[0] + math.cos(yaw) * scan_origin_m[1]
            ax.plot(ox + np.cos(a) * scan, oy + np.sin(a) * scan, ".", color="red", ms=1.5)
        for cam in cameras:
            half = math.radians(cam.hfov_deg) / 2
            c = yaw + math.radians(cam.yaw_deg)
            wedge = np.array(
                [
                    [x, y],
                    [x + 2 * math.cos(c - half), y + 2 * math.sin(c - half)],
                    [x + 2 * math.cos(c + half), y + 2 * math.sin(c + half)],
                ]
            )
            ax.add_patch(Polygon(wedge, closed=True, fc="yellow", alpha=0.25, ec="orange"))
        ax.arrow(x, y, 0.4 * math.cos(yaw), 0.4 * math.sin(yaw), width=0.05, color="blue")
    x0, y0, x1, y1 = world.bounds_m
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if paths or world.goal_m is not None:
        ax.legend(loc="upper right", fontsize=7)


def save_view(
    path: str | Path,
    world: World,
    obs,
    robot_config,
    *,
    paths: dict[str, np.ndarray] | None = None,
    title: str | None = None,
) -> Path:
    """Write a PNG: the top-down map on the left, each camera's view on the right."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cams = list(obs.images)
    fig = plt.figure(figsize=(11, 5.5), dpi=110)
    grid = fig.add_gridspec(max(1, len(cams)), 2, width_ratios=[1.25, 1])
    ax = fig.add_subplot(grid[:, 0])
    laser = getattr(robot_config, "laser", None) or getattr(robot_config, "truth_laser", None)
    scan = obs.laser_m if obs.laser_m is not None else (obs.truth.scan_m if obs.truth else None)
    draw_map(
        ax,
        world,
        paths=paths,
        pose=obs.truth.pose if obs.truth else None,
        scan=scan,
        scan_angles=laser.angles_rad if laser is not None and scan is not None else None,
        scan_origin_m=laser.pos_m[:2] if laser is not None else (0.0, 0.0),
        cameras=robot_config.cameras,
    )
    ax.set_title(title or f"{world.name} (seed {world.seed})")
    for i, name in enumerate(cams):
        cax = fig.add_subplot(grid[i, 1])
        cax.imshow(obs.images[name])
        cax.set_title(
            f"camera '{name}' {obs.images[name].shape[1]}x{obs.images[name].shape[0]}", fontsize=9
        )
        cax.axis("off")
    return _save(fig, path)


def save_paths(
    path: str | Path,
    world: World,
    paths: dict[str, np.ndarray],
    *,
    title: str | None = None,
    collisions: dict[str, bool] | None = None,
) -> Path:
    """Write a PNG of several policies' paths on one top-down map (the papers' path figures).

    Args:
        paths: label -> (N, 2+) positions, m; all usually from the same start.
        collisions: label -> whether that run ended in a collision (marked with a cross).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 6), dpi=110)
    draw_map(ax, world, paths=paths, starts=False)
    for label, hit in (collisions or {}).items():
        if hit:
            end = np.asarray(paths[label])[-1]
            ax.plot(end[0], end[1], "x", color="red", ms=10, mew=2.5)
    ax.set_title(title or f"{world.name} (seed {world.seed})")
    return _save(fig, path)


def save_rates(
    path: str | Path,
    groups: dict[str, dict[str, dict]],
    *,
    title: str,
    ylabel: str = "success",
    target: float | None = None,
    highlight: tuple[str, ...] = (),
) -> Path:
    """Write a PNG of rates with their 95 % intervals: one panel per group (a world, a
    protocol), one bar per policy. `groups`: group -> label -> `protocol.rate` record;
    `target` draws the headline's target as a dashed line; the `highlight` labels (the
    learned policies; default the first) are drawn in colour, the baselines in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.6), dpi=110,
                             squeeze=False, sharey=True)  # fmt: skip
    for ax, (group, rates) in zip(axes[0], groups.items(), strict=True):
        labels = list(rates)
        value = [100 * (rates[k]["rate"] or 0.0) for k in labels]
        low = [v - 100 * rates[k]["low"] for v, k in zip(value, labels, strict=True)]
        high = [100 * rates[k]["high"] - v for v, k in zip(value, labels, strict=True)]
        lit = highlight or labels[:1]
        colours = ["#3a6ea5" if k in lit else "#9aa5b1" for k in labels]
        ax.bar(range(len(labels)), value, color=colours, yerr=[low, high], capsize=3)
        ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=8)
        ax.set_ylim(0, 105)
        ax.set_title(group, fontsize=10)
        if target is not None:
            ax.axhline(100 * target, ls="--", color="#c04040", lw=1)
    axes[0][0].set_ylabel(f"{ylabel}, % (95 % interval)")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def save_precision_recall(path: str | Path, table: dict[str, dict], columns, *, title: str) -> Path:
    """Write a PNG of Table I as bars: per column (a class, "average", "any") the precision
    and the recall of each row of `table` (row -> column -> {"precision", "recall"}). An
    undefined value (None: nothing predicted, or nothing of the class) gets no bar and an
    "n/a" mark at the foot of its place."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [c for c in columns if all(c in r for r in table.values())]
    rows = list(table)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=110, sharey=True)
    width = 0.8 / max(len(rows), 1)
    for ax, key in zip(axes, ("precision", "recall"), strict=True):
        for i, name in enumerate(rows):
            raw = [table[name][c][key] for c in columns]
            values = [0.0 if v is None else 100 * v for v in raw]
            x = np.arange(len(columns)) + (i - (len(rows) - 1) / 2) * width
            ax.bar(x, values, width, label=name)
            for xi, v in zip(x, raw, strict=True):
                if v is None:
                    ax.text(xi, 1, "n/a", ha="center", va="bottom", fontsize=6, rotation=90)
        ax.set_xticks(range(len(columns)), columns, fontsize=8)
        ax.set_title(key, fontsize=10)
        ax.set_ylim(0, 100)
    axes[0].set_ylabel("%")
    axes[1].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    """Lay out, write and close a figure; missing folders are made."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
