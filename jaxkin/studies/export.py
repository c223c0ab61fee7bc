"""The robot-side exports of a planned motion: a URScript program and the trajectory CSV.

Plain NumPy, no JAX: :func:`urscript` returns the program text (and refuses a motion outside the
robot's limits), :func:`write_trajectory_csv` writes the joint samples.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

#: UR's allowed ranges of the ``servoj`` arguments (URScript manual)
SERVOJ_LOOKAHEAD_S = (0.03, 0.2)
SERVOJ_GAIN = (100.0, 2000.0)
#: the e-Series controller's period [s] (500 Hz): ``servoj`` blocks for whole periods
UR_PERIOD_S = 0.002


def _in_range(name: str, value, lo: float, hi: float, unit: str = "") -> float:
    x = float(value)
    if not lo <= x <= hi:  # NaN fails too
        raise ValueError(f"urscript: {name} must be in [{lo:g}, {hi:g}]{unit}, got {value!r}")
    return x


def urscript(
    robot,
    t,
    q,
    spray,
    *,
    dt: float,
    qdd_max: float,
    lookahead_time: float = 0.03,
    gain: float = 300.0,
    movej_v: float = 0.5,
    movej_a: float = 0.5,
    name: str = "jaxkin_paint",
) -> str:
    """A URScript program replaying the joint samples with one ``servoj`` per sample.

    The arm first moves (``movej``) to the rest configuration of the first sample, waits for
    the door trigger on standard digital input 0, then streams every sample with
    ``servoj(q, t=dt, lookahead_time, gain)``; the spray valve (tool digital output 0) opens and
    closes with the ``spray`` column.

    Args:
        robot: the arm (its ``q_min``, ``q_max`` [rad] and ``qd_max`` [rad/s] are enforced).
        t: ``(n,)`` sample times [s], ``n ≥ 2``, spaced ``dt``.
        q: ``(n, 6)`` joint angles [rad].
        spray: ``(n,)`` valve open per sample.
        dt: the sample interval [s]: a whole number of 2 ms controller periods, at most 1 s.
        qdd_max: joint acceleration limit [rad/s²] for the stream and the first ``movej``.
        lookahead_time: ``servoj`` look-ahead [s], UR's range 0.03–0.2.
        gain: ``servoj`` proportional gain, UR's range 100–2000.
        movej_v, movej_a: speed [rad/s] (at most ``min(qd_max)``) and acceleration [rad/s²]
            (at most ``qdd_max``) of the first ``movej``.
        name: the program's name (an identifier).
    Raises:
        ValueError: refusing to write a program for any argument out of range, any commanded
            ``q`` outside the joint limits, or a commanded velocity ``Δq/dt`` or acceleration
            ``Δ²q/dt²`` beyond ``qd_max`` / ``qdd_max`` (a plan that failed its checks).
    """
    if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
        raise ValueError(f"urscript: name must be an identifier, got {name!r}")
    dt = _in_range("dt", dt, UR_PERIOD_S, 1.0, " s")
    periods = dt / UR_PERIOD_S
    if abs(periods - round(periods)) > 1e-6:
        raise ValueError(f"urscript: dt must be a multiple of {UR_PERIOD_S} s, got {dt!r}")
    qdd_max = _in_range("qdd_max", qdd_max, 0.0, np.inf, " rad/s²")
    lookahead_time = _in_range("lookahead_time", lookahead_time, *SERVOJ_LOOKAHEAD_S, " s")
    gain = _in_range("gain", gain, *SERVOJ_GAIN)
    q_min, q_max, qd_max = (np.asarray(x, float) for x in (robot.q_min, robot.q_max, robot.qd_max))
    movej_v = _in_range("movej_v", movej_v, 1e-3, float(np.min(qd_max)), " rad/s")
    movej_a = _in_range("movej_a", movej_a, 1e-3, qdd_max, " rad/s²")
    t, q, spray = np.asarray(t, float), np.asarray(q, float), np.asarray(spray)
    n = t.shape[0] if t.ndim == 1 else 0
    if n < 2 or q.shape != (n, 6) or spray.shape != (n,):
        raise ValueError(
            f"urscript: t, q, spray must have shapes (n,), (n, 6), (n,) with n >= 2, "
            f"got {t.shape}, {q.shape}, {spray.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.allclose(np.diff(t), dt, rtol=0.0, atol=1e-9)):
        raise ValueError(f"urscript: t must be finite and spaced dt = {dt:g} s")
    if not np.all(np.isfinite(q)):
        raise ValueError("urscript: q holds NaN or infinite values")

    lo, hi = np.broadcast_to(q_min, q.shape), np.broadcast_to(q_max, q.shape)
    for what, x, x_lo, x_hi, unit in (
        ("q", q, lo, hi, "rad"),
        (
            "the commanded speed |Δq|/dt",
            np.abs(np.diff(q, axis=0)) / dt,
            0.0 * lo[1:],
            qd_max,
            "rad/s",
        ),
        (
            "the commanded acceleration |Δ²q|/dt²",
            np.abs(np.diff(q, 2, axis=0)) / dt**2,
            0.0 * lo[2:],
            qdd_max,
            "rad/s²",
        ),
    ):
        x_hi = np.broadcast_to(x_hi, x.shape)
        excess = np.maximum(x_lo - x, x - x_hi)
        if np.any(excess > 0):
            k, j = np.unravel_index(int(np.argmax(excess)), x.shape)
            raise ValueError(
                f"urscript: refusing to write a robot program: {what} of joint {j + 1} at "
                f"sample {k} (t = {t[k]:.3f} s) is {x[k, j]:.4g} {unit}, outside "
                f"[{x_lo[k, j]:.4g}, {x_hi[k, j]:.4g}] {unit}"
            )

    lines = [
        f"def {name}():",
        "  # generated by jaxkin paint: one servoj per sample of the planned trajectory",
        f"  # {n} samples, dt = {dt:g} s, t from {t[0]:.3f} s to {t[-1]:.3f} s",
        "  set_tool_digital_out(0, False)",
        "  movej([" + ", ".join(f"{v:.6f}" for v in q[0]) + f"], a={movej_a:g}, v={movej_v:g})",
        "  # start with the door: wait for the conveyor trigger (spray opens lead_s later)",
        "  while not get_standard_digital_in(0):",
        "    sync()",
        "  end",
    ]
    on = False
    for k in range(n):
        if bool(spray[k]) != on:
            on = bool(spray[k])
            lines.append(f"  set_tool_digital_out(0, {'True' if on else 'False'})")
        joints = ", ".join(f"{v:.6f}" for v in q[k])
        lines.append(
            f"  servoj([{joints}], t={dt:g}, lookahead_time={lookahead_time:g}, gain={gain:g})"
        )
    if on:
        lines.append("  set_tool_digital_out(0, False)")
    lines += ["  stopj(2.0)", "end", f"{name}()", ""]
    return "\n".join(lines)


def write_trajectory_csv(path, t, q, qd, qdd, spray) -> Path:
    """Write the joint samples as CSV: ``t`` [s], ``q1..qN`` [rad], ``qd1..qdN`` [rad/s],
    ``qdd1..qddN`` [rad/s²] and ``spray`` (0/1), one row per sample ``t (n,)``; ``q``, ``qd``,
    ``qdd`` are ``(n, N)`` for an arm of ``N`` joints."""
    n_joints = np.shape(q)[-1]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["t"]
            + [f"q{i}" for i in range(1, n_joints + 1)]
            + [f"qd{i}" for i in range(1, n_joints + 1)]
            + [f"qdd{i}" for i in range(1, n_joints + 1)]
            + ["spray"]
        )
        for k in range(len(t)):
            w.writerow(
                [f"{t[k]:.6f}"]
                + [f"{v:.10f}" for v in q[k]]
                + [f"{v:.10f}" for v in qd[k]]
                + [f"{v:.10f}" for v in qdd[k]]
                + [int(spray[k])]
            )
    return Path(path)


__all__ = ["SERVOJ_GAIN", "SERVOJ_LOOKAHEAD_S", "UR_PERIOD_S", "urscript", "write_trajectory_csv"]
