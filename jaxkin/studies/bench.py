"""``jaxkin bench``: FK, geometric Jacobian and manipulability, jaxkin beside peer libraries.

The rules that make a row comparable (``docs/benchmarks.md`` explains each):

* the same UR5e DH table, built here for every library, and the same random configurations
  (fixed seed) for every library, in one process, one library after the other;
* one CPU core for every library: the measurement runs in a child process pinned to one CPU
  (``sched_setaffinity``) with XLA's intra-op thread pool off and every OpenMP/torch pool at one
  thread (``--cores all`` lifts this and the record says so);
* before a peer is timed, its result on the first ``CHECK_N`` configurations is compared with
  jaxkin's (``CHECK_TOL`` per dtype, the largest absolute difference of any entry); a peer that
  disagrees is recorded as disagreeing and not timed;
* a row lists only libraries that computed in its dtype (float64-only peers appear in float64
  rows only); a library that is slow per call is timed on the first configurations of the batch
  and the row says how many;
* manipulability: the peers build the 6×6 Jacobian and take ``|det J|``; jaxkin's row beside
  them does the same (``|det(jk.jacobian(robot, q))|``); jaxkin's closed-form ``|det J|``
  (``jk.manipulability(measure="yoshikawa")``, three sines, no Jacobian) is a group of its own.

Run time is the minimum over warm calls (``block_until_ready``), compile time apart.
The record (``benchmarks/bench_kinematics.json``, with the IK rows of
:mod:`jaxkin.studies.bench_ik` in ``benchmarks/bench_ik.json``) holds the environment and every
row; ``python -m jaxkin.studies.tables`` turns records into the README's tables.

One module on purpose (over 500 lines): the comparability rules above and every peer adapter
they constrain (DH table, dtype, thread pinning, check) are reviewed together, row by row.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import traceback
from pathlib import Path

import numpy as np

from jaxkin import _backend
from jaxkin.studies import _common

OPS = ("fk", "jacobian", "manipulability")
DTYPES = ("float32", "float64")
FULL_SIZES = (301, 10_000, 1_000_000)
QUICK_SIZES = (301, 2_000)
TARGETS_NS = {  # performance targets at N = 1 000 000 (per configuration)
    ("fk", "float32"): 50.0,
    ("fk", "float64"): 100.0,
    ("jacobian", "float64"): 150.0,
    ("manipulability", "float32"): 100.0,
    ("manipulability", "float64"): 100.0,
}
TARGET_N301_FK_US = 50.0
PEERS = ("numpy", "pinocchio", "rtb", "pytorch_kinematics", "jaik")
PEER_DISTRIBUTIONS = {
    "numpy": ("numpy",),
    "pinocchio": ("pin",),
    "rtb": ("roboticstoolbox-python",),
    "pytorch_kinematics": ("pytorch-kinematics", "torch"),
    "jaik": ("jaik",),
}
CHECK_N = 64  # configurations on which every peer is compared with jaxkin
CHECK_TOL = {"float64": 1e-9, "float32": 1e-4}  # max |peer − jaxkin| over every entry
LOOP_LIMIT = {False: 2_000, True: 200}  # per-configuration Python loops: timed on this many
BATCH_LIMIT = 100_000  # batched peers slower than ~1 µs/config: timed on at most this many
XLA_ONE_THREAD = _backend.XLA_ONE_THREAD
RECORDS = Path("benchmarks")


# ---------------------------------------------------------------------------------------
# thread budget and environment (shared with bench_ik)
# ---------------------------------------------------------------------------------------


def thread_budget() -> dict:
    """What this process may use: the CPUs it is pinned to and the thread settings in force."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = list(range(os.cpu_count() or 1))
    flags = os.environ.get("XLA_FLAGS", "")
    one = len(cpus) == 1 and "--xla_cpu_multi_thread_eigen=false" in flags
    return {
        "policy": "every library on one CPU core" if one else f"every library on {len(cpus)} CPUs",
        "pinned_cpus": cpus,
        "xla_flags": flags,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    }


