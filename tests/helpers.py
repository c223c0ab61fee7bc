"""Independent reference implementations and sampling helpers shared by the tests."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest

#: the XLA options the suite compiles with (``XLA_FLAGS``, set by tests/conftest.py) ...
XLA_TEST_OPTIONS = {"xla_backend_optimization_level": 0, "xla_cpu_use_fusion_emitters": False}
#: ... and XLA's own defaults of the same options, for a test of the arithmetic users get:
#: ``jax.jit(f).lower(x).compile(compiler_options=XLA_DEFAULTS)``
XLA_DEFAULTS = {"xla_backend_optimization_level": 2, "xla_cpu_use_fusion_emitters": True}


def slow(reason: str):
    """Skip unless ``JAXKIN_SLOW_TESTS=1``: for a test whose law a cheaper test of the default
    run already checks, and that costs tens of seconds of compilation more (``reason``)."""
    return pytest.mark.skipif(
        os.environ.get("JAXKIN_SLOW_TESTS") != "1",
        reason=f"{reason}; set JAXKIN_SLOW_TESTS=1 to run",
    )


BATCH_SHAPES = [(), (1,), (3, 2)]


def random_q(rng: np.random.Generator, shape=(), limit: float = np.pi) -> np.ndarray:
    """Joint angles uniform in [-limit, limit], shape ``shape + (6,)``."""
    return rng.uniform(-limit, limit, size=tuple(shape) + (6,))


def random_pose(rng: np.random.Generator, shape=()) -> np.ndarray:
    """Random rigid transforms (uniform rotations via QR, translations in [-1, 1] m)."""
    A = rng.normal(size=tuple(shape) + (3, 3))
    Q, R = np.linalg.qr(A)
    Q = Q * np.sign(np.diagonal(R, axis1=-2, axis2=-1))[..., None, :]
    Q = np.where(np.linalg.det(Q)[..., None, None] < 0, -Q, Q)
    T = np.zeros(tuple(shape) + (4, 4))
    T[..., :3, :3] = Q
    T[..., :3, 3] = rng.uniform(-1, 1, size=tuple(shape) + (3,))
    T[..., 3, 3] = 1.0
    return T


def dh_matrix(theta, d, a, alpha) -> np.ndarray:
    """Rz(θ)·Tz(d)·Tx(a)·Rx(α) as a plain 4×4 NumPy matrix (textbook form)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def fk_numpy(robot, q, T_world_base=None) -> tuple[np.ndarray, list[np.ndarray]]:
    """Reference FK for one configuration by 4×4 products: (tool pose, [frame 0..6])."""
    T = np.eye(4) if T_world_base is None else np.asarray(T_world_base, float)
    frames = [T]
    d, a, alpha, off = (
        np.asarray(x, float) for x in (robot.d, robot.a, robot.alpha, robot.theta_offset)
    )
    for i in range(6):
        T = T @ dh_matrix(q[i] + off[i], d[i], a[i], alpha[i])
        frames.append(T)
    return T @ np.asarray(robot.T_flange_tool, float), frames


def pinocchio_model(robot):
    """A Pinocchio model of the same DH chain, plus the ids of the flange and tool frames.

    Frame convention: Pinocchio's joint i frame is DH frame i-1 rotated by θ_i about its z
    axis (the joint axis), so each joint's placement in its parent is the previous link's
    ``Tz(d)·Tx(a)·Rx(α)``; the flange and tool are operational frames on joint 6.
    """
    import pinocchio as pin

    model = pin.Model()
    d, a, alpha = (np.asarray(x, float) for x in (robot.d, robot.a, robot.alpha))

    def link(i):
        return dh_matrix(0.0, d[i], a[i], alpha[i])

    parent = 0
    placement = np.eye(4)
    for i in range(6):
        M = pin.SE3(placement[:3, :3], placement[:3, 3])
        parent = model.addJoint(parent, pin.JointModelRZ(), M, f"joint{i + 1}")
        placement = link(i)
    flange = placement
    tool = flange @ np.asarray(robot.T_flange_tool, float)
    fl = model.addFrame(
        pin.Frame(
            "flange", parent, 0, pin.SE3(flange[:3, :3], flange[:3, 3]), pin.FrameType.OP_FRAME
        )
    )
    tl = model.addFrame(
        pin.Frame("tool", parent, 0, pin.SE3(tool[:3, :3], tool[:3, 3]), pin.FrameType.OP_FRAME)
    )
    return model, fl, tl


def generic_copy(robot, **changes):
    """The same arm declared ``family="generic"`` (no UR closed forms), with optional changes."""
    return robot.replace(**{"family": "generic", **changes})


