"""The painting study end to end: plan + verify, exported files, independent recomputation.

One run of ``jaxkin paint`` on the default scene (no figures) is shared by the tests; its
numbers are recomputed here independently: the trajectory is rebuilt from the exported CSV
(quintic Hermite per interval from q, q̇, q̈ — exact for the cubic spline and the quintic
leads), the nozzle by NumPy DH products, the moving triangle from the DESIGN.md formulas.
"""

import csv
import json
import re

import numpy as np
import pytest
from helpers import fk_numpy

from jaxkin import paint
from jaxkin.scene import default_scene, robot_for
from jaxkin.studies import paint as study


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("jaxcache")


@pytest.fixture(scope="module")
def default_run(tmp_path_factory, cache_dir):
    out = tmp_path_factory.mktemp("paint")
    argv = ["--out", str(out), "--no-figures", "--cache-dir", str(cache_dir), "--repeats", "1"]
    rc = study.main(argv + ["--quiet"])
    report = json.loads((out / "paint_report.json").read_text())
    with open(out / "paint_trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    script = (out / "paint.script").read_text()
    return dict(rc=rc, report=report, header=header, data=data, script=script, out=out)


def _checks(report, key="plan"):
    return {c["name"]: c for c in report[key]["checks"]}


def test_default_scene_passes_every_check_including_torques(default_run):
    assert default_run["rc"] == 0
    report = default_run["report"]
    assert report["feasible"] and report["failing"] == []
    checks = _checks(report)
    for name in paint.GATING:
        assert checks[name]["passed"], (name, checks[name])
    torque = checks["torque"]
    assert max(torque["value"]) < 150.0 and torque["worst_margin"] > 0
    assert max(torque["value"][3:]) < 28.0
    # tracking on the fine grid, spray window: ≤ 0.1 mm
    assert report["plan"]["tracking_max_m"] <= 1e-4, report["plan"]["tracking_max_m"]
    assert report["plan"]["n_fine"] >= 5001  # 1 kHz over the spray window and the leads


def test_seed_timing_is_reported_failing_torques(default_run):
    report = default_run["report"]
    base = _checks(report, "baseline")
    assert not base["torque"]["passed"]
    assert max(base["torque"]["value"]) > 150.0, base["torque"]["value"]
    assert not base["qdd_limits"]["passed"]
    assert "torque" in report["baseline"]["failing"]
    # the seed's own check (static gravity torques) would have passed
    assert max(report["baseline"]["static_gravity_peak_Nm"]) < 150.0


def _hermite_quintic(t0, t1, y0, v0, a0, y1, v1, a1, t):
    """Independent quintic Hermite on [t0, t1] by solving the 6×6 system (NumPy)."""
    rows = []
    for tt in (t0, t1):
        rows.append([tt**k for k in range(6)])
        rows.append([k * tt ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * tt ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
    A = np.array([rows[0], rows[1], rows[2], rows[3], rows[4], rows[5]])
    b = np.stack([y0, v0, a0, y1, v1, a1])
    c = np.linalg.solve(A, b)
    return sum(c[k] * t[:, None] ** k for k in range(6))


def _ideal_nozzle(scene, t):
    """The moving triangle under the corner law, re-derived from DESIGN.md in NumPy."""
    L, Te, tb = scene.side, scene.T / 3, scene.corner_blend
    cx, cz = scene.bottom_centre
    V = np.array([[cx, cz + L * np.sqrt(3) / 2], [cx + L / 2, cz], [cx - L / 2, cz]])
    vc = L / (Te - tb)
    edge = np.minimum(np.floor(t / Te), 2).astype(int)
    tau = t - edge * Te

    def ramp(u):  # ∫ quintic smoothstep
        return u**4 * (2.5 - 3 * u + u**2)

    s = np.where(
        tau < tb,
        vc * tb * ramp(np.clip(tau / tb, 0, 1)),
        np.where(
            tau > Te - tb, L - vc * tb * ramp(np.clip((Te - tau) / tb, 0, 1)), vc * (tau - tb / 2)
        ),
    )
    d = (V[(edge + 1) % 3] - V[edge]) / L
    xz = V[edge] + s[:, None] * d
    x = scene.x0 + scene.conveyor_speed * t + xz[:, 0]
    return np.stack([x, np.full_like(x, scene.door_y - scene.standoff_nominal), xz[:, 1]], -1)


def test_report_matches_independent_recomputation_from_csv(default_run):
    scene = default_scene()
    robot = robot_for(scene)
    data, header = default_run["data"], default_run["header"]
    assert header[:7] == ["t", "q1", "q2", "q3", "q4", "q5", "q6"] and header[-1] == "spray"
    t, q, qd, qdd, spray = data[:, 0], data[:, 1:7], data[:, 7:13], data[:, 13:19], data[:, 19]
    assert np.allclose(np.diff(t), scene.dt)
    assert np.array_equal(spray.astype(bool), (t >= -1e-9) & (t <= scene.T + 1e-9))
    # rebuild the trajectory at 1 kHz inside the spray window from the CSV alone
    k0 = int(np.argmin(np.abs(t)))
    t_fine, q_fine = [], []
    for k in range(k0, k0 + scene.n_intervals):
        tt = np.linspace(t[k], t[k + 1], 10, endpoint=False)
        args = (q[k], qd[k], qdd[k], q[k + 1], qd[k + 1], qdd[k + 1])
        q_fine.append(_hermite_quintic(t[k], t[k + 1], *args[:3], *args[3:], tt))
        t_fine.append(tt)
    t_fine, q_fine = np.concatenate(t_fine), np.concatenate(q_fine)
    p = np.array([fk_numpy(robot, qi)[0][:3, 3] for qi in q_fine])
    err = np.linalg.norm(p - _ideal_nozzle(scene, t_fine), axis=-1)
    report = default_run["report"]["plan"]
    assert err.max() <= 1e-4
    assert np.isclose(err.max(), report["tracking_max_m"], rtol=1e-3, atol=1e-9), (
        err.max(),
        report["tracking_max_m"],
    )
    # nozzle axis perpendicular to the door along the way (NumPy FK)
    z = np.array([fk_numpy(robot, qi)[0][:3, 2] for qi in q_fine[::50]])
    assert np.degrees(np.arccos(np.clip(z[:, 1], -1, 1))).max() < 1e-3
    # peak joint speeds: the CSV knots never exceed the report's fine-grid peak
    assert np.all(np.abs(qd).max(0) <= np.array(report["qd_peak"]) + 1e-9)
    assert np.all(np.array(report["qd_peak"]) < np.pi)
    # starts and ends at rest
    assert np.allclose(qd[[0, -1]], 0.0, atol=1e-9) and np.allclose(qdd[[0, -1]], 0.0, atol=1e-9)


def test_urscript_has_one_servoj_per_sample_matching_the_csv(default_run):
    script, data = default_run["script"], default_run["data"]
    lines = script.splitlines()
    assert (
        lines[0].startswith("def jaxkin_paint():") and "end" in lines and lines[-1].endswith("()")
    )
    servo = [ln for ln in lines if ln.strip().startswith("servoj(")]
    assert len(servo) == data.shape[0]
    pattern = re.compile(r"servoj\(\[([^\]]+)\], t=([0-9.]+),")
    values = []
    for ln in servo:
        m = pattern.search(ln)
        assert m, ln
        assert float(m.group(2)) == pytest.approx(0.01)
        values.append([float(v) for v in m.group(1).split(",")])
    assert np.allclose(np.array(values), data[:, 1:7], atol=1e-6)
    opens = [i for i, ln in enumerate(lines) if "set_tool_digital_out(0, True)" in ln]
    assert len(opens) == 1
    # the spray opens right before the first sample with spray = 1
    first_on = int(np.flatnonzero(data[:, -1] == 1)[0])
    assert lines.index(servo[first_on]) == opens[0] + 1


def test_unreachable_scene_exits_1_and_names_the_failing_check(tmp_path, cache_dir, capsys):
    cfg = tmp_path / "far.toml"
    cfg.write_text("[door]\nplane_y_m = 2.0\n")
    argv = ["--config", str(cfg), "--out", str(tmp_path), "--no-figures", "--repeats", "1"]
    rc = study.main(argv + ["--cache-dir", str(cache_dir)])
    assert rc == 1
    out = capsys.readouterr().out
    assert "INFEASIBLE" in out and "ik" in out
    report = json.loads((tmp_path / "paint_report.json").read_text())
    assert not report["feasible"] and "ik" in report["failing"]
    assert "INFEASIBLE" in (tmp_path / "paint_report.md").read_text()


def test_invalid_config_gives_the_named_error_and_exit_2(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[conveyor]\nspeed_mps = -0.1\n")
    rc = study.main(["--config", str(cfg), "--out", str(tmp_path), "--no-figures"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "conveyor.speed_mps" in err and "[0, 2]" in err