def environment(versions: dict | None = None) -> dict:
    """The shared environment record (:func:`jaxkin.studies._common.environment`) and the
    thread budget in force (``threads``, :func:`thread_budget`)."""
    return dict(_common.environment(versions), threads=thread_budget())


def pinned_child(argv: list[str], module: str, cores: str, cpu: int | None) -> int:
    """Re-runs ``python -m module argv --in-process`` with the thread budget applied.

    ``cores == "1"``: the child pins itself (every thread it has, and so every thread it will
    create) to one CPU before any work (:func:`apply_pin`), XLA's intra-op pool is off and
    OpenMP/MKL pools have one thread. No ``preexec_fn``: forking a process that runs JAX
    threads is unsafe.
    """
    env = dict(os.environ)
    env.pop(_PIN_ENV, None)
    root = str(Path(__file__).resolve().parents[2])  # the child imports this same jaxkin
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    if cores == "1":
        allowed = sorted(os.sched_getaffinity(0))
        target = allowed[-1] if cpu is None else cpu
        if target not in allowed:
            raise SystemExit(f"--cpu must be one of {allowed}, got {target}")
        env[_PIN_ENV] = str(target)
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + XLA_ONE_THREAD).strip()
        env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", module, *argv, "--in-process"]
    return subprocess.run(cmd, env=env, check=False).returncode


_PIN_ENV = "JAXKIN_BENCH_CPU"


def apply_pin() -> None:
    """In the child: pins every thread of this process to the CPU named by the parent."""
    cpu = os.environ.get(_PIN_ENV)
    if cpu is None:
        return
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), {int(cpu)})
        except (ProcessLookupError, PermissionError):  # a thread that just ended
            pass
    os.sched_setaffinity(0, {int(cpu)})


# ---------------------------------------------------------------------------------------
# the DH table as plain numbers, and the independent NumPy reference
# ---------------------------------------------------------------------------------------


def dh_table(robot) -> dict[str, np.ndarray]:
    """The DH table and tool of a ``Robot`` as float64 NumPy arrays."""
    return {
        k: np.asarray(getattr(robot, k), np.float64)
        for k in ("d", "a", "alpha", "theta_offset", "T_flange_tool")
    }


def _dh_matrix_np(theta, d, a, alpha, dtype) -> np.ndarray:
    """Batched ``Rz(θ)·Tz(d)·Tx(a)·Rx(α)``: ``(N,)`` → ``(N, 4, 4)``."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha).astype(dtype), np.sin(alpha).astype(dtype)
    A = np.zeros(theta.shape + (4, 4), dtype)
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
    A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
    A[:, 3, 3] = 1
    return A


def numpy_frames(dh, q: np.ndarray) -> list[np.ndarray]:
    """Vectorised NumPy DH, ``q (N, 6)``: frames 0..6 and the tool, each ``(N, 4, 4)``."""
    dtype = q.dtype
    th = q + dh["theta_offset"].astype(dtype)
    T = np.broadcast_to(np.eye(4, dtype=dtype), q.shape[:-1] + (4, 4))
    frames = [T]
    for i in range(6):
        T = T @ _dh_matrix_np(
            th[:, i], dtype.type(dh["d"][i]), dtype.type(dh["a"][i]), dh["alpha"][i], dtype
        )
        frames.append(T)
    frames.append(T @ dh["T_flange_tool"].astype(dtype))
    return frames


def numpy_fk(dh, q):
    """Tool poses ``(N, 4, 4)`` of ``q (N, 6)`` by NumPy DH products."""
    return numpy_frames(dh, q)[-1]


def numpy_jacobian(dh, q):
    """Geometric Jacobians ``(N, 6, 6)``, rows ``[v; ω]`` in the base frame at the tool point."""
    frames = numpy_frames(dh, q)
    p = frames[-1][:, :3, 3]
    z = np.stack([f[:, :3, 2] for f in frames[:6]], axis=-1)  # (N, 3, 6)
    o = np.stack([f[:, :3, 3] for f in frames[:6]], axis=-1)
    v = np.cross(z, p[:, :, None] - o, axis=1)
    return np.concatenate([v, z], axis=1)


def numpy_manipulability(dh, q):
    """Yoshikawa's measure ``|det J|`` ``(N,)`` from the NumPy Jacobian."""
    return np.abs(np.linalg.det(numpy_jacobian(dh, q)))