def pinocchio_chain(robot):
    """A Pinocchio model of any jaxkin chain, built from its ``T_links``, joint types and
    inertials; returns ``(model, tool_frame_id)``.

    Pinocchio's joint ``i`` frame is ``frame_{i-1}·M_i(q_i)``, so joint ``i``'s placement in its
    parent joint is ``T_links[i-1]``; link ``i``'s inertial (given in ``frame_i``) is moved
    into the joint frame by ``T_links[i]``; the payload is a point mass on the last joint.
    """
    import pinocchio as pin

    model = pin.Model()
    L = np.asarray(robot.T_links, float)
    m = np.asarray(robot.link_mass, float)
    com = np.asarray(robot.link_com, float)
    inertia = np.asarray(robot.link_inertia, float)
    parent = 0
    for i, kind in enumerate(robot.joint_types):
        joint = pin.JointModelRZ() if kind == "revolute" else pin.JointModelPZ()
        placement = pin.SE3(L[i][:3, :3], L[i][:3, 3])
        parent = model.addJoint(parent, joint, placement, f"j{i + 1}")
        R, p = L[i + 1][:3, :3], L[i + 1][:3, 3]
        body = pin.Inertia(m[i], R @ com[i] + p, R @ inertia[i] @ R.T)
        model.appendBodyToJoint(parent, body, pin.SE3.Identity())
    tool = L[-1] @ np.asarray(robot.T_flange_tool, float)
    mp = float(robot.payload_mass)
    if mp > 0:
        r = tool[:3, :3] @ np.asarray(robot.payload_com, float) + tool[:3, 3]
        model.appendBodyToJoint(parent, pin.Inertia(mp, r, np.zeros((3, 3))), pin.SE3.Identity())
    fid = model.addFrame(
        pin.Frame("tool", parent, 0, pin.SE3(tool[:3, :3], tool[:3, 3]), pin.FrameType.OP_FRAME)
    )
    return model, fid


def random_chain(rng: np.random.Generator, types, *, dtype=None):
    """A random jaxkin chain: random rigid links (0.05–0.3 m), the given joint types,
    random positive inertials, a random tool and payload; limits ±3 (rad or m)."""
    import jaxkin as jk

    n = len(types)
    links = random_pose(rng, (n + 1,))
    links[..., :3, 3] *= 0.3
    A = rng.normal(size=(n, 3, 3)) * 0.05
    return jk.make_chain(
        links,
        types,
        -3.0 * np.ones(n),
        3.0 * np.ones(n),
        np.ones(n),
        100.0 * np.ones(n),
        rng.uniform(0.5, 3.0, n),
        rng.uniform(-0.1, 0.1, (n, 3)),
        A @ np.swapaxes(A, -1, -2) + 1e-3 * np.eye(3),
        T_flange_tool=random_pose(rng),
        payload_mass=1.0,
        payload_com=rng.uniform(-0.05, 0.05, 3),
        dtype=dtype,
    )


def run_on_four_cpu_devices(script: str, timeout: float = 300) -> str:
    """Run a Python script in a fresh interpreter with 4 forced host (CPU) devices.

    ``XLA_FLAGS`` must be set before jax is imported, and this test process has imported it
    already, hence the subprocess. Asserts a zero exit status; returns the script's stdout.
    """
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    ).strip()
    env["JAX_PLATFORMS"] = "cpu"
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=timeout
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res.stdout


# ---------------------------------------------------------------------------------------
# robot-program checkers: what a ROS 2 joint_trajectory_controller and a UR controller accept
# ---------------------------------------------------------------------------------------


def jtc_problems(msg, controller_joints, q_min, q_max, qd_max, qdd_max) -> list[str]:
    """Why ``joint_trajectory_controller`` (ros2_controllers, ``validate_trajectory_msg``)
    would refuse the parsed JointTrajectory ``msg``, or why it leaves the robot's limits.

    The controller's rules: joint names non-empty, unique, each one of the controller's; a
    zero header stamp (start on receipt) or one that does not end in the past; per point
    ``positions`` of length n, ``velocities``/``accelerations`` empty or of length n, no
    ``effort`` on a position interface; ``time_from_start`` strictly increasing; the last
    point at rest (|v| ≤ float32 epsilon unless ``allow_nonzero_velocity_at_trajectory_end``).
    Added here: integer ``sec``/``nanosec`` with ``0 ≤ nanosec < 1e9``, the first point at a
    time > 0, finite floats, an empty ``frame_id``, every sample within the limits."""
    out = []
    names = msg.get("joint_names") or []
    n = len(names)
    if not names:
        out.append("empty joint names")
    if len(set(names)) != n:
        out.append(f"repeated joint names {names}")
    out += [f"unknown joint {s!r}" for s in names if s not in controller_joints]
    header = msg.get("header", {})
    if header.get("stamp") != {"sec": 0, "nanosec": 0} or header.get("frame_id") != "":
        out.append(f"header {header!r}")
    points = msg.get("points") or []
    if not points:
        out.append("no points")
    times = []
    for i, p in enumerate(points):
        for field in ("positions", "velocities", "accelerations"):
            v = p.get(field)
            if not isinstance(v, list) or len(v) != n:
                out.append(f"point {i}: {field} has {None if v is None else len(v)} values")
            elif not all(isinstance(x, float) and np.isfinite(x) for x in v):
                out.append(f"point {i}: {field} holds a non-float or non-finite value")
        if p.get("effort"):
            out.append(f"point {i}: effort given")
        tfs = p.get("time_from_start", {})
        sec, ns = tfs.get("sec"), tfs.get("nanosec")
        if not (type(sec) is int and type(ns) is int and sec >= 0 and 0 <= ns < 10**9):
            out.append(f"point {i}: time_from_start {tfs!r}")
            continue
        times.append(sec * 10**9 + ns)
    if times and times[0] <= 0:
        out.append("the first point is at time 0")
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        out.append("time_from_start not strictly increasing")
    if out:
        return out
    last = np.abs(points[-1]["velocities"])
    if np.any(last > np.finfo(np.float32).eps):
        out.append(f"last point moving: {last.max():.3g} rad/s")
    q, qd, qdd = (
        np.array([p[f] for p in points]) for f in ("positions", "velocities", "accelerations")
    )
    for label, x, lo, hi in (
        ("q", q, q_min, q_max),
        ("qd", qd, -np.asarray(qd_max), qd_max),
        ("qdd", qdd, -qdd_max, qdd_max),
    ):
        if np.any(x < np.asarray(lo) - 1e-12) or np.any(x > np.asarray(hi) + 1e-12):
            out.append(f"{label} outside its limits")
    return out


