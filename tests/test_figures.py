"""The study figures from synthetic data: each draws what its caption says (no study is run)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from matplotlib.patches import Polygon

from jaxkin.painting.scene import default_scene
from jaxkin.studies import paint_figures as viz
from jaxkin.studies import place_figures as pf


@pytest.fixture(scope="module")
def scene():
    return default_scene()


def _motion(n_joints: int, scene, offset: float = 0.0) -> dict:
    t = np.linspace(-1.0, scene.T + 1.0, 201)
    q = 0.3 * np.sin(t[:, None] + np.arange(n_joints)) + 0.2 * np.arange(n_joints) + offset
    return dict(t=t, q=q)


def test_joint_panels_one_per_joint_with_that_joints_limits(scene):
    """7 joints with 7 different limit pairs: 7 panels, each with dashed lines at its own limits
    [deg] and, with a position margin, dash-dotted lines that much inside."""
    scene = dataclasses.replace(scene, q_margin=0.1)
    q_min = -np.array([1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0])
    q_max = np.array([1.2, 1.7, 2.2, 2.7, 3.2, 3.7, 4.2])
    names = tuple(f"j{k}" for k in range(7))
    fig = viz.fig_joints(scene, _motion(7, scene), _motion(7, scene, 0.05), q_min, q_max, names)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 7, [ax.get_title() for ax in fig.axes]
    for j, ax in enumerate(panels):
        assert ax.get_title().startswith(f"j{j}: limits"), ax.get_title()
        flat = {ls: set() for ls in ("--", "-.")}
        for line in ax.get_lines():
            y = np.asarray(line.get_ydata(), float)
            if line.get_linestyle() in flat and len(y) == 2 and y[0] == y[1]:
                flat[line.get_linestyle()].add(round(float(y[0]), 6))
        lo, hi = np.degrees(q_min[j]), np.degrees(q_max[j])
        assert flat["--"] == {round(lo, 6), round(hi, 6)}, (j, flat)
        inner = {round(lo + np.degrees(0.1), 6), round(hi - np.degrees(0.1), 6)}
        assert flat["-."] == inner, (j, flat)
    viz.pyplot().close(fig)


def test_robot_capsules_have_the_scenes_link_radii(scene):
    """Every link is drawn as a capsule whose outline lies at its collision radius from the
    projected link segment (front view: world x–z), three snapshots plus the side view."""
    rng = np.random.default_rng(0)
    k = len(scene.link_radii)
    chain = np.cumsum(rng.uniform(-0.15, 0.15, (3, k + 1, 3)), axis=1)
    fig = viz.fig_robot_snapshots(scene, chain, np.array([0.0, 1.5, 3.0]), lambda t: np.array(
        [float(scene.x0) + 0.1 * t, float(scene.door_y), 0.0]))  # fmt: skip
    front = fig.axes[0]
    capsules = [p for p in front.patches if isinstance(p, Polygon) and p.get_zorder() == 3]
    assert len(capsules) == k
    side = [p for p in fig.axes[3].patches if isinstance(p, Polygon) and p.get_zorder() == 3]
    assert len(side) == 3 * k
    segs = chain[0][:, [0, 2]]
    radii = np.sort(np.asarray(scene.link_radii, float))
    found = []
    for poly in capsules:
        xy = poly.get_xy()
        best = np.inf
        for s in range(k):  # the segment this outline wraps: all its points at one distance
            a, b = segs[s], segs[s + 1]
            u = np.clip(((xy - a) @ (b - a)) / max((b - a) @ (b - a), 1e-18), 0.0, 1.0)
            d = np.linalg.norm(xy - (a + u[:, None] * (b - a)), axis=1)
            if np.ptp(d) < 1e-9:
                best = d.mean()
        found.append(best)
    np.testing.assert_allclose(np.sort(found), radii, atol=1e-9)
    viz.pyplot().close(fig)


def _placement_result(seed_slice_feasible: bool) -> dict:
    shape = (4, 3, 2, 3)  # x, y, z, stand-off
    axes = [np.linspace(-0.3, 0.3, 4), np.linspace(-0.6, 0.2, 3), np.array([-0.2, 0.0]),
            np.array([0.05, 0.1, 0.2])]  # fmt: skip
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 4)
    Z = np.zeros((len(g), 7))
    Z[:, [0, 1, 2, 5]] = g
    Z[:, 4] = -0.15
    feasible = np.ones(shape, bool)
    if not seed_slice_feasible:
        feasible[:, :, 1, 1] = False  # the seed's z = 0, stand-off 0.1
    steps, starts = 5, 3
    hist = np.linspace(0.5, -0.4, steps)[:, None] + 0.01 * np.arange(starts)
    z0 = dict(x=0.0, y=0.0, z=0.0, yaw=0.0, x0=-0.15, standoff=0.1, spin=0.0)
    zb = dict(z0, y=-0.55, z=-0.19, standoff=0.2)
    start_z = [[0.1 * s, -0.2, 0.0, 0.0, -0.15, 0.1, 0.0] for s in range(starts)]
    return dict(
        scene=dict(door_y=0.4, door_width=0.8, direction=1, conveyor_speed=0.1, T=3.0),
        variables=["x", "y", "z", "yaw", "x0", "standoff", "spin"],
        seed=dict(z=z0, objective=0.76, manipulability=0.1, peak_velocity=0.9),
        optimiser=dict(
            best=dict(z=zb),
            best_start=1,
            start_z=start_z,
            solver="lm",
            final_objective_exact=[-0.40, -0.45, -0.41],
            final_feasible=[True, True, False],
        ),  # fmt: skip
        sweep=dict(grid_shape=list(shape), best=dict(objective=-0.44)),
        _sweep=dict(
            Z=Z,
            manipulability=np.linspace(0, 1, len(Z)),
            peak_velocity=np.linspace(1, 0.5, len(Z)),
            feasible=feasible.ravel(),
        ),  # fmt: skip
        _history=hist,
        _path=np.zeros((steps, starts, 7)),
    )


@pytest.mark.parametrize("seed_feasible", [True, False])
def test_heatmaps_slice_at_the_optimum_and_the_seed_and_drop_empty_panels(seed_feasible):
    fig = pf.fig_heatmaps(_placement_result(seed_feasible))
    titles = [ax.get_title() for ax in fig.axes if "slice" in ax.get_title()]
    want = ["optimum's slice: base z -0.20 m, stand-off 0.200 m"]
    if seed_feasible:
        want.append("seed's slice: base z +0.00 m, stand-off 0.100 m")
    assert sorted(titles) == sorted(want * 2), titles  # two fields per slice
    for ax in fig.axes:
        if "slice" in ax.get_title():
            data = ax.collections[0].get_array()
            assert np.isfinite(np.ma.filled(data, np.nan)).any(), ax.get_title()  # no empty panel
    assert ("dropped: seed's slice" in fig.get_suptitle()) != seed_feasible
    pf.pyplot().close(fig)


def test_convergence_labels_every_start_and_marks_the_best():
    res = _placement_result(True)
    fig = pf.fig_convergence(res)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    starts = [s for s in labels if s.startswith("start ")]
    assert len(starts) == 3, labels
    for k, (label, f) in enumerate(zip(starts, [-0.40, -0.45, -0.41], strict=True)):
        assert label.startswith(f"start {k}: x {0.1 * k:+.2f}, y -0.20"), label
        assert f"→ {f:+.5f}" in label, label
    assert [s for s in starts if "← best" in s] == [starts[1]]
    assert "(infeasible)" in starts[2] and "(infeasible)" not in starts[0]
    pf.pyplot().close(fig)


def test_animation_one_gif_frame_per_time_the_robot_moves(scene, tmp_path):
    """animate: one GIF frame per time at the given rate, looping, the layout of the first
    frame kept (every frame the same size), and frames that differ where the robot moved."""
    from PIL import Image, ImageChops

    t = np.array([-0.5, 0.5, 1.5, 2.5])
    base = np.stack([np.zeros(8), np.linspace(-0.3, 0.0, 8), np.linspace(0.0, 0.8, 8)], -1)
    chain = np.stack([base + [0.1 * k, 0.0, 0.0] for k in range(len(t))])  # (F, 8, 3)

    def door_origin(tk):
        return np.array([float(scene.x0) + 0.1 * tk, float(scene.door_y), 0.0])

    path = viz.animate(scene, chain, t, chain[:, -1], door_origin, tmp_path / "a.gif", fps=10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]  # nothing left beside it
    with Image.open(path) as im:
        assert im.n_frames == len(t) and im.info["loop"] == 0 and im.info["duration"] == 100
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(im.convert("RGB"))
    assert len({f.size for f in frames}) == 1
    for a, b in zip(frames[:-1], frames[1:], strict=True):
        assert ImageChops.difference(a, b).getbbox() is not None  # the robot moved