def pose_errors(T_fk: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] and rotation angle [rad] between poses ``(..., 4, 4)``."""
    pos = np.linalg.norm(T_fk[..., :3, 3] - T[..., :3, 3], axis=-1)
    R = T_fk[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    rot = np.arctan2(np.linalg.norm(w, axis=-1) / 2, c)
    return pos, rot


# ---------------------------------------------------------------------------------------
# peers: each adapter returns a dict op -> (callable(q) -> result, how it is computed)
# ---------------------------------------------------------------------------------------


def numpy_ops(dh, dtype: str):
    ops = {
        "fk": (lambda q: numpy_fk(dh, q), "batched 4×4 products"),
        "jacobian": (lambda q: numpy_jacobian(dh, q), "batched cross products"),
        "manipulability": (lambda q: numpy_manipulability(dh, q), "Jacobian + np.linalg.det"),
    }
    return ops, np.__version__


def _pinocchio_model(dh):
    import pinocchio as pin

    model = pin.Model()
    parent, placement = 0, np.eye(4)
    for i in range(6):
        M = pin.SE3(placement[:3, :3], placement[:3, 3])
        parent = model.addJoint(parent, pin.JointModelRZ(), M, f"joint{i + 1}")
        placement = _dh_matrix_np(np.zeros(1), dh["d"][i], dh["a"][i], dh["alpha"][i], np.float64)[
            0
        ]
    tool = placement @ dh["T_flange_tool"]
    frame = pin.Frame("tool", parent, 0, pin.SE3(tool[:3, :3], tool[:3, 3]), pin.FrameType.OP_FRAME)
    return model, model.addFrame(frame)


def pinocchio_ops(dh, dtype: str):
    import pinocchio as pin

    if dtype != "float64":
        return None, pin.__version__
    model, tool_id = _pinocchio_model(dh)
    data = model.createData()
    rf = pin.LOCAL_WORLD_ALIGNED

    def fk(q):
        out = np.empty((len(q), 4, 4))
        for k, x in enumerate(q):
            pin.forwardKinematics(model, data, x)
            out[k] = pin.updateFramePlacement(model, data, tool_id).homogeneous
        return out

    def jac(q):
        out = np.empty((len(q), 6, 6))
        for k, x in enumerate(q):
            out[k] = pin.computeFrameJacobian(model, data, x, tool_id, rf)
        return out

    def manip(q):
        out = np.empty(len(q))
        for k, x in enumerate(q):
            out[k] = abs(np.linalg.det(pin.computeFrameJacobian(model, data, x, tool_id, rf)))
        return out

    loop = "one call per configuration, Python loop"
    ops = {"fk": (fk, loop), "jacobian": (jac, loop), "manipulability": (manip, loop + " + det")}
    return ops, pin.__version__


def _rtb_ets(dh):
    from roboticstoolbox import ET

    ets = None
    for i in range(6):
        seg = ET.Rz(jindex=i)
        if dh["d"][i] != 0:
            seg = seg * ET.tz(dh["d"][i])
        if dh["a"][i] != 0:
            seg = seg * ET.tx(dh["a"][i])
        if dh["alpha"][i] != 0:
            seg = seg * ET.Rx(dh["alpha"][i])
        ets = seg if ets is None else ets * seg
    return ets


def rtb_ops(dh, dtype: str):
    import roboticstoolbox as rtb

    if dtype != "float64":
        return None, rtb.__version__
    if np.any(dh["theta_offset"] != 0):
        raise ValueError("the Robotics Toolbox adapter assumes zero joint offsets")
    ets, tool = _rtb_ets(dh), dh["T_flange_tool"]

    def fk(q):
        return ets.eval(q, tool=tool)

    def jac(q):
        return np.stack([ets.jacob0(x, tool=tool) for x in q])

    def manip(q):
        return np.asarray(ets.manipulability(q, method="yoshikawa"))

    ops = {
        "fk": (fk, "ETS.eval, whole batch in C++"),
        "jacobian": (jac, "jacob0, one call per configuration"),
        "manipulability": (manip, "manipulability (jacob0 + det), per configuration"),
    }
    return ops, rtb.__version__


def dh_urdf(dh, limits=None) -> str:
    """A URDF of the DH chain: joint i sits at the previous link's ``Tz(d)·Tx(a)·Rx(α)``.

    ``limits``: optional ``(6, 2)`` joint position limits [rad] (default ±2π).
    """
    limits = np.tile([-2 * np.pi, 2 * np.pi], (6, 1)) if limits is None else np.asarray(limits)
    links = ['<link name="base"/>'] + [f'<link name="link{i + 1}"/>' for i in range(6)]
    joints, parent = [], "base"
    xyz, rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i in range(6):
        joints.append(
            f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i + 1}"/><origin xyz="{_num(*xyz)}" rpy="{_num(*rpy)}"/>'
            '<axis xyz="0 0 1"/>'
            f'<limit lower="{_num(limits[i, 0])}" upper="{_num(limits[i, 1])}" effort="1" '
            'velocity="1"/>'
            "</joint>"
        )
        parent = f"link{i + 1}"
        xyz, rpy = (dh["a"][i], 0.0, dh["d"][i]), (dh["alpha"][i], 0.0, 0.0)
    T = np.eye(4)
    T[:3, :3] = _rx(rpy[0])
    T[:3, 3] = xyz
    T = T @ dh["T_flange_tool"]
    links.append('<link name="tool"/>')
    joints.append(
        f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
        f'<origin xyz="{_num(*T[:3, 3])}" rpy="{_num(*_rpy(T[:3, :3]))}"/></joint>'
    )
    return '<robot name="dh">' + "".join(links + joints) + "</robot>"


def _num(*xs) -> str:
    return " ".join(f"{float(x):.17g}" for x in xs)


def _rx(a) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rpy(R) -> tuple[float, float, float]:
    """URDF roll–pitch–yaw (R = Rz(y)·Ry(p)·Rx(r)) of a rotation matrix."""
    p = float(np.arcsin(np.clip(-R[2, 0], -1, 1)))
    r = float(np.arctan2(R[2, 1], R[2, 2]))
    y = float(np.arctan2(R[1, 0], R[0, 0]))
    return r, p, y


def pytorch_kinematics_chain(dh, dtype: str, limits=None):
    """A ``pytorch_kinematics.SerialChain`` of the DH table, built from frames in ``dtype``;
    ``limits``: optional ``(6, 2)`` joint limits [rad] (default ±2π).

    Built frame by frame rather than from a URDF string: pytorch_kinematics parses URDF angles
    in float32, which moves a float64 chain by ~2.5e-8 m from the DH table.
    """
    import pytorch_kinematics as pk
    import torch
    from pytorch_kinematics import frame as pkf

    tdtype = getattr(torch, dtype)
    limits = np.tile([-2 * np.pi, 2 * np.pi], (6, 1)) if limits is None else np.asarray(limits)

    def offset(M):
        return pk.Transform3d(matrix=torch.tensor(M[None], dtype=tdtype), dtype=tdtype)

    root = pkf.Frame("base", link=pkf.Link("base"), joint=pkf.Joint(dtype=tdtype))
    parent, placement = root, np.eye(4)
    for i in range(6):
        child = pkf.Frame(
            f"link{i + 1}",
            link=pkf.Link(f"link{i + 1}"),
            joint=pkf.Joint(
                f"joint{i + 1}",
                offset=offset(placement),
                joint_type="revolute",
                axis=(0.0, 0.0, 1.0),
                dtype=tdtype,
                limits=(float(limits[i, 0]), float(limits[i, 1])),
            ),
        )
        parent.children = [child]
        parent = child
        placement = _dh_matrix_np(np.zeros(1), dh["d"][i], dh["a"][i], dh["alpha"][i], np.float64)[
            0
        ]
    tool = pkf.Frame(
        "tool",
        link=pkf.Link("tool"),
        joint=pkf.Joint("tool_joint", offset=offset(placement @ dh["T_flange_tool"]), dtype=tdtype),
    )
    parent.children = [tool]
    return pk.SerialChain(pk.Chain(root, dtype=tdtype), "tool", dtype=tdtype)


def pytorch_kinematics_ops(dh, dtype: str):
    import pytorch_kinematics as pk
    import torch

    tdtype = getattr(torch, dtype)
    if np.any(dh["theta_offset"] != 0):
        raise ValueError("the pytorch_kinematics adapter assumes zero joint offsets")
    chain = pytorch_kinematics_chain(dh, dtype)

    def fk(q):
        with torch.no_grad():
            return chain.forward_kinematics(torch.as_tensor(q, dtype=tdtype)).get_matrix().numpy()

    def jac(q):
        with torch.no_grad():
            return chain.jacobian(torch.as_tensor(q, dtype=tdtype)).numpy()

    def manip(q):
        with torch.no_grad():
            J = chain.jacobian(torch.as_tensor(q, dtype=tdtype))
            return torch.linalg.det(J).abs().numpy()

    how = f"batched torch on the CPU, {torch.get_num_threads()} thread(s)"
    ops = {"fk": (fk, how), "jacobian": (jac, how), "manipulability": (manip, how + " + det")}
    version = getattr(pk, "__version__", None) or _common.dist_version("pytorch-kinematics")
    return ops, f"{version}, torch {torch.__version__}"


def jaik_ops(dh, dtype: str):
    """jaik's generated closed-form UR5e FK under ``jit(vmap)``, FK only (its outputs are the
    DH flange pose, like jaxkin's with tool = flange)."""
    import jaik
    import jax
    import jax.numpy as jnp

    _require_jaik_ur5e(dh)
    fk1, _, _ = jaik.make_robot("UR5e", format="T")
    f = jax.jit(jax.vmap(fk1))

    def fk(q):
        return f(q).block_until_ready()

    ops = {"fk": (fk, "generated closed form, jit(vmap)")}
    extra = {"to_device": lambda q: jnp.asarray(q, dtype)}
    return ops, f"{_common.dist_version('jaik')} (UR5e)", extra


