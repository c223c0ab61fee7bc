"""``jaxkin bench``: FK, geometric Jacobian and Yoshikawa manipulability against peer libraries.

Every library computes the same UR5e (the same DH table, built here for each of them), on the
same random configurations, in the same process, one after the other:

* **jaxkin** — ``jax.jit(jk.fk)`` etc. with the robot as an argument, the way the README calls
  it. Compile time (``lower(...).compile()``) is reported apart; run time is the minimum over
  repeats of a warm call with ``block_until_ready``. The jitted function skips the eager input
  validation of :func:`jaxkin.kinematics.check_q` (``q`` is a tracer there), as any jitted use does.
* **NumPy** — vectorised DH written here: a batched ``4×4`` product per joint (``np.matmul``),
  Jacobian columns by batched cross products, ``|det J|`` by ``np.linalg.det``.
* **Pinocchio** — one call per configuration in a Python loop (``forwardKinematics`` +
  ``updateFramePlacement``; ``computeFrameJacobian``; that Jacobian + ``np.linalg.det``),
  float64 only, timed on a subsample and reported per item.
* **Robotics Toolbox** — ``ETS.eval`` on the whole batch (C++); ``jacob0`` and
  ``manipulability`` per configuration (subsample), float64 only.
* **pytorch_kinematics** — a serial chain built from a URDF generated from the DH table;
  batched ``forward_kinematics`` / ``jacobian`` on the CPU (large Jacobian batches subsampled).
* **jaik** — its generated closed-form FK under ``jax.jit(jax.vmap(...))``, if installed (FK only;
  it ships generated code for the UR10e and UR3 only, so the UR10e's is timed — the same
  structure, other link lengths).

Each peer's result is checked against jaxkin's on the first configurations (``max_abs_diff``).
If :mod:`jaxkin.studies.bench_ik` exists, its rows (``run(quick) -> list[dict]``) are appended.
Output: a Markdown table on stdout and ``results/bench_kinematics.json``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import platform
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

OPS = ("fk", "jacobian", "manipulability")
DTYPES = ("float32", "float64")
FULL_SIZES = (301, 10_000, 1_000_000)
QUICK_SIZES = (301, 2_000)
TARGETS_NS = {  # issue 2's targets at N = 1 000 000 (per configuration)
    ("fk", "float32"): 50.0,
    ("fk", "float64"): 100.0,
    ("jacobian", "float64"): 150.0,
    ("manipulability", "float32"): 100.0,
    ("manipulability", "float64"): 100.0,
}
TARGET_N301_FK_US = 50.0
PEERS = ("numpy", "pinocchio", "rtb", "pytorch_kinematics", "jaik")


# ---------------------------------------------------------------------------------------
# timing
# ---------------------------------------------------------------------------------------


def _min_time(fn: Callable[[], object], repeats: int, budget_s: float = 10.0) -> float:
    """Minimum wall time of ``fn()`` over ``repeats`` calls (after one warm-up), seconds."""
    return _min_times(fn, repeats, budget_s)[0]


def _min_times(fn: Callable[[], object], repeats: int, budget_s: float = 10.0):
    """``(min wall, min process CPU)`` seconds of ``fn()`` over ``repeats`` calls after a warm-up.

    The process CPU time counts every thread of the process (XLA may split a loop over two);
    on a shared machine it shows how much of the wall time was waiting for a core.
    """
    fn()
    best_wall = best_cpu = float("inf")
    start = time.perf_counter()
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        best_wall = min(best_wall, time.perf_counter() - t)
        best_cpu = min(best_cpu, time.process_time() - c)
        if time.perf_counter() - start > budget_s:
            break
    return best_wall, best_cpu


def _repeats(n: int) -> int:
    # many repeats: on a shared machine the minimum needs a call that ran undisturbed
    return 2_000 if n <= 1_000 else 100 if n <= 20_000 else 10


# ---------------------------------------------------------------------------------------
# the DH table as plain numbers
# ---------------------------------------------------------------------------------------


def _dh(robot) -> dict[str, np.ndarray]:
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
    """Vectorised NumPy DH: frames 0..6 and the tool, each ``(N, 4, 4)``."""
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
    return numpy_frames(dh, q)[-1]


def numpy_jacobian(dh, q):
    frames = numpy_frames(dh, q)
    p = frames[-1][:, :3, 3]
    z = np.stack([f[:, :3, 2] for f in frames[:6]], axis=-1)  # (N, 3, 6)
    o = np.stack([f[:, :3, 3] for f in frames[:6]], axis=-1)
    v = np.cross(z, p[:, :, None] - o, axis=1)
    return np.concatenate([v, z], axis=1)


def numpy_manipulability(dh, q):
    return np.abs(np.linalg.det(numpy_jacobian(dh, q)))


# ---------------------------------------------------------------------------------------
# peers (each returns {op: callable(q_np) -> result} or raises ImportError)
# ---------------------------------------------------------------------------------------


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
    tool_id = model.addFrame(frame)
    return model, tool_id


def pinocchio_ops(dh):
    import pinocchio as pin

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

    return {"fk": fk, "jacobian": jac, "manipulability": manip}, pin.__version__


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


def rtb_ops(dh):
    import roboticstoolbox as rtb

    ets = _rtb_ets(dh)
    tool = dh["T_flange_tool"]
    if np.any(dh["theta_offset"] != 0):
        raise ImportError("the RTB adapter assumes zero joint offsets")

    def fk(q):
        return ets.eval(q, tool=tool)

    def jac(q):
        return np.stack([ets.jacob0(x, tool=tool) for x in q])

    def manip(q):
        return np.asarray(ets.manipulability(q, method="yoshikawa"))

    return {"fk": fk, "jacobian": jac, "manipulability": manip}, rtb.__version__


def dh_urdf(dh) -> str:
    """A URDF of the DH chain: joint i sits at the previous link's ``Tz(d)·Tx(a)·Rx(α)``."""
    links = ['<link name="base"/>'] + [f'<link name="link{i + 1}"/>' for i in range(6)]
    joints, parent = [], "base"
    xyz, rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i in range(6):
        joints.append(
            f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i + 1}"/><origin xyz="{_num(*xyz)}" rpy="{_num(*rpy)}"/>'
            '<axis xyz="0 0 1"/>'
            '<limit lower="-6.3" upper="6.3" effort="1" velocity="1"/></joint>'
        )
        parent = f"link{i + 1}"
        xyz, rpy = (dh["a"][i], 0.0, dh["d"][i]), (dh["alpha"][i], 0.0, 0.0)
    T = np.eye(4)
    T[:3, :3] = _rx(rpy[0])
    T[:3, 3] = xyz
    T = T @ dh["T_flange_tool"]
    r, p, y = _rpy(T[:3, :3])
    links.append('<link name="tool"/>')
    joints.append(
        f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
        f'<origin xyz="{_num(*T[:3, 3])}" rpy="{_num(r, p, y)}"/></joint>'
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


def pytorch_kinematics_ops(dh, dtype: str):
    import pytorch_kinematics as pk
    import torch

    tdtype = getattr(torch, dtype)
    chain = pk.build_serial_chain_from_urdf(dh_urdf(dh).encode(), "tool").to(dtype=tdtype)
    if np.any(dh["theta_offset"] != 0):
        raise ImportError("the pytorch_kinematics adapter assumes zero joint offsets")

    def tensor(q):
        return torch.as_tensor(q, dtype=tdtype)

    def fk(q):
        with torch.no_grad():
            return chain.forward_kinematics(tensor(q)).get_matrix().numpy()

    def jac(q):
        with torch.no_grad():
            return chain.jacobian(tensor(q)).numpy()

    def manip(q):
        with torch.no_grad():
            return torch.linalg.det(chain.jacobian(tensor(q))).abs().numpy()

    version = getattr(pk, "__version__", None) or _dist_version("pytorch-kinematics")
    ops = {"fk": fk, "jacobian": jac, "manipulability": manip}
    return ops, f"{version}, torch {torch.__version__}"


def jaik_ops(dtype: str):
    import jaik
    import jax
    import jax.numpy as jnp

    # jaik generates a robot's closed form with SymPy on first use (minutes); it ships the
    # UR10e's, so that one is timed unless a UR5e module was generated before
    name = "UR5e" if importlib.util.find_spec("jaik._jax._generated.ur5e") else "UR10e"
    fk1, _, _ = jaik.make_robot(name, format="T")
    f = jax.jit(jax.vmap(fk1))

    def fk(q):
        return f(q).block_until_ready()

    ops = {"fk": fk, "to_device": lambda q: jnp.asarray(q, dtype), "robot": name}
    return ops, f"{_dist_version('jaik')} ({name})"


def _dist_version(name: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "unknown"


# ---------------------------------------------------------------------------------------
# jaxkin
# ---------------------------------------------------------------------------------------


def jaxkin_ops():
    import jaxkin as jk

    return {
        "fk": jk.fk,
        "jacobian": jk.jacobian,
        "manipulability": lambda robot, q: jk.manipulability(robot, q, measure="yoshikawa"),
    }


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------


def _max_abs_diff(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.max(np.abs(a - b)))


def _peer_limits(peer: str, op: str, quick: bool) -> int:
    """Largest number of configurations a peer is timed on (per-item time is reported)."""
    if peer == "pinocchio":
        return 200 if quick else 2_000
    if peer == "rtb":
        return 2_000_000 if op == "fk" else (100 if quick else 500)
    if peer == "pytorch_kinematics":  # its per-item time grows with the batch; keep runs short
        return 10_000
    return 10**9


def run(sizes, quick: bool, peers=PEERS, log=print) -> dict:
    """Time every (op, N, dtype) for jaxkin and the peers; returns the JSON-ready report.

    PyTorch runs on one thread here (restored afterwards): with its default two OpenMP
    threads on this two-core machine shared with other work, its batched calls were 10–100×
    slower and erratic (spinning threads waiting for a core).
    """
    torch_threads = None
    if "pytorch_kinematics" in peers:
        try:
            import torch

            torch_threads = torch.get_num_threads()
            torch.set_num_threads(1)
        except ImportError:
            pass
    try:
        report = _run(sizes, quick, peers, log)
    finally:
        if torch_threads is not None:
            torch.set_num_threads(torch_threads)
    report["torch_threads"] = 1 if torch_threads is not None else None
    return report


def _run(sizes, quick: bool, peers, log) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import jaxkin as jk

    rng = np.random.default_rng(0)
    q_all = rng.uniform(-np.pi, np.pi, (max(sizes), 6))
    robot64 = jk.ur5e()
    dh = _dh(robot64)
    ours = jaxkin_ops()
    versions = {"jax": jax.__version__, "numpy": np.__version__}
    peer_ops: dict[tuple[str, str], dict] = {}
    skipped: dict[str, str] = {}
    for peer in peers:
        for dtype in DTYPES:
            try:
                if peer == "numpy":
                    ops = {
                        "fk": lambda q: numpy_fk(dh, q),
                        "jacobian": lambda q: numpy_jacobian(dh, q),
                        "manipulability": lambda q: numpy_manipulability(dh, q),
                    }
                elif peer == "pinocchio":
                    if dtype != "float64":
                        continue
                    ops, versions["pinocchio"] = pinocchio_ops(dh)
                elif peer == "rtb":
                    if dtype != "float64":
                        continue
                    ops, versions["roboticstoolbox"] = rtb_ops(dh)
                elif peer == "pytorch_kinematics":
                    ops, versions["pytorch_kinematics"] = pytorch_kinematics_ops(dh, dtype)
                elif peer == "jaik":
                    ops, versions["jaik"] = jaik_ops(dtype)
                else:
                    raise ValueError(f"unknown peer {peer!r}")
                peer_ops[(peer, dtype)] = ops
            except Exception as exc:  # a peer that does not install or import is skipped
                skipped[peer] = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
    for peer, why in skipped.items():
        log(f"  skipping {peer}: {why}")

    rows = []
    for op in OPS:
        for n in sizes:
            for dtype in DTYPES:
                q_np = q_all[:n].astype(dtype)
                robot = robot64.astype(dtype)
                q = jnp.asarray(q_np)
                f = jax.jit(ours[op])
                t0 = time.perf_counter()
                ref = f(robot, q).block_until_ready()  # trace, compile, run
                first_s = time.perf_counter() - t0
                run_s, cpu_s = _min_times(
                    lambda f=f, q=q, r=robot: f(r, q).block_until_ready(), _repeats(n), 20.0
                )
                compile_s = max(first_s - run_s, 0.0)
                row = {
                    "op": op,
                    "n": n,
                    "dtype": dtype,
                    "jaxkin_ns": run_s / n * 1e9,
                    "jaxkin_cpu_ns": cpu_s / n * 1e9,
                    "jaxkin_call_us": run_s * 1e6,
                    "jaxkin_compile_s": compile_s,
                    "peers": {},
                }
                check = slice(0, min(n, 50))
                for (peer, pdtype), ops in peer_ops.items():
                    if op not in ops or (pdtype != dtype and (peer, dtype) in peer_ops):
                        continue
                    if pdtype != dtype:
                        continue
                    m = min(n, _peer_limits(peer, op, quick))
                    qp = q_np[:m]
                    if "to_device" in ops:
                        qp = ops["to_device"](qp)
                    try:
                        fn = ops[op]
                        out = fn(qp)
                        t = _min_time(lambda fn=fn, qp=qp: fn(qp), _repeats(m))
                    except Exception:
                        row["peers"][peer] = {"error": traceback.format_exc().splitlines()[-1]}
                        continue
                    entry = {"ns": t / m * 1e9, "timed_n": m, "dtype": pdtype}
                    if peer != "jaik":  # jaik uses its own frame conventions: no value check
                        entry["max_abs_diff"] = _max_abs_diff(
                            np.asarray(out)[check], np.asarray(ref)[check]
                        )
                    row["peers"][peer] = entry
                rows.append(row)
                log(_row_line(row))
    # the float64-only peers, shown beside the float32 rows too
    for row in rows:
        if row["dtype"] != "float32":
            continue
        twin = next(
            r
            for r in rows
            if r["op"] == row["op"] and r["n"] == row["n"] and r["dtype"] == "float64"
        )
        for peer, entry in twin["peers"].items():
            row["peers"].setdefault(peer, entry)
    return {"rows": rows, "versions": versions, "skipped": skipped}


def _row_line(row) -> str:
    peers = ", ".join(
        f"{p} {e['ns']:.0f} ns" if "ns" in e else f"{p} error" for p, e in row["peers"].items()
    )
    return (
        f"  {row['op']:<15} N={row['n']:<8} {row['dtype']}: "
        f"jaxkin {row['jaxkin_ns']:.1f} ns/config "
        f"(compile {row['jaxkin_compile_s']:.2f} s) | {peers}"
    )


def _fmt_ns(ns: float) -> str:
    return f"{ns:,.0f}" if ns >= 100 else f"{ns:.1f}"


def markdown_table(report: dict) -> str:
    """The results as a Markdown table: per-item times [ns] and each peer's ratio to jaxkin.

    ``(CPU)`` is jaxkin's process CPU time per item (all threads): far below the wall time
    when the run waited for a core on a shared machine.
    """
    peers = [p for p in PEERS if any(p in r["peers"] for r in report["rows"])]
    names = {
        "numpy": "NumPy (vectorised)",
        "pinocchio": "Pinocchio (loop)",
        "rtb": "RTB",
        "pytorch_kinematics": "pytorch_kinematics",
        "jaik": "jaik",
    }
    head = ["op", "N", "dtype", "jaxkin [ns/config]", "(CPU)", "compile [s]"]
    head += [names[p] for p in peers]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in report["rows"]:
        cells = [
            r["op"],
            f"{r['n']:,}",
            r["dtype"].replace("float", "f"),
            _fmt_ns(r["jaxkin_ns"]),
            _fmt_ns(r["jaxkin_cpu_ns"]) if "jaxkin_cpu_ns" in r else "—",
            f"{r['jaxkin_compile_s']:.2f}",
        ]
        for p in peers:
            e = r["peers"].get(p)
            if e is None:
                cells.append("—")
            elif "ns" not in e:
                cells.append("error")
            else:
                tag = "" if e["dtype"] == r["dtype"] else " (f64)"
                cells.append(f"{_fmt_ns(e['ns'])} (×{e['ns'] / r['jaxkin_ns']:.1f}){tag}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ik_table(rows: list[dict]) -> str:
    """Rows appended by ``jaxkin.studies.bench_ik``: whatever keys they carry, as a table."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        cells = [_cell(r.get(k, "")) for k in keys]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(v) -> str:
    if v is None or (isinstance(v, float) and v != v):
        return "—"
    if isinstance(v, float):
        return f"{v:.3g}"
    text = str(v).replace("|", "/")
    return text if len(text) <= 90 else text[:87] + "..."


def targets(report: dict) -> list[dict]:
    """Which of issue 2's targets the run meets."""
    out = []
    for (op, dtype), limit in TARGETS_NS.items():
        r = next(
            (x for x in report["rows"] if (x["op"], x["n"], x["dtype"]) == (op, 1_000_000, dtype)),
            None,
        )
        if r is not None:
            got = r["jaxkin_ns"]
            out.append(dict(target=f"{op} {dtype} N=1e6 ≤ {limit:g} ns", got=got, met=got <= limit))
    for dtype in DTYPES:
        r = next(
            (x for x in report["rows"] if (x["op"], x["n"], x["dtype"]) == ("fk", 301, dtype)),
            None,
        )
        if r is not None:
            got = r["jaxkin_call_us"]
            out.append(
                dict(
                    target=f"fk {dtype} N=301 one call ≤ {TARGET_N301_FK_US:g} µs",
                    got=got,
                    met=got <= TARGET_N301_FK_US,
                )
            )
    return out


def _machine() -> dict:
    info = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
    }
    try:
        with open("/proc/cpuinfo") as fh:
            info["cpu"] = next(ln.split(":", 1)[1].strip() for ln in fh if "model name" in ln)
    except (OSError, StopIteration):
        info["cpu"] = platform.processor()
    try:
        info["load_average_start"] = list(os.getloadavg())
    except OSError:
        pass
    return info


def _ik_rows(quick: bool, log) -> list[dict] | None:
    try:
        module = importlib.import_module("jaxkin.studies.bench_ik")
    except ModuleNotFoundError as exc:
        if exc.name != "jaxkin.studies.bench_ik":
            log(f"  bench_ik not importable: {exc}")
        return None
    except Exception as exc:
        log(f"  bench_ik not importable: {type(exc).__name__}: {exc}")
        return None
    try:
        rows = module.run(quick=quick)
        return [dict(r) for r in rows]
    except Exception as exc:  # the IK benchmark must not take this one down
        log(f"  bench_ik failed: {type(exc).__name__}: {exc}")
        return [{"error": f"{type(exc).__name__}: {exc}"}]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the Markdown table; write the JSON report. Returns 0."""
    parser = argparse.ArgumentParser(prog="jaxkin bench", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"small N only {QUICK_SIZES}")
    parser.add_argument(
        "--sizes", type=int, nargs="+", help=f"numbers of configurations (default {FULL_SIZES})"
    )
    parser.add_argument(
        "--peers", nargs="*", default=list(PEERS), help=f"peers to run (default: {' '.join(PEERS)})"
    )
    parser.add_argument("--no-ik", action="store_true", help="skip jaxkin.studies.bench_ik")
    parser.add_argument(
        "--out", type=Path, default=Path("results/bench_kinematics.json"), help="JSON report"
    )
    args = parser.parse_args(argv)
    sizes = tuple(args.sizes) if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    machine = _machine()
    log(f"jaxkin bench: N = {sizes}, peers = {args.peers}, {machine.get('cpu')}")
    t0 = time.perf_counter()
    report = run(sizes, args.quick, peers=args.peers, log=log)
    ik = None if args.no_ik else _ik_rows(args.quick, log)
    try:
        machine["load_average_end"] = list(os.getloadavg())
    except OSError:
        pass
    report.update(
        machine=machine,
        quick=args.quick,
        sizes=list(sizes),
        wall_s=time.perf_counter() - t0,
        timing=(
            "per configuration: min over repeats of a warm call, block_until_ready; jaxkin = "
            "jax.jit(f)(robot, q), compile time apart; Pinocchio and per-call RTB on a subsample"
        ),
        targets=targets(report),
    )
    if ik is not None:
        report["ik_rows"] = ik
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2, default=float) + "\n")
    print(markdown_table(report))
    if report["targets"]:
        print()
        for t in report["targets"]:
            print(f"- {t['target']}: {t['got']:.1f} — {'met' if t['met'] else 'NOT met'}")
    if ik:
        print("\nInverse kinematics (jaxkin.studies.bench_ik):\n")
        print(ik_table(ik))
    log(f"wrote {args.out} ({report['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
