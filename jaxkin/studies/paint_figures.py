"""Matplotlib figures for the studies (imported only by studies and experiments, never the library).

Every function takes plain arrays (NumPy) and writes or returns a figure; units are in the axis
labels, limits are drawn as lines. :func:`paint_figures` draws the painting study's set.
Helpers other studies may reuse: :func:`new_figure`, :func:`save`, :func:`limit_lines`.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from jaxkin.painting.task import door_outline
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


def _door_corners(scene, x_centre: float) -> np.ndarray:
    """``(5, 3)`` world corners of the drawn door panel (closed) with its centre at world
    ``x_centre`` (:func:`jaxkin.painting.task.door_outline`)."""
    local = door_outline(scene)
    y = np.full(len(local), float(scene.door_y))
    return np.stack([x_centre + local[:, 0], y, local[:, 1]], axis=-1)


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


def fig_workspace(scene, grid_x, grid_z, margin, valid, m, vertices, door_origin, branch=None):
    """Singularity margin over the nozzle plane (nozzle perpendicular to the door).

    ``margin``/``valid`` ``(nz, nx, 8)`` are :func:`jaxkin.painting.workspace.singularity_margin`
    on the grid ``grid_x``, ``grid_z`` ``(nz, nx)`` [m]. Left: the best branch's margin at each
    point; right (when ``branch`` ≥ 0): the margin on the plan's branch, the one the whole path
    stays on. Margin ≥ 1 passes the singularity checks (black contour); the triangle at the
    start and end of the spray window and the nozzle's world path are drawn on both.
    """
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.lines import Line2D

    from jaxkin.inverse import BRANCH_LABELS

    margin, valid = np.asarray(margin), np.asarray(valid)
    panels = [("best IK branch at each point", margin.max(-1), valid.any(-1))]
    if branch is not None and branch >= 0:
        panels.append(
            (
                f"the plan's branch ({BRANCH_LABELS[branch]})",
                margin[..., branch],
                valid[..., branch],
            )
        )
    fig = new_figure(5.2 * len(panels) + 1.2, 5.0)
    top = 4.0
    norm = TwoSlopeNorm(1.0, 0.0, top)
    V = np.asarray(vertices)
    tri = np.vstack([V, V[:1]])
    p = np.asarray(m["p_nozzle"])
    spray = np.asarray(m["spray"])
    axes = []
    for k, (title, data, reach) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        axes.append(ax)
        ax.set_facecolor("0.8")
        shown = np.ma.masked_where(~reach, np.minimum(data, top))
        im = ax.pcolormesh(grid_x, grid_z, shown, cmap="RdYlGn", norm=norm, shading="auto")
        ax.contour(grid_x, grid_z, np.where(reach, data, 0.0), levels=[1.0], colors="k",
                   linewidths=1.5)  # fmt: skip
        for tt, ls in ((0.0, "-"), (scene.T, ":")):
            o = np.asarray(door_origin(tt))
            ax.plot(tri[:, 0] + o[0], tri[:, 1] + o[2], color="C1", lw=1.2, ls=ls)
        ax.plot(p[spray, 0], p[spray, 2], color="k", lw=2.2)
        ax.set_xlabel("world x [m]")
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=9)
        if k == 0:
            ax.set_ylabel("world z [m]")
    wrist, elbow, shoulder = (
        float(scene.wrist_min),
        float(scene.elbow_min),
        float(scene.shoulder_min),
    )
    fig.colorbar(
        im,
        ax=axes,
        extend="max",
        label=f"margin = min(|sin θ5|/{wrist:g}, |sin θ3|/{elbow:g}, |shoulder|/{shoulder:g} m)",
    )
    handles = [
        Line2D([], [], color="k", lw=1.5, label="margin = 1 (the check's threshold)"),
        Line2D([], [], color="C1", lw=1.2, label="triangle at spray start"),
        Line2D([], [], color="C1", lw=1.2, ls=":", label="triangle at spray end"),
        Line2D([], [], color="k", lw=2.2, label="nozzle path (world)"),
        Line2D([], [], color="0.8", marker="s", ls="", ms=8, label="no IK solution"),
    ]
    axes[0].legend(handles=handles, fontsize=7, loc="lower left", framealpha=0.9)
    fig.suptitle(
        f"Singularity margin in the nozzle plane y = "
        f"{float(scene.door_y - scene.standoff_nominal):.2f} m, nozzle normal to the door "
        "(≥ 1 passes the singularity checks)",
        fontsize=10,
    )
    return fig


def _color(j: int) -> str:
    return _COLORS[j] if j < len(_COLORS) else f"C{j % 10}"


def fig_joints(scene, m, mb, q_min, q_max, names=JOINT_NAMES) -> Figure:
    """One panel per joint: position vs time [deg], plan and seed timing, the joint's own limits
    ``q_min``/``q_max`` ``(n,)`` [rad] (and the tightened ones when ``scene.q_margin > 0``).

    Each panel's range covers the motion and the limit it comes closest to; its title names both
    limits and the plan's margin to the nearer one (less ``q_margin``)."""
    n = len(names)
    cols = 3 if n <= 6 else 4
    rows = -(-n // cols)
    fig = new_figure(3.6 * cols, 2.7 * rows + 0.4)
    t = np.asarray(m["t"])
    q, qb = np.degrees(np.asarray(m["q"])), np.degrees(np.asarray(mb["q"]))
    lo, hi = np.degrees(np.asarray(q_min, float)), np.degrees(np.asarray(q_max, float))
    tight = np.degrees(float(scene.q_margin))
    for j in range(n):
        ax = fig.add_subplot(rows, cols, j + 1)
        _spray_shade(ax, scene.T)
        ax.plot(t, q[:, j], color="C0", lw=1.6, label="plan")
        ax.plot(t, qb[:, j], color="C3", lw=1.0, ls=":", label="seed timing")
        d_lo = min(q[:, j].min(), qb[:, j].min()) - lo[j]
        d_hi = hi[j] - max(q[:, j].max(), qb[:, j].max())
        near = hi[j] if d_hi <= d_lo else lo[j]
        ys = np.concatenate([q[:, j], qb[:, j], [near] if np.isfinite(near) else []])
        pad = 0.08 * max(ys.max() - ys.min(), 10.0)
        ax.set_ylim(ys.min() - pad, ys.max() + pad)
        for lim in (x for x in (lo[j], hi[j]) if np.isfinite(x)):  # none for a continuous joint
            ax.axhline(lim, color="k", ls="--", lw=1.2, label="limit" if lim == near else None)
            if tight > 0:
                inner = lim + tight if lim == lo[j] else lim - tight
                label = f"limit − {tight:.3g}° margin" if lim == near else None
                ax.axhline(inner, color="C1", ls="-.", lw=1, label=label)
        margin = min(q[:, j].min() - lo[j], hi[j] - q[:, j].max()) - tight
        ax.set_title(
            f"{names[j]}: limits [{lo[j]:+.0f}°, {hi[j]:+.0f}°]\nplan's margin {margin:.1f}°",
            fontsize=8,
        )
        ax.set_xlabel("time [s] (0 = spray opens)", fontsize=8)
        ax.set_ylabel("angle [deg]", fontsize=8)
        ax.tick_params(labelsize=7)
        if j == 0:
            ax.legend(fontsize=6, loc="best")
    fig.suptitle("Joint positions against each joint's limits (grey: spray window)", fontsize=10)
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
    """The nozzle path in the door frame (door-local x right, z up): the door panel, the ideal
    triangle and the path coloured by its tracking error [µm, log scale]; beside it the error
    (whole, along and across the path) and the stand-off along the stroke."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm

    fig = new_figure(12, 5.6)
    gs = fig.add_gridspec(2, 2, width_ratios=(1.2, 1))
    ax = fig.add_subplot(gs[:, 0])
    t = np.asarray(m["t"])
    spray = np.asarray(m["spray"])
    loc = np.asarray(m["p_nozzle"]) - np.asarray(door_origin(t))
    ideal = np.asarray(m["p_ideal"]) - np.asarray(door_origin(t))
    err_vec = np.asarray(m["p_nozzle"]) - np.asarray(m["p_ideal"])  # door axes = world axes
    err_um = 1e6 * np.asarray(m["err"])
    door = door_outline(scene)
    ax.fill(door[:, 0], door[:, 1], color="0.93", zorder=0)
    ax.plot(door[:, 0], door[:, 1], color="0.4", lw=1, label="door panel")
    V = np.asarray(vertices)
    tri = np.vstack([V, V[:1]])
    ax.plot(tri[:, 0], tri[:, 1], color="C1", lw=1, ls="--", label="ideal triangle", zorder=4)
    ax.plot(loc[~spray, 0], loc[~spray, 2], color="0.5", lw=1, ls=":", label="lead-in / lead-out")
    xz = loc[spray][:, [0, 2]]
    e_um = err_um[spray]
    norm = LogNorm(max(1e-3, float(e_um.max()) * 1e-4), max(float(e_um.max()), 2e-3))

    def coloured_path(axis, width):
        lc = LineCollection(np.stack([xz[:-1], xz[1:]], axis=1), cmap="viridis", norm=norm,
                            linewidths=width, zorder=3)  # fmt: skip
        lc.set_array(np.clip(e_um[:-1], norm.vmin, None))
        return axis.add_collection(lc)

    lc = coloured_path(ax, 4)
    fig.colorbar(lc, ax=ax, shrink=0.7, pad=0.01, label="tracking error |e| [µm] (log scale)")
    ax.plot([], [], color=pyplot().get_cmap("viridis")(0.9), lw=4, label="nozzle, coloured by |e|")
    ax.set_aspect("equal")
    ax.set_xlabel("door x [m]")
    ax.set_ylabel("door z [m]")
    ax.set_title(
        f"Nozzle in the door frame: tracking error vs the moving triangle "
        f"(max {e_um.max():.2f} µm)",
        fontsize=10,
    )
    ax.legend(fontsize=7, loc="upper left")
    ts = t[spray]
    corners = [0.0, scene.T / 3, 2 * scene.T / 3, scene.T]
    # the error split along the path (timing) and across it (geometry), in the door plane
    tangent = np.gradient(ideal[spray][:, [0, 2]], axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-15)
    e_xz = err_vec[spray][:, [0, 2]]
    along = 1e6 * np.abs(np.sum(e_xz * tangent, axis=1))
    across = 1e6 * np.abs(e_xz[:, 0] * tangent[:, 1] - e_xz[:, 1] * tangent[:, 0])
    ax2 = fig.add_subplot(gs[0, 1])
    ax2.plot(ts, e_um, color="C0", lw=1.4, label="|e|")
    ax2.plot(ts, along, color="C1", lw=0.8, label="along the path (timing)")
    ax2.plot(ts, across, color="C3", lw=0.8, label="across the path (in the door plane)")
    ax2.legend(fontsize=7)
    tol = 1e6 * float(scene.tracking_tol)
    ax2.set_title(f"tracking error along the stroke (limit {tol:g} µm)", fontsize=9)
    ax2.set_ylabel("|e| [µm]")
    ax2.set_ylim(0, None)
    ax3 = fig.add_subplot(gs[1, 1], sharex=ax2)
    nominal = float(scene.standoff_nominal)
    ax3.plot(ts, 1e6 * (np.asarray(m["standoff"])[spray] - nominal), color="C2", lw=1.2)
    ax3.set_title(
        f"stand-off − {1e3 * nominal:g} mm (band {1e3 * float(scene.standoff_min):g}–"
        f"{1e3 * float(scene.standoff_max):g} mm)",
        fontsize=9,
    )
    ax3.set_ylabel("[µm]")
    ax3.set_xlabel("time [s] (dotted: vertices)")
    for a in (ax2, ax3):
        for c in corners:
            a.axvline(c, color="0.6", ls=":", lw=1)
    return fig


def _capsule(ax, p0, p1, r: float, **kw):
    """The outline of a 2-D capsule (segment ``p0``–``p1``, radius ``r``) as a filled patch: the
    orthographic projection of a 3-D capsule is the 2-D capsule of the projected segment."""
    from matplotlib.patches import Polygon

    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    phi = np.arctan2(d[1], d[0]) if np.hypot(*d) > 1e-9 else 0.0
    a1 = np.linspace(phi - np.pi / 2, phi + np.pi / 2, 24)
    a0 = a1 + np.pi
    pts = np.vstack(
        [p1 + r * np.c_[np.cos(a1), np.sin(a1)], p0 + r * np.c_[np.cos(a0), np.sin(a0)]]
    )
    return ax.add_patch(Polygon(pts, closed=True, **kw))


_VIEWS = {  # projected axes, depth axis (drawn far to near), the viewer's label
    "front": ((0, 2), 1, "front view (world x–z, looking at the door)"),
    "side": ((1, 2), 0, "side view (world y–z)"),
}


def _draw_arm(ax, pts, radii, view: str, alpha: float = 1.0):
    """The arm's link capsules (``pts (K + 1, 3)``, ``radii (K,)`` [m]) in a 2-D view."""
    (i, j), depth, _ = _VIEWS[view]
    order = np.argsort(
        [-(pts[k, depth] + pts[k + 1, depth]) if view == "front" else 0 for k in range(len(radii))]
    )
    shades = pyplot().get_cmap("Blues")(np.linspace(0.85, 0.45, len(radii)))
    for k in order:
        color = "C1" if k == len(radii) - 1 else shades[k]
        _capsule(ax, pts[k, [i, j]], pts[k + 1, [i, j]], float(radii[k]), facecolor=color,
                 edgecolor="k", lw=0.6, alpha=alpha, zorder=3)  # fmt: skip
    ax.plot(pts[:-1, i], pts[:-1, j], "o", color="w", mec="k", ms=2.5, mew=0.5, zorder=4,
            alpha=alpha)  # fmt: skip
    ax.plot(pts[-1, i], pts[-1, j], "*", color="r", ms=9, zorder=5, alpha=alpha)


def _draw_cell(ax, scene, view: str, xc: float, door_alpha: float, lo, hi):
    """Floor, pedestal under the base, and the door (centred at world ``xc``) in a 2-D view."""
    from matplotlib.patches import Rectangle

    (i, j), _, _ = _VIEWS[view]
    fz = float(scene.floor_z)
    ax.add_patch(Rectangle((lo, fz - 0.08), hi - lo, 0.08, facecolor="0.75", hatch="///",
                           edgecolor="0.5", lw=0, zorder=1))  # fmt: skip
    ax.axhline(fz, color="0.3", lw=1, zorder=1)
    b = np.asarray(scene.base_xyz, float)
    r_ped = 0.1
    ax.add_patch(Rectangle((b[i] - r_ped, fz), 2 * r_ped, b[2] - fz, facecolor="0.55",
                           edgecolor="k", lw=0.6, zorder=2))  # fmt: skip
    door = door_outline(scene)
    y = float(scene.door_y)
    if view == "front":
        ax.fill(door[:, 0] + xc, door[:, 1], color="C1", alpha=0.12 * door_alpha, zorder=0.5)
        ax.plot(door[:, 0] + xc, door[:, 1], color="C1", lw=1, alpha=door_alpha, zorder=0.5)
    else:
        ax.add_patch(Rectangle((y, door[0, 1]), 0.02, door[2, 1] - door[0, 1], facecolor="C1",
                               alpha=0.5 * door_alpha, zorder=0.5))  # fmt: skip


def fig_robot_snapshots(
    scene, chain, times, door_origin, label="UR5e", *, vertices=None, m=None
) -> Figure:
    """The arm at start / middle / end of the spray window as its link capsules (the scene's
    ``link_radii``), in three front views with the moving door, its triangle and the paint laid
    so far, and one side view with the three snapshots overlaid; floor and pedestal drawn.

    ``chain`` ``(3, K + 1, 3)`` chain points [m] at ``times`` ``(3,)`` [s]; ``vertices`` the
    triangle's door-local ``(3, 2)`` (x, z) [m]; ``m`` the plan's fine-grid metrics (for the
    paint laid so far)."""
    chain = np.asarray(chain)
    radii = np.asarray(scene.link_radii, float)
    fig = new_figure(14, 4.6)
    gs = fig.add_gridspec(1, 4, width_ratios=(1, 1, 1, 0.8))
    xcs = [float(door_origin(tt)[0]) for tt in times]
    door = door_outline(scene)
    x_lo = min(chain[..., 0].min(), min(xcs) + door[:, 0].min()) - 0.1
    x_hi = max(chain[..., 0].max(), max(xcs) + door[:, 0].max()) + 0.1
    z_lo, z_hi = float(scene.floor_z) - 0.1, max(chain[..., 2].max(), door[:, 1].max()) + 0.1
    for k, (pts, tt, title) in enumerate(
        zip(chain, times, ("start", "middle", "end"), strict=True)
    ):
        ax = fig.add_subplot(gs[0, k])
        _draw_cell(ax, scene, "front", xcs[k], 1.0, x_lo, x_hi)
        if vertices is not None:
            V = np.asarray(vertices)
            tri = np.vstack([V, V[:1]])
            ax.plot(tri[:, 0] + xcs[k], tri[:, 1], color="C1", lw=0.8, ls="--", zorder=0.6)
        if m is not None:
            t = np.asarray(m["t"])
            done = np.asarray(m["spray"]) & (t <= tt + 1e-9)
            if done.any():
                laid = np.asarray(m["p_nozzle"])[done] - np.asarray(door_origin(t[done]))
                ax.plot(laid[:, 0] + xcs[k], laid[:, 2], color="C3", lw=3, alpha=0.8,
                        zorder=0.7, label="paint laid")  # fmt: skip
        _draw_arm(ax, pts, radii, "front")
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(z_lo, z_hi)
        ax.set_aspect("equal")
        ax.set_title(f"{title} of the stroke (t = {tt:.2f} s)", fontsize=9)
        ax.set_xlabel("world x [m]")
        if k == 0:
            ax.set_ylabel("world z [m]")
            if m is not None:
                ax.legend(fontsize=7, loc="upper left")
    ax = fig.add_subplot(gs[0, 3])
    y_lo = min(chain[..., 1].min(), -0.15) - 0.1
    y_hi = float(scene.door_y) + 0.12
    _draw_cell(ax, scene, "side", 0.0, 1.0, y_lo, y_hi)
    for k, pts in enumerate(chain):
        _draw_arm(ax, pts, radii, "side", alpha=(0.35, 0.6, 1.0)[k])
    ax.set_xlim(y_lo, y_hi)
    ax.set_ylim(z_lo, z_hi)
    ax.set_aspect("equal")
    ax.set_title("side view, 3 snapshots (faint: earlier)", fontsize=9)
    ax.set_xlabel("world y [m] (door at the right)")
    fig.suptitle(
        f"{label}: link capsules at their collision radii "
        f"({', '.join(f'{1e3 * r:.0f}' for r in radii)} mm; orange: sprayer), "
        "pedestal, floor, the moving door",
        fontsize=10,
    )
    return fig


def animate(scene, chain_t, t_frames, p_nozzle_t, door_origin, path: Path, fps: int = 15):
    """GIF of the robot painting the moving door; ``chain_t (F, 8, 3)``.

    The layout is computed once (constrained, on the first frame) and then frozen, and each
    frame is drawn once and taken from the canvas (Pillow writes the GIF): a 3D axes' layout
    and draw dominate, and a ``FuncAnimation`` save draws every frame three times."""
    from PIL import Image

    plt = pyplot()
    fig = plt.figure(figsize=(4.2, 3.6), layout="constrained", dpi=90)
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

    def frame(k):
        update(k)
        fig.canvas.draw()
        return Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB")

    try:
        images = [frame(0)]
        fig.set_layout_engine("none")  # keep the first frame's layout
        images += [frame(k) for k in range(1, len(t_frames))]
        with atomic_path(path) as tmp:
            images[0].save(
                tmp, format="GIF", save_all=True, append_images=images[1:],
                duration=int(1000 / fps), loop=0,
            )  # fmt: skip
    finally:
        plt.close(fig)
    return Path(path)


def film_figure(film: dict, fig_dir: Path) -> Path:
    """``paint_film.png``: the film map of :func:`jaxkin.painting.film.film_report`."""
    from jaxkin.studies.film_figures import fig_film

    fig = fig_film(
        film["x"], film["z"], film["thickness_um"], film["vertices"],
        title=f"dry film: mean {film['mean_um']:.1f} µm, CV {film['band_cv']:.3f}, corner "
        f"build-up ×{film['corner_buildup_max']:.2f}",
    )  # fmt: skip
    return save(fig, Path(fig_dir) / "paint_film.png")


def motion_figures(scene, robot, out: dict, extras: dict, fig_dir: Path, *, gif=True, task=None):
    """Draw the painting study's figures of the motion (all but the film map) into
    ``fig_dir``, one per step: a generator of the written paths (arguments as
    :func:`paint_figures`)."""
    fig_dir = Path(fig_dir)
    _, m, _ = out["plan"]
    _, mb, _ = out["baseline"]

    def door_origin(t):
        return np.asarray(task.door_origin(scene, np.asarray(t, float)))

    ur = robot.family == "ur"
    names = JOINT_NAMES if ur else tuple(robot.joint_names)
    if ur:
        reach = float(-robot.a[1] - robot.a[2] + robot.d[5])
        yield save(
            fig_placement(scene, m, reach, float(robot.d[3])), fig_dir / "paint_placement.png"
        )
    yield save(fig_path(scene, m, door_origin), fig_dir / "paint_path3d.png")
    V = np.asarray(task.triangle_vertices(scene))
    if "ws_margin" in extras:
        plan = out["plan"][0]
        branch = int(plan.branch) if hasattr(plan, "branch") else None
        yield save(
            fig_workspace(scene, extras["ws_x"], extras["ws_z"], extras["ws_margin"],
                          extras["ws_valid"], m, V, door_origin, branch),
            fig_dir / "paint_workspace.png",
        )  # fmt: skip
    yield save(
        fig_joints(scene, m, mb, np.asarray(robot.q_min), np.asarray(robot.q_max), names),
        fig_dir / "paint_joints.png",
    )
    yield save(
        fig_velocities(scene, m, mb, np.asarray(robot.qd_max), names),
        fig_dir / "paint_velocities.png",
    )
    yield save(
        fig_torques(scene, m, mb, np.asarray(robot.tau_max), names),
        fig_dir / "paint_torques.png",
    )
    yield save(fig_nozzle_door(scene, m, V, door_origin), fig_dir / "paint_nozzle_door.png")
    chain, chain_t = np.asarray(extras["chain"]), np.asarray(extras["chain_t"])
    yield save(
        fig_robot_snapshots(
            scene, chain[:3], chain_t[:3], door_origin, robot.name, vertices=V, m=m
        ),
        fig_dir / "paint_robot.png",
    )
    if gif:
        yield animation(scene, extras, fig_dir, task)


def animation(scene, extras: dict, fig_dir: Path, task) -> Path:
    """``paint_animation.gif`` (:func:`animate`) from the study's ``extras`` (``chain``,
    ``chain_t``: after the 3 snapshots, the animation frames)."""
    chain, chain_t = np.asarray(extras["chain"]), np.asarray(extras["chain_t"])

    def door_origin(t):
        return np.asarray(task.door_origin(scene, np.asarray(t, float)))

    return animate(
        scene, chain[3:], chain_t[3:], chain[3:, -1], door_origin,
        Path(fig_dir) / "paint_animation.gif",
    )  # fmt: skip


def paint_figures(
    scene, robot, out: dict, extras: dict, fig_dir: Path, *, gif: bool = True, task=None
) -> list:
    """Draw every figure of the painting study into ``fig_dir``; returns the written paths.

    ``out`` is :func:`jaxkin.painting.planner.plan_and_verify`'s result and ``extras`` the study's
    figure arrays (``ws_x``, ``ws_z`` ``(nz, nx)`` grid and ``ws_margin``, ``ws_valid``
    ``(nz, nx, 8)`` from :func:`jaxkin.painting.workspace.singularity_margin`, UR only;
    ``chain`` ``(F, n + 2, 3)`` robot points at ``chain_t``, the first 3 the snapshots;
    ``film`` the film report, optional), as host arrays. For an arm without the UR closed
    form the placement figure (drawn from the UR reach and wrist keep-out) and the workspace
    figure (closed-form singularity margin) are not drawn; the others show its ``n`` joints
    by their names.
    """
    written = [film_figure(extras["film"], fig_dir)] if "film" in extras else []
    return written + list(motion_figures(scene, robot, out, extras, fig_dir, gif=gif, task=task))


#: the workspace figure's grid of world (x, z) in the nozzle plane [m]
WORKSPACE_X = np.linspace(-0.6, 0.6, 61)
WORKSPACE_Z = np.linspace(-0.5, 0.6, 56)


def render_paint(inbox, fig_dir: Path) -> dict:
    """The painting study's figures in the figure process (:mod:`jaxkin.studies._render`).

    ``inbox`` yields three messages: ``dict(scene, robot, cache_dir)`` before the plan is
    computed (the workspace map is computed here meanwhile, UR only, with JAX's compilation
    cache at ``cache_dir``), ``dict(out, extras)`` when it is (host arrays), then
    ``dict(film=...)`` (the film report, or None for no film figure). All but the animation
    (:func:`render_gif`, drawn by a second process beside this one). Returns
    ``dict(written=[(file name, seconds), ...] in the study's order (the film map first),
    seconds={"workspace_map": s})``.
    """
    from jaxkin.studies import _common, _render

    msg = next(inbox)
    _common.enable_x64()
    import jax

    from jaxkin.painting import task
    from jaxkin.studies.paint import _enable_cache

    _enable_cache(msg["cache_dir"])
    scene, robot, extras = msg["scene"], msg["robot"], {}
    seconds = {}
    if robot.family == "ur":  # the singularity-margin map needs the closed form
        from jaxkin.painting.workspace import singularity_margin

        t0 = time.perf_counter()
        X, Z = np.meshgrid(WORKSPACE_X, WORKSPACE_Z)
        margin, valid = jax.device_get(jax.jit(singularity_margin)(scene, robot, X, Z))
        extras.update(ws_x=X, ws_z=Z, ws_margin=margin, ws_valid=valid)
        seconds["workspace_map"] = round(time.perf_counter() - t0, 4)
    msg = next(inbox)
    extras.update(msg["extras"])
    drawn = _render.timed(
        motion_figures(scene, robot, msg["out"], extras, fig_dir, gif=False, task=task)
    )
    film = next(inbox)["film"]
    if film is not None:
        drawn = _render.timed(film_figure(film, fig_dir) for _ in (0,)) + drawn
    return dict(written=drawn, seconds=seconds)


def render_gif(inbox, fig_dir: Path) -> dict:
    """The painting study's animation in its own figure process (the messages of
    :func:`render_paint`; the film is not needed). Returns ``dict(written=[(file name,
    seconds)], seconds={})``."""
    from jaxkin.studies import _common, _render

    scene = next(inbox)["scene"]
    _common.enable_x64()
    from jaxkin.painting import task

    extras = next(inbox)["extras"]
    return dict(written=_render.timed(animation(scene, extras, fig_dir, task) for _ in (0,)))