def _require_jaik_ur5e(dh) -> None:
    """jaik writes a robot's code with SymPy on first use (several CPU minutes, once) and ships
    only the UR10e's and UR3's: without a generated UR5e module it is skipped, loudly."""
    import importlib.util

    from jaik.kinematics.UR_params import _UR_PARAMS

    if importlib.util.find_spec("jaik._jax._generated.ur5e") is None:
        raise ImportError(
            "jaik has no generated UR5e code; generate it once (minutes) with "
            "python -c \"import jaik; jaik.make_robot('UR5e')\""
        )
    p = _UR_PARAMS["UR5e"]
    for key in ("d", "a"):
        if not np.allclose(p[key], dh[key], atol=1e-12):
            raise ValueError(f"jaik's UR5e {key} {p[key]} differs from jaxkin's {dh[key]}")
    if not np.allclose(dh["T_flange_tool"], np.eye(4)):
        raise ValueError("the jaik adapter assumes tool = flange")


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------


def _budget(quick: bool, n: int) -> float:
    return (0.3 if quick else 1.5) if n <= 20_000 else (1.0 if quick else 3.0)


def _peer_limit(peer: str, op: str, quick: bool) -> int:
    """Largest number of configurations a peer is timed on (per-item time is reported)."""
    if peer == "pinocchio" or (peer == "rtb" and op != "fk"):
        return LOOP_LIMIT[quick]
    if peer in ("numpy", "pytorch_kinematics"):
        return BATCH_LIMIT
    return 10**9


