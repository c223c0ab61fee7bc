"""Matplotlib figures for the studies (imported only by studies and experiments, never the library).

Every function takes plain arrays (NumPy) and writes or returns a figure; units are in the axis
labels, limits are drawn as lines. :func:`paint_figures` draws the painting study's set.
Helpers other studies may reuse: :func:`new_figure`, :func:`save`, :func:`draw_robot`,
:func:`limit_lines`.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from jaxkin.studies._common import pyplot

JOINT_NAMES = ("base", "shoulder", "elbow", "wrist 1", "wrist 2", "wrist 3")
_COLORS = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]


def new_figure(w: float = 7.0, h: float = 4.5, **kw) -> Figure:
    """A figure with constrained layout (pyplot on the Agg backend)."""
    return pyplot().figure(figsize=(w, h), layout="constrained", **kw)


def save(fig, path: Path, dpi: int = 110) -> Path:
    """Save ``fig`` atomically (complete or not at all) and close it; returns the path."""
    from jaxkin.studies._io import save_figure

    try:
        return save_figure(fig, path, dpi=dpi)
    finally:
        pyplot().close(fig)


def limit_lines(ax, value: float, label: str | None = None, color: str = "k", **kw):
    """Horizontal lines at ``±value`` (a symmetric limit)."""
    ax.axhline(value, color=color, ls="--", lw=1, label=label, **kw)
    ax.axhline(-value, color=color, ls="--", lw=1, **kw)


def _spray_shade(ax, T: float):
    ax.axvspan(0.0, T, color="0.92", zorder=0, label="spray on")


def draw_robot(ax, points: np.ndarray, color="C0", lw=3.0, alpha=1.0, label=None):
    """A stick robot on a 3D axis from the chain points ``(8, 3)`` (frames 0..6 + tool)."""
    (line,) = ax.plot(
        points[:, 0],
        points[:, 1],
        points[:, 2],
        "-o",
        color=color,
        lw=lw,
        ms=3,
        alpha=alpha,
        label=label,
    )
    return line


def _door_corners(scene, x_centre: float) -> np.ndarray:
    w, h = float(scene.door_width), float(scene.door_height)
    z0 = float(scene.bottom_centre[1]) - 0.15
    y = float(scene.door_y)
    return np.array(
        [
            [x_centre - w / 2, y, z0],
            [x_centre + w / 2, y, z0],
            [x_centre + w / 2, y, z0 + h],
            [x_centre - w / 2, y, z0 + h],
            [x_centre - w / 2, y, z0],
        ]
    )


def _set_equal_3d(ax, pts: np.ndarray):
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1), zoom=0.85)


# ---------------------------------------------------------------------------------------
# the painting study's figures
# ---------------------------------------------------------------------------------------


def fig_placement(scene, m, reach: float, d4: float) -> Figure:
    """Top view (world XY): base, reach, keep-out cylinder, door positions, nozzle path."""
    fig = new_figure(6.5, 5.0)
    ax = fig.add_subplot()
    b = np.asarray(scene.base_xyz, float)
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(b[0] + reach * np.cos(th), b[1] + reach * np.sin(th), "k:", lw=1, label="reach")
    ax.fill(
        b[0] + d4 * np.cos(th),
        b[1] + d4 * np.sin(th),
        color="C3",
        alpha=0.2,
        label=f"wrist keep-out r = d4 = {d4:.3f} m",
    )
    ax.plot(*b[:2], "ks", ms=8, label="robot base")
    x0, v, T = float(scene.x0), float(scene.conveyor_speed) * scene.direction, scene.T
    y = float(scene.door_y)
    for t, alpha in ((0.0, 0.4), (T, 0.9)):
        xc = x0 + v * t
        w = float(scene.door_width)
        ax.plot(
            [xc - w / 2, xc + w / 2], [y, y], color="C1", lw=6, alpha=alpha, solid_capstyle="butt"
        )
    ax.annotate(
        "",
        xy=(x0 + v * T + 0.1, y + 0.08),
        xytext=(x0 - 0.1, y + 0.08),
        arrowprops=dict(arrowstyle="->", color="C1"),
    )
    ax.text(x0, y + 0.1, f"door, {abs(v):.2f} m/s", color="C1")
    p = np.asarray(m["p_nozzle"])
    spray = np.asarray(m["spray"])
    ax.plot(p[spray, 0], p[spray, 1], "C0", lw=2, label="nozzle (spray)")
    ax.plot(p[~spray, 0], p[~spray, 1], "C0.", ms=1, alpha=0.3, label="nozzle (lead-in/out)")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")
    ax.set_aspect("equal")
    ax.set_title("Placement (top view)")
    ax.legend(loc="lower left", fontsize=8)
    return fig


def fig_path(scene, m, door_origin) -> Figure:
    """Nozzle path in 3D with the door at start / middle / end, and the XZ projection."""
    fig = new_figure(11, 4.8)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    t = np.asarray(m["t"])
    spray = np.asarray(m["spray"])
    p = np.asarray(m["p_nozzle"])
    ideal = np.asarray(m["p_ideal"])
    for tt, c in ((0.0, "0.7"), (scene.T / 2, "0.5"), (scene.T, "0.3")):
        xc = float(door_origin(tt)[0])
        d = _door_corners(scene, xc)
        ax.plot(d[:, 0], d[:, 1], d[:, 2], color=c, lw=1)
    ax.plot(*p[spray].T, "C0", lw=2, label="nozzle, world (spray)")
    ax.plot(*p[~spray].T, "C0:", lw=1, label="lead-in / lead-out")
    ax.plot(*ideal[spray].T, "C1--", lw=1, label="ideal moving triangle")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Nozzle path with the conveyor motion")
    ax.legend(fontsize=7, loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(p[spray, 0], p[spray, 2], "C0", lw=2, label="world XZ (door moving)")
    origin = np.asarray(door_origin(t))
    loc = p - origin
    ax2.plot(loc[spray, 0], loc[spray, 2], "C2", lw=2, label="relative to the door")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("z [m]")
    ax2.set_aspect("equal")
    ax2.set_title("XZ projection")
    ax2.legend(fontsize=8)
    return fig


def fig_workspace(scene, grid_x, grid_z, n_solutions, m) -> Figure:
    """Reachable workspace in the nozzle plane (nozzle perpendicular to the door)."""
    fig = new_figure(6.5, 4.8)
    ax = fig.add_subplot()
    im = ax.pcolormesh(grid_x, grid_z, n_solutions, cmap="viridis", shading="auto", vmin=0, vmax=8)
    fig.colorbar(im, ax=ax, label="number of valid IK solutions")
    p = np.asarray(m["p_nozzle"])
    spray = np.asarray(m["spray"])
    ax.plot(p[spray, 0], p[spray, 2], "w", lw=2, label="nozzle path (world)")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world z [m]")
    ax.set_title(
        f"Reachable nozzle positions at y = {float(scene.door_y - scene.standoff_nominal):.2f} m,"
        " axis normal to the door"
    )
    ax.legend(fontsize=8, loc="lower right")
    return fig


def _color(j: int) -> str:
    return _COLORS[j] if j < len(_COLORS) else f"C{j % 10}"


def fig_joints(scene, m, mb, q_max, names=JOINT_NAMES, ur_elbow=True) -> Figure:
    """Joint positions vs time (``names``: one per joint) with the UR elbow limit ±π when
    ``ur_elbow``."""
    fig = new_figure(8, 4.5)
    ax = fig.add_subplot()
    _spray_shade(ax, scene.T)
    t = np.asarray(m["t"])
    for j in range(len(names)):
        ax.plot(t, np.asarray(m["q"])[:, j], color=_color(j), label=names[j])
        ax.plot(t, np.asarray(mb["q"])[:, j], color=_color(j), ls=":", lw=1)
    if ur_elbow:
        ax.axhline(np.pi, color="k", ls="--", lw=1, label="elbow limit ±π")
        ax.axhline(-np.pi, color="k", ls="--", lw=1)
    ax.set_xlabel("time [s] (0 = spray opens)")
    ax.set_ylabel("joint angle [rad]")
    ax.set_title("Joint positions (solid: plan, dotted: seed timing)")
    ax.legend(fontsize=7, ncol=4, loc="upper left")
    return fig


def fig_velocities(scene, m, mb, qd_max, names=JOINT_NAMES) -> Figure:
    """Joint velocities vs time against the limits, plan and seed timing."""
    fig = new_figure(10, 4.2)
    for k, (mm, title) in enumerate(((m, "plan (corner-aware timing)"), (mb, "seed timing"))):
        ax = fig.add_subplot(1, 2, k + 1)
        _spray_shade(ax, scene.T)
        t = np.asarray(mm["t"])
        for j in range(len(names)):
            ax.plot(t, np.asarray(mm["qd"])[:, j], color=_color(j), label=names[j])
        top = float(np.max(qd_max))
        limit_lines(ax, top, label="limit ±π rad/s" if names is JOINT_NAMES else "largest limit")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("joint velocity [rad/s]")
        ax.set_title(title)
        if k == 0:
            ax.legend(fontsize=7, ncol=2)
    return fig


def fig_torques(scene, m, mb, tau_max, names=JOINT_NAMES) -> Figure:
    """RNEA torques (payload and rated payload) and static gravity torques vs the limits."""
    cols = (len(names) + 1) // 2
    fig = new_figure(11 * cols / 3, 7.5)
    t = np.asarray(m["t"])
    tau_max = np.asarray(tau_max)
    for j in range(len(names)):
        ax = fig.add_subplot(2, cols, j + 1)
        _spray_shade(ax, scene.T)
        ax.plot(t, np.asarray(mb["tau"])[:, j], color="C3", lw=1, label="seed timing (RNEA)")
        ax.plot(t, np.asarray(m["tau_rated"])[:, j], color="C1", lw=1, label="plan, rated payload")
        ax.plot(t, np.asarray(m["tau"])[:, j], color="C0", lw=1.5, label="plan (RNEA)")
        ax.plot(
            np.asarray(m["t_via"]),
            np.asarray(m["tau_static"])[:, j],
            color="k",
            lw=1,
            ls=":",
            label="static gravity (seed's check)",
        )
        limit_lines(ax, float(tau_max[j]), color="k")
        lim = 1.3 * tau_max[j]
        ax.set_ylim(-lim, lim)
        ax.set_title(f"{names[j]} (limit ±{tau_max[j]:.0f} N·m)", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("torque [N·m]")
        if j == 0:
            ax.legend(fontsize=6)
    return fig


def fig_nozzle_door(scene, m, vertices, door_origin) -> Figure:
    """The nozzle path in the door frame: triangle, nozzle, stand-off, with the door panel."""
    fig = new_figure(11, 4.6)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    t = np.asarray(m["t"])
    spray = np.asarray(m["spray"])
    loc = np.asarray(m["p_nozzle"]) - np.asarray(door_origin(t))
    V = np.asarray(vertices)
    tri = np.vstack([V, V[:1]])
    d = _door_corners(scene, 0.0) - np.array([0, float(scene.door_y), 0])
    ax.plot(d[:, 0], d[:, 1], d[:, 2], color="0.5", lw=1, label="door panel")
    ax.plot(tri[:, 0], 0 * tri[:, 0], tri[:, 1], "C1", lw=2, label="triangle on the door")
    ax.plot(loc[spray, 0], loc[spray, 1], loc[spray, 2], "C0", lw=1.5, label="nozzle (spray)")
    ax.plot(loc[~spray, 0], loc[~spray, 1], loc[~spray, 2], "C0:", lw=1, label="lead-in/out")
    ax.set_xlabel("door x [m]")
    ax.set_ylabel("door y [m] (0 = surface)")
    ax.set_zlabel("door z [m]")
    ax.set_title("Nozzle in the door frame")
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(t[spray], 1e3 * np.asarray(m["err"])[spray], "C0", label="tracking error [mm]")
    ax2.axhline(1e3 * float(scene.tracking_tol), color="C0", ls="--", lw=1, label="limit")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("nozzle error vs moving triangle [mm]")
    ax3 = ax2.twinx()
    ax3.plot(t[spray], 1e3 * np.asarray(m["standoff"])[spray], "C2", lw=1, label="stand-off")
    ax3.set_ylabel("stand-off [mm]", color="C2")
    ax2.set_title("Tracking error and stand-off (spray window)")
    ax2.legend(fontsize=8, loc="upper left")
    return fig


def fig_robot_snapshots(
    scene, chain, times, door_origin, label="UR5e (frames 0–6, nozzle)"
) -> Figure:
    """The robot at start / middle / end of the spray window with the door."""
    fig = new_figure(12, 4.4)
    doors = [_door_corners(scene, float(door_origin(tt)[0])) for tt in times]
    pts_all = np.concatenate([c.reshape(-1, 3) for c in chain] + doors)  # same box for all
    for k, (pts, tt, title) in enumerate(
        zip(chain, times, ("start", "middle", "end"), strict=True)
    ):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        d = doors[k]
        ax.plot(d[:, 0], d[:, 1], d[:, 2], color="C1", lw=1.5, label="door")
        draw_robot(ax, pts, label=label)
        ax.plot(*pts[-1], "r*", ms=8, label="nozzle")
        fz = float(scene.floor_z)
        ax.plot([-0.6, 0.6, 0.6, -0.6, -0.6], [-0.4, -0.4, 0.6, 0.6, -0.4], [fz] * 5, "0.6", lw=1)
        _set_equal_3d(ax, pts_all)
        ax.set_title(f"{title} (t = {tt:.2f} s)")
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.view_init(elev=20, azim=-60)
    return fig


def animate(scene, chain_t, t_frames, p_nozzle_t, door_origin, path: Path, fps: int = 15):
    """GIF of the robot painting the moving door (PillowWriter); ``chain_t (F, 8, 3)``."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    plt = pyplot()
    fig = plt.figure(figsize=(4.2, 3.6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    pts_all = np.vstack([chain_t.reshape(-1, 3), _door_corners(scene, float(scene.x0))])
    _set_equal_3d(ax, pts_all)
    ax.view_init(elev=18, azim=-65)
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.set_zlabel("z [m]", fontsize=7)
    ax.tick_params(labelsize=6)
    (robot_line,) = ax.plot([], [], [], "-o", color="C0", lw=3, ms=2)
    (door_line,) = ax.plot([], [], [], color="C1", lw=1.5)
    (paint_line,) = ax.plot([], [], [], color="C3", lw=2)
    title = ax.set_title("", fontsize=8)
    painted = []

    def update(k):
        pts = chain_t[k]
        robot_line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        xc = float(door_origin(t_frames[k])[0])
        d = _door_corners(scene, xc)
        door_line.set_data_3d(d[:, 0], d[:, 1], d[:, 2])
        if 0.0 <= t_frames[k] <= scene.T:
            painted.append(p_nozzle_t[k] - np.asarray(door_origin(t_frames[k])))
        if painted:
            pp = np.asarray(painted) + np.asarray(door_origin(t_frames[k]))
            paint_line.set_data_3d(pp[:, 0], np.full(len(pp), float(scene.door_y)), pp[:, 2])
        title.set_text(f"t = {t_frames[k]:+.2f} s")
        return robot_line, door_line, paint_line, title

    from jaxkin.studies._io import atomic_path

    anim = FuncAnimation(fig, update, frames=len(t_frames), blit=False)
    try:
        with atomic_path(path) as tmp:
            anim.save(tmp, writer=PillowWriter(fps=fps), dpi=90)
    finally:
        plt.close(fig)
    return Path(path)


def paint_figures(
    scene, robot, out: dict, extras: dict, fig_dir: Path, *, gif: bool = True, task=None
) -> list:
    """Draw every figure of the painting study into ``fig_dir``; returns the written paths.

    ``out`` is :func:`jaxkin.painting.planner.plan_and_verify`'s result and ``extras`` the study's
    figure arrays (``ws_x``, ``ws_z``, ``ws_count`` reachable-workspace grid, UR only;
    ``chain`` ``(F, n + 2, 3)`` robot points at ``chain_t``, the first 3 the snapshots), as
    host arrays. For an arm without the UR closed form the placement figure (drawn from the
    UR reach and wrist keep-out) and the workspace figure (closed-form solution counts) are
    not drawn; the others show its ``n`` joints by their names.
    """
    fig_dir = Path(fig_dir)
    _, m, _ = out["plan"]
    _, mb, _ = out["baseline"]

    def door_origin(t):
        return np.asarray(task.door_origin(scene, np.asarray(t, float)))

    written = []
    ur = robot.family == "ur"
    names = JOINT_NAMES if ur else tuple(robot.joint_names)
    if ur:
        reach = float(-robot.a[1] - robot.a[2] + robot.d[5])
        written.append(
            save(fig_placement(scene, m, reach, float(robot.d[3])), fig_dir / "paint_placement.png")
        )
    written.append(save(fig_path(scene, m, door_origin), fig_dir / "paint_path3d.png"))
    if "ws_count" in extras:
        written.append(
            save(
                fig_workspace(scene, extras["ws_x"], extras["ws_z"], extras["ws_count"], m),
                fig_dir / "paint_workspace.png",
            )
        )
    written.append(
        save(
            fig_joints(scene, m, mb, np.asarray(robot.q_max), names, ur_elbow=ur),
            fig_dir / "paint_joints.png",
        )
    )
    written.append(
        save(
            fig_velocities(scene, m, mb, np.asarray(robot.qd_max), names),
            fig_dir / "paint_velocities.png",
        )
    )
    written.append(
        save(
            fig_torques(scene, m, mb, np.asarray(robot.tau_max), names),
            fig_dir / "paint_torques.png",
        )
    )
    written.append(
        save(
            fig_nozzle_door(scene, m, np.asarray(task.triangle_vertices(scene)), door_origin),
            fig_dir / "paint_nozzle_door.png",
        )
    )
    chain, chain_t = np.asarray(extras["chain"]), np.asarray(extras["chain_t"])
    written.append(
        save(
            fig_robot_snapshots(
                scene,
                chain[:3],
                chain_t[:3],
                door_origin,
                *(() if ur else (f"{robot.name} (frames 0–{robot.n_joints}, nozzle)",)),
            ),
            fig_dir / "paint_robot.png",
        )
    )
    if gif:
        written.append(
            animate(
                scene,
                chain[3:],
                chain_t[3:],
                chain[3:, -1],
                door_origin,
                fig_dir / "paint_animation.gif",
            )
        )
    return written
