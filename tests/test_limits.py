"""Joint-limit margins by hand, with inverse dynamics, per sample and per candidate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jaxkin.dynamics import inverse_dynamics
from jaxkin.limits import limit_margins
from jaxkin.models.ur import ur5e

ROBOT = ur5e(payload_mass=1.0)


def _motion():
    q = np.zeros((4, 6))
    q[1, 2] = 3.0  # elbow limit is ±π
    q[2, 0] = -6.0  # base limit ±2π
    qd = np.zeros((4, 6))
    qd[3, 4] = -3.5  # over π rad/s
    tau = np.zeros((4, 6))
    tau[0, 1] = 140.0
    tau[2, 3] = -30.0  # over 28 N·m
    return q, qd, tau


def test_limit_margins_by_hand_and_with_dynamics():
    q, qd, tau = _motion()
    m = limit_margins(ROBOT, q, qd, tau=tau)
    pos = np.asarray(m["position"]["margin"])
    assert abs(pos[2] - (math.pi - 3.0)) < 1e-12 and abs(pos[0] - (2 * math.pi - 6.0)) < 1e-12
    assert abs(pos[1] - 2 * math.pi) < 1e-12 and bool(m["position"]["ok"])
    assert abs(float(m["position"]["ratio"][2]) - 3.0 / math.pi) < 1e-12
    vel = np.asarray(m["velocity"]["margin"])
    assert abs(vel[4] - (math.pi - 3.5)) < 1e-12 and not bool(m["velocity"]["ok"])
    assert abs(float(m["velocity"]["ratio"][4]) - 3.5 / math.pi) < 1e-12
    tq = np.asarray(m["torque"]["margin"])
    assert abs(tq[1] - 10.0) < 1e-12 and abs(tq[3] + 2.0) < 1e-12
    assert not bool(m["torque"]["ok"]) and not bool(m["ok"])
    # without torques there is no torque entry; with qdd they come from inverse dynamics
    assert "torque" not in limit_margins(ROBOT, q, np.zeros_like(qd))
    rng = np.random.default_rng(8)
    qq, vv, aa = rng.uniform(-1, 1, (3, 5, 6))
    md = limit_margins(ROBOT, qq, vv, aa)
    peak = np.abs(np.asarray(inverse_dynamics(ROBOT, qq, vv, aa))).max(axis=0)
    assert np.abs(np.asarray(md["torque"]["peak"]) - peak).max() < 1e-12
    # per-candidate margins: reduce only over the time axis
    mc = limit_margins(ROBOT, np.stack([q, q]), np.stack([qd, 0 * qd]), axis=-2)
    assert mc["velocity"]["margin"].shape == (2, 6)
    assert np.asarray(mc["velocity"]["ok"]).tolist() == [False, True]


def test_per_sample_margins_safety_margin_acceleration_and_jerk():
    q, qd, tau = _motion()
    qdd = np.zeros((4, 6))
    qdd[1, 0] = -70.0
    qddd = np.zeros((4, 6))
    qddd[2, 5] = 2000.0
    m = limit_margins(
        ROBOT, q, qd, qdd, tau, qddd=qddd, qdd_max=60.0, qddd_max=2500.0, q_margin=0.2, axis=()
    )
    # axis=(): one margin per sample and joint, the distance to the nearer limit minus 0.2 rad
    pos = np.asarray(m["position"]["margin"])
    q_min, q_max = np.asarray(ROBOT.q_min), np.asarray(ROBOT.q_max)
    np.testing.assert_allclose(pos, np.minimum(q - q_min, q_max - q) - 0.2, atol=1e-15)
    assert np.asarray(m["position"]["ok"]).tolist() == [True, False, True, True]  # π − 3 < 0.2
    np.testing.assert_allclose(np.asarray(m["velocity"]["ratio"]), np.abs(qd) / math.pi)
    acc = np.asarray(m["acceleration"]["margin"])
    assert acc.shape == (4, 6) and abs(acc[1, 0] + 10.0) < 1e-12 and acc[0, 0] == 60.0
    assert np.asarray(m["jerk"]["ok"]).all() and abs(m["jerk"]["ratio"][2, 5] - 0.8) < 1e-15
    assert np.asarray(m["ok"]).tolist() == [True, False, False, False]
    # the given torques win over inverse dynamics
    np.testing.assert_array_equal(np.asarray(m["torque"]["peak"]), np.abs(tau))
    # acceleration and jerk entries need both the motion and the limit
    assert "acceleration" not in limit_margins(ROBOT, q, qd, tau=tau, qdd_max=60.0)
    assert "jerk" not in limit_margins(ROBOT, q, qd, tau=tau, qddd=qddd)


def test_float32_and_bad_inputs():
    q, qd, tau = _motion()
    m = limit_margins(ROBOT, q.astype(np.float32), qd.astype(np.float32), tau=tau)
    assert m["position"]["margin"].dtype == np.float32
    assert m["torque"]["margin"].dtype == np.float32
    with pytest.raises(ValueError, match="joint axis"):
        limit_margins(ROBOT, q, qd, axis=-1)
    with pytest.raises(ValueError, match=r"qd must have shape \(\.\.\., 6\)"):
        limit_margins(ROBOT, q, qd[:, :5])
    with pytest.raises(ValueError, match="finite"):
        limit_margins(ROBOT, np.full((2, 6), np.nan), np.zeros((2, 6)))