def _jaxkin_fns():
    import jax.numpy as jnp

    import jaxkin as jk

    return {
        ("fk", "fk"): (jk.fk, "jax.jit(jk.fk)"),
        ("jacobian", "jacobian"): (jk.jacobian, "jax.jit(jk.jacobian)"),
        ("manipulability", "from the Jacobian"): (
            lambda robot, q: jnp.abs(jnp.linalg.det(jk.jacobian(robot, q))),
            "jax.jit(|det(jk.jacobian)|)",
        ),
        ("manipulability", "closed form"): (
            lambda robot, q: jk.manipulability(robot, q, measure="yoshikawa"),
            'jax.jit(jk.manipulability(measure="yoshikawa")): closed-form |det J|',
        ),
    }


def _load_peers(peers, dh, log):
    """``{(peer, dtype): (ops, extra)}``, versions, and why a peer was skipped."""
    adapters = {
        "numpy": numpy_ops,
        "pinocchio": pinocchio_ops,
        "rtb": rtb_ops,
        "pytorch_kinematics": pytorch_kinematics_ops,
        "jaik": jaik_ops,
    }
    loaded, versions, skipped = {}, {}, {}
    for peer in peers:
        if peer not in adapters:
            raise ValueError(f"peers must be among {PEERS}, got {peer!r}")
        for dtype in DTYPES:
            try:
                out = adapters[peer](dh, dtype)
            except Exception as exc:  # a peer that does not install or import is skipped
                skipped[peer] = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
                break
            ops = out[0]
            versions.update({d: _common.dist_version(d) for d in PEER_DISTRIBUTIONS[peer]})
            if ops is not None:
                loaded[(peer, dtype)] = (ops, out[2] if len(out) > 2 else {})
    for peer, why in skipped.items():
        log(f"  SKIPPING {peer}: {why}")
    return loaded, versions, skipped