#: every URScript call the painting programs may contain (UR's URScript manual, e-Series)
URSCRIPT_CALLS = {
    "movej",
    "servoj",
    "set_tool_digital_out",
    "get_standard_digital_in",
    "sync",
    "stopj",
    "encoder_enable_pulse_decode",
    "track_conveyor_linear",
    "stop_conveyor_tracking",
}


def urscript_problems(text: str) -> list[str]:
    """A small URScript linter: every call is a known function (or the program's own ``def``),
    ``def``/``while``/``if``/``thread`` blocks close with ``end`` in order, indentation follows
    the nesting (2 spaces), brackets balance, and the text ends by calling its program."""
    import re

    out, stack, defined = [], [], set()
    lines = text.splitlines()
    for i, line in enumerate(lines, 1):
        code = line.split("#", 1)[0].rstrip()
        if not code.strip():
            continue
        indent = len(code) - len(code.lstrip(" "))
        word = code.split()[0]
        depth = len(stack) - (word == "end")
        if indent != 2 * depth:
            out.append(f"line {i}: indentation {indent}, expected {2 * depth}: {line!r}")
        if word in ("def", "thread"):
            m = re.match(r"\s*(def|thread) ([A-Za-z_]\w*)\(\):$", code)
            if not m:
                out.append(f"line {i}: malformed {word}: {line!r}")
            else:
                defined.add(m.group(2))
            stack.append(word)
        elif word in ("while", "if"):
            if not code.endswith(":"):
                out.append(f"line {i}: {word} without ':': {line!r}")
            stack.append(word)
        elif word == "end":
            if code.strip() != "end" or not stack:
                out.append(f"line {i}: unmatched end")
            else:
                stack.pop()
        for name in re.findall(r"([A-Za-z_]\w*)\s*\(", code):
            if name not in URSCRIPT_CALLS | defined | {"def", "thread"}:
                out.append(f"line {i}: unknown call {name}()")
        for a, b in ("()", "[]"):
            if code.count(a) != code.count(b):
                out.append(f"line {i}: unbalanced {a}{b}: {line!r}")
    if stack:
        out.append(f"unclosed blocks {stack}")
    if (
        not lines
        or not re.fullmatch(r"[A-Za-z_]\w*\(\)", lines[-1])
        or lines[-1][:-2] not in defined
    ):
        out.append(f"the program does not end by calling its def: {lines[-1:]!r}")
    return out


# ---------------------------------------------------------------------------------------
# the command line's published runs (tests/test_contract_cli.py, tests/test_paint.py)
# ---------------------------------------------------------------------------------------


def _one_line(capsys, prog: str) -> str:
    """The single stderr line of a failed command (no traceback)."""
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: "), err
    assert "Traceback" not in err
    return lines[0]


def _publish(parent, files: dict, *, fail_in_body_after=None, name="paint", legacy=()):
    """One run writing ``files`` (name → bytes), optionally raising after some of them."""
    from jaxkin.studies import _io

    with _io.RunFolder(parent, name, meta=dict(study="test"), legacy=legacy) as run:
        for k, (filename, data) in enumerate(files.items()):
            if fail_in_body_after == k:
                raise OSError(errno.ENOSPC, "No space left on device")
            with open(run.path(filename), "wb") as fh:
                fh.write(data[: len(data) // 2])
                fh.flush()
                fh.write(data[len(data) // 2 :])
    return run.run_id


def _published(parent, name="paint"):
    """(run id, {file: bytes}) of the run published at ``parent/name`` (manifest checked)."""
    from jaxkin.studies import _io

    link = Path(parent) / name
    if not os.path.lexists(link):
        return None, {}
    manifest = _io.read_run(link)
    files = {f: (link / f).read_bytes() for f in manifest["files"]}
    return manifest["run_id"], files


def _leftovers(parent, name="paint"):
    runs = Path(parent) / f".{name}-runs"
    partial = (
        [p.name for p in runs.iterdir() if p.name.endswith(".partial")] if runs.exists() else []
    )
    links = [p.name for p in Path(parent).glob(f".{name}.*.link")]
    return partial + links