def run(sizes, quick: bool, peers=PEERS, ops=OPS, log=print) -> dict:
    """Times every (op, N, dtype) for jaxkin and the peers; returns ``{"rows", "versions",
    "skipped"}``. Each row: ``op, group, n, dtype, library, method, status`` (``timed``,
    ``disagrees``, ``error``) and, when timed, ``ns`` / ``cpu_ns`` per configuration,
    ``timed_n``, ``calls``, ``max_abs_diff`` and ``check_tol``; jaxkin's rows add
    ``compile_s`` and ``call_us`` (one call, dispatch included). float64 rows need
    ``jax_enable_x64`` (set by :func:`main`)."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk

    _common.require_x64("jaxkin.studies.bench.run")

    if "pytorch_kinematics" in peers:
        try:
            import torch

            torch.set_num_threads(len(thread_budget()["pinned_cpus"]))
        except ImportError:
            pass
    rng = np.random.default_rng(0)
    q_all = rng.uniform(-np.pi, np.pi, (max(sizes), 6))
    robot64 = jk.ur5e()
    dh = dh_table(robot64)
    loaded, versions, skipped = _load_peers(peers, dh, log)
    versions.update(jax=jax.__version__, jaxlib=_common.dist_version("jaxlib"))
    rows = []
    for (op, group), (fn, how) in _jaxkin_fns().items():
        if op not in ops:
            continue
        for n in sizes:
            for dtype in DTYPES:
                q_np = q_all[:n].astype(dtype)
                robot = robot64.astype(dtype)
                q = jnp.asarray(q_np)
                f = jax.jit(fn)

                def call(f=f, q=q, r=robot):
                    return f(r, q).block_until_ready()

                ref, first = _common.call_timed(call, block=False)  # trace, compile, run
                timing = _common.best_of(call, budget_s=_budget(quick, n), first=first, block=False)
                wall, cpu, calls = timing.run_s, timing.run_cpu_s, timing.calls
                base = dict(op=op, group=group, n=n, dtype=dtype)
                rows.append(
                    dict(
                        base,
                        library="jaxkin",
                        method=how,
                        status="timed",
                        ns=wall / n * 1e9,
                        cpu_ns=cpu / n * 1e9,
                        timed_n=n,
                        calls=calls,
                        call_us=wall * 1e6,
                        compile_s=timing.compile_s,
                    )
                )
                log(_row_line(rows[-1]))
                if group == "closed form":
                    continue
                ref = np.asarray(ref[:CHECK_N], np.float64)
                for (peer, pdtype), (peer_ops, extra) in loaded.items():
                    if pdtype != dtype or op not in peer_ops:
                        continue
                    rows.append(_peer_row(base, peer, peer_ops[op], extra, q_np, ref, quick))
                    log(_row_line(rows[-1]))
    return {"rows": rows, "versions": versions, "skipped": skipped}


def _peer_row(base, peer, op_fn, extra, q_np, ref, quick) -> dict:
    fn, how = op_fn
    row = dict(base, library=peer, method=how, check_tol=CHECK_TOL[base["dtype"]])
    m = min(base["n"], _peer_limit(peer, base["op"], quick))
    to_device = extra.get("to_device", lambda x: x)
    try:
        out = np.asarray(fn(to_device(q_np[:CHECK_N])), np.float64)
        diff = float(np.max(np.abs(out - ref))) if out.shape == ref.shape else float("inf")
        row["max_abs_diff"] = diff
        if not diff <= row["check_tol"]:
            row["status"] = "disagrees"
            return row
        qp = to_device(q_np[:m])
        timing = _common.best_of(lambda: fn(qp), budget_s=_budget(quick, m), block=False)
        wall, cpu, calls = timing.run_s, timing.run_cpu_s, timing.calls
    except Exception:
        row.update(status="error", why=traceback.format_exc().splitlines()[-1][:200])
        return row
    row.update(status="timed", ns=wall / m * 1e9, cpu_ns=cpu / m * 1e9, timed_n=m, calls=calls)
    return row


def _row_line(row) -> str:
    what = (
        f"{row['ns']:.1f} ns/config (timed on {row['timed_n']})"
        if row["status"] == "timed"
        else f"{row['status'].upper()} {row.get('max_abs_diff', row.get('why', ''))}"
    )
    return (
        f"  {row['op']:<15} {row['group']:<18} N={row['n']:<8} {row['dtype']} "
        f"{row['library']:<19} {what}"
    )


def targets(rows: list[dict]) -> list[dict]:
    """Which performance targets jaxkin's rows meet (``target``, ``got``, ``unit``, ``met``)."""
    mine = {(r["op"], r["group"], r["n"], r["dtype"]): r for r in rows if r["library"] == "jaxkin"}
    out = []
    for (op, dtype), limit in TARGETS_NS.items():
        group = "closed form" if op == "manipulability" else op
        r = mine.get((op, group, 1_000_000, dtype))
        if r is not None:
            got = r["ns"]
            out.append(
                dict(target=f"{op} {dtype}, N = 10⁶: ≤ {limit:g} ns per configuration", got=got)
            )
            out[-1].update(unit="ns", met=got <= limit)
    for dtype in DTYPES:
        r = mine.get(("fk", "fk", 301, dtype))
        if r is not None:
            got = r["call_us"]
            target = f"fk {dtype}, N = 301: one call ≤ {TARGET_N301_FK_US:g} µs"
            out.append(dict(target=target, got=got, unit="µs", met=got <= TARGET_N301_FK_US))
    return out


RULES = {
    "configurations": "the same uniform random UR5e configurations (seed 0) for every library",
    "threads": "see environment.threads",
    "check": (
        f"each peer's result on the first {CHECK_N} configurations against jaxkin's, max |Δ| of "
        "any entry ≤ check_tol (float64 1e-9, float32 1e-4), before it is timed"
    ),
    "timing": (
        "minimum over warm calls (the first call is a warm-up) with block_until_ready; "
        "per configuration = call time / timed_n; jaxkin's compile time apart"
    ),
    "manipulability": (
        "group 'from the Jacobian': every library builds the 6×6 Jacobian and takes |det|; "
        "group 'closed form': jaxkin's three-sine |det J|, no peer, no ratio"
    ),
}


def main(argv: list[str] | None = None) -> int:
    """Runs the benchmark; prints the tables; writes the record(s). Returns 0. With ``--gpu``
    the accelerator set of :mod:`jaxkin.studies.bench_gpu` runs instead."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--gpu" in argv:  # the accelerator set: its own options and record
        from jaxkin.studies import bench_gpu

        return bench_gpu.main([a for a in argv if a != "--gpu"])
    parser = argparse.ArgumentParser(prog="jaxkin bench", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--gpu",
        action="store_true",
        help="the benchmark set on the GPU instead (jaxkin bench --gpu --help for its options)",
    )
    parser.add_argument("--quick", action="store_true", help=f"small N only {QUICK_SIZES}")
    parser.add_argument("--sizes", type=int, nargs="+", help=f"batch sizes (default {FULL_SIZES})")
    parser.add_argument("--ops", nargs="+", default=list(OPS), choices=OPS)
    parser.add_argument(
        "--peers", nargs="*", default=list(PEERS), help=f"peers to run (default: {' '.join(PEERS)})"
    )
    parser.add_argument("--no-ik", action="store_true", help="skip jaxkin.studies.bench_ik")
    parser.add_argument(
        "--out",
        type=Path,
        help="folder for the records (default: benchmarks/ for a full run, results/ with --quick)",
    )
    parser.add_argument(
        "--cores", choices=("1", "all"), default="1", help="thread budget of every library"
    )
    parser.add_argument("--cpu", type=int, help="the CPU to pin to with --cores 1 (default: last)")
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not args.in_process:
        return pinned_child(argv, "jaxkin.studies.bench", args.cores, args.cpu)
    apply_pin()
    _common.enable_x64()
    sizes = tuple(args.sizes) if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)
    out = args.out or (Path("results") if args.quick else RECORDS)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    env = environment()
    log(f"jaxkin bench: N = {sizes}, {env['threads']['policy']}, {env['cpu']}")
    clock = _common.Stopwatch()
    report = run(sizes, args.quick, peers=args.peers, ops=args.ops, log=log)
    env["versions"].update(report["versions"])
    record = dict(
        record="bench_kinematics",
        command="jaxkin bench " + " ".join(a for a in argv if a != "--in-process"),
        quick=args.quick,
        sizes=list(sizes),
        environment=_common.finish_environment(env),
        rules=dict(RULES, threads=env["threads"]["policy"]),
        skipped=report["skipped"],
        rows=report["rows"],
        targets=targets(report["rows"]),
    )
    record["wall_s"] = clock.wall_s
    _common.write_json(out / "bench_kinematics.json", record)
    log(f"wrote {out / 'bench_kinematics.json'} ({record['wall_s']:.0f} s)")
    from jaxkin.studies import tables

    if not args.no_ik:
        from jaxkin.studies import bench_ik

        ik_record = bench_ik.record(args.quick, argv, log=log)
        _common.write_json(out / "bench_ik.json", ik_record)
        log(f"wrote {out / 'bench_ik.json'} ({ik_record['wall_s']:.0f} s)")
    for name in ("bench-fk", "bench-jacobian", "bench-manipulability", "bench-targets"):
        print(tables.render(name, {"bench_kinematics": record}) + "\n")
    if not args.no_ik:
        print(tables.render("bench-ik", {"bench_ik": ik_record}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
