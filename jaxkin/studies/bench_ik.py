"""Inverse-kinematics benchmark: jaxkin against its peers on the painting path and random targets.

Every solver gets the same UR5e (the same DH table, built here for each library) and the same
targets, in one process, one after the other:

* **painting path** — the 301 full-pose targets of DESIGN.md's defaults (door plane y = 0.40 m,
  stand-off 0.10 m, tool = flange, tool z-axis +y, 0.40 m triangle, door moving at 0.10 m/s),
  built here as world poses;
* **random targets** — FK of random in-limit configurations (fixed seed).

Rows: jaxkin's closed form, ``ik`` (closed-form seed + LM polish), ``ik_path`` (pose and axis
mode), LM warm-started from the previous via-point, LM from one constant seed, float32, and
random targets with closed-form seeds and with 8 random seeds; the Robotics Toolbox's C++
``ik_LM`` warm-started from the previous pose (default tolerance and 1e-12); ur-analytic-ik's
``inverse_kinematics_closest`` in a loop; pytorch_kinematics' batched ``PseudoInverseIK``; jaik's
closed form under ``jit(vmap)``; and a naive batched JAX damped least squares (30 fixed
iterations, one seed) as a baseline.

Timing: run time is the minimum over repeats of a warm call (``block_until_ready``); for jaxkin
compile time (first call minus warm run) is reported apart. The machine is shared, so minimums
are the meaningful figure. ``run(quick)`` returns the rows (used by ``jaxkin bench``); ``main``
prints a Markdown table and writes ``results/bench_ik.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
import traceback
from pathlib import Path

import numpy as np

TARGETS = {
    "path_ms": 1.0,  # 301-pose path after compilation
    "analytic_ms": 0.3,  # closed form, 301 poses
    "random_ms": 50.0,  # 10 000 random targets with seeds
    "compile_s": 2.0,
}

_R_DOOR = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # tool z = +y (at the door), x = +x


def painting_targets(dtype=np.float64) -> np.ndarray:
    """The default painting path as 301 world tool poses (tool = flange), ``(301, 4, 4)``."""
    side, h = 0.40, 0.40 * math.sqrt(3) / 2
    verts = np.array([[0.0, -0.10 + h], [0.20, -0.10], [-0.20, -0.10], [0.0, -0.10 + h]])
    t = np.arange(301) * 0.01
    s = 3 * side * np.arange(301) / 300
    seg = np.minimum((s / side).astype(int), 2)
    u = (s / side - seg)[:, None]
    xz = verts[seg] * (1 - u) + verts[seg + 1] * u
    T = np.tile(np.eye(4), (301, 1, 1))
    T[:, :3, :3] = _R_DOOR
    T[:, 0, 3] = -0.15 + 0.10 * t + xz[:, 0]
    T[:, 1, 3] = 0.30
    T[:, 2, 3] = xz[:, 1]
    return T.astype(dtype)


def _errors(T_fk: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos = np.linalg.norm(T_fk[..., :3, 3] - T[..., :3, 3], axis=-1)
    R = T_fk[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    rot = np.arctan2(np.linalg.norm(w, axis=-1) / 2, c)
    return pos, rot


def _time(fn, repeats: int, budget_s: float = 15.0) -> float:
    """Minimum wall time [s] of ``fn()`` over ``repeats`` calls (``fn`` must block); stops
    early once ``budget_s`` has been spent (at least two calls)."""
    best, spent = math.inf, 0.0
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best, spent = min(best, dt), spent + dt
        if spent > budget_s and i >= 1:
            break
    return best


def _row(library, task, n, run_s, *, compile_s=None, q=None, T=None, fk=None, tol=1e-10, note=""):
    row = dict(
        library=library,
        task=task,
        n=int(n),
        run_ms=1e3 * run_s,
        compile_s=compile_s,
        converged_pct=None,
        max_pos_err_m=None,
        max_rot_err_rad=None,
        note=" ".join(str(note).replace("|", "/").split()),
    )
    if q is not None:
        q = np.asarray(q, np.float64)
        ok = np.all(np.isfinite(q), axis=-1)
        T_fk = fk(np.where(ok[..., None], q, 0.0))
        pos, rot = _errors(T_fk, np.asarray(T, np.float64))
        pos, rot = np.where(ok, pos, np.inf), np.where(ok, rot, np.inf)
        good = (pos <= tol) & (rot <= tol)
        row.update(
            converged_pct=100.0 * float(np.mean(good)),
            max_pos_err_m=float(np.max(np.where(good, pos, 0.0))),
            max_rot_err_rad=float(np.max(np.where(good, rot, 0.0))),
        )
        row["tol"] = tol
    return row


# ---------------------------------------------------------------------------------------
# jaxkin
# ---------------------------------------------------------------------------------------


def _jaxkin_rows(quick: bool) -> list[dict]:
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import ik as jik

    reps = 5 if quick else 20
    robot = jk.ur5e()
    T = jnp.asarray(painting_targets())
    fk64 = lambda q: np.asarray(jk.fk(robot, q))  # noqa: E731
    rows = []

    def bench(task, fn, n, *, q_of=lambda r: r.q, T_ref=T, tol=1e-10, note="", fk=fk64):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        first = time.perf_counter() - t0
        run_s = _time(lambda: jax.block_until_ready(fn()), reps)
        rows.append(
            _row(
                "jaxkin",
                task,
                n,
                run_s,
                compile_s=max(first - run_s, 0.0),
                q=q_of(out),
                T=T_ref,
                fk=fk,
                tol=tol,
                note=note,
            )
        )
        return out

    q_all_fn = lambda: jik.ik_analytic(robot, T)  # noqa: E731
    bench(
        "closed form, all 8 branches (path, 301 poses)",
        q_all_fn,
        301,
        q_of=lambda r: np.where(np.asarray(r[1])[..., None], np.asarray(r[0]), np.nan)[:, 0],
        note="converged = branch 0 valid; FK round-trip check included",
    )
    path = bench("ik_path, full pose (path)", lambda: jik.ik_path(robot, T, mode="pose"), 301)
    q_path = np.asarray(path.q)
    bench("ik, closed-form seed + LM polish (path)", lambda: jik.ik(robot, T), 301)
    q_prev = jnp.asarray(np.concatenate([q_path[:1], q_path[:-1]]))
    bench(
        "ik LM, warm start from the previous via-point (path)",
        lambda: jik.ik(robot, T, q_prev),
        301,
        note="seed k = solution k−1",
    )
    bench(
        "ik LM, one constant seed (path)",
        lambda: jik.ik(robot, T, jnp.asarray(q_path[150])),
        301,
        note="seed = solution at via-point 150",
    )
    bench(
        "ik_path, axis mode (path)",
        lambda: jik.ik_path(robot, T, mode="axis"),
        301,
        note="rot_err = tool-axis angle; FK check is full pose (spin = target's)",
    )
    r32 = robot.astype(jnp.float32)
    T32 = T.astype(jnp.float32)
    bench(
        "ik_path, full pose, float32 (path)",
        lambda: jik.ik_path(r32, T32, mode="pose"),
        301,
        tol=1e-5,
    )

    n = 2_000 if quick else 10_000
    rng = np.random.default_rng(0)
    q_true = rng.uniform(np.asarray(robot.q_min) / 2, np.asarray(robot.q_max) / 2, (n, 6))
    T_rand = jk.fk(robot, q_true)
    bench(
        f"ik, closed-form seed + LM ({n} random targets)",
        lambda: jik.ik(robot, T_rand),
        n,
        T_ref=T_rand,
    )
    seeds = jnp.asarray(rng.uniform(-math.pi, math.pi, (n, 8, 6)))
    bench(
        f"ik LM, 8 random seeds ({n} random targets)",
        lambda: jik.ik(robot, T_rand, seeds),
        n,
        T_ref=T_rand,
        note="no closed form: LM alone",
    )

    # a naive batched damped least squares, 30 fixed iterations, one seed (baseline)
    @jax.jit
    def dls(T_t, q0):
        def body(_, q):
            T_c, J = jk.fk_and_jacobian(robot, q)
            e = jnp.concatenate(
                [
                    T_t[:, :3, 3] - T_c[:, :3, 3],
                    jk.lie.so3_log(T_t[:, :3, :3] @ jnp.swapaxes(T_c[:, :3, :3], -1, -2)),
                ],
                -1,
            )
            JJt = J @ jnp.swapaxes(J, -1, -2) + 1e-4 * jnp.eye(6)
            return q + jnp.einsum("nji,nj->ni", J, jnp.linalg.solve(JJt, e[..., None])[..., 0])

        return jax.lax.fori_loop(0, 30, body, jnp.broadcast_to(q0, (T_t.shape[0], 6)))

    bench(
        "naive JAX DLS, 30 fixed iterations, one seed (path)",
        lambda: dls(T, jnp.asarray(q_path[150])),
        301,
        q_of=lambda q: q,
        note="baseline",
    )
    return rows


# ---------------------------------------------------------------------------------------
# peers
# ---------------------------------------------------------------------------------------

_UR5E_DH = dict(
    d=(0.1625, 0, 0, 0.1333, 0.0997, 0.0996),
    a=(0, -0.425, -0.3922, 0, 0, 0),
    alpha=(math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0),
)


def _np_fk(q: np.ndarray) -> np.ndarray:
    """Independent NumPy DH forward kinematics for the error columns."""
    q = np.asarray(q, np.float64)
    T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
    for i in range(6):
        c, s = np.cos(q[..., i]), np.sin(q[..., i])
        ca, sa = math.cos(_UR5E_DH["alpha"][i]), math.sin(_UR5E_DH["alpha"][i])
        A = np.zeros(q.shape[:-1] + (4, 4))
        A[..., 0, :] = np.stack([c, -s * ca, s * sa, _UR5E_DH["a"][i] * c], -1)
        A[..., 1, :] = np.stack([s, c * ca, -c * sa, _UR5E_DH["a"][i] * s], -1)
        A[..., 2, 1], A[..., 2, 2], A[..., 2, 3], A[..., 3, 3] = sa, ca, _UR5E_DH["d"][i], 1.0
        T = T @ A
    return T


def _rtb_rows(T: np.ndarray, q_start: np.ndarray, quick: bool) -> list[dict]:
    import roboticstoolbox as rtb

    qlim = [[-2 * math.pi, 2 * math.pi]] * 6
    qlim[2] = [-math.pi, math.pi]
    links = [
        rtb.RevoluteDH(
            d=_UR5E_DH["d"][i], a=_UR5E_DH["a"][i], alpha=_UR5E_DH["alpha"][i], qlim=qlim[i]
        )
        for i in range(6)
    ]
    robot = rtb.DHRobot(links, name="UR5e")
    ets = robot.ets()
    rows = []
    for tol, label in [(1e-6, "default tol 1e-6"), (1e-12, "tol 1e-12")]:

        def solve(tol=tol):
            q = np.empty((len(T), 6))
            prev = np.array(q_start, dtype=np.float64)  # RTB's binding rejects read-only arrays
            for k, Tk in enumerate(T):
                sol = ets.ik_LM(Tk, q0=prev, tol=tol, joint_limits=1)  # an int for its binding
                q[k] = sol[0]
                prev = q[k]
            return q

        q = solve()
        run_s = _time(solve, 2 if quick else 5)
        rows.append(
            _row(
                "Robotics Toolbox",
                f"ik_LM (C++), warm start, {label} (path)",
                len(T),
                run_s,
                q=q,
                T=T,
                fk=_np_fk,
                tol=1e-4 if tol > 1e-9 else 1e-10,
                note="converged at 1e-4 m/rad" if tol > 1e-9 else "",
            )
        )
    return rows


def _ur_analytic_rows(T: np.ndarray, q_start: np.ndarray, quick: bool) -> list[dict]:
    import ur_analytic_ik

    Tc = [np.ascontiguousarray(t) for t in T]

    def solve():
        q = np.full((len(T), 6), np.nan)
        prev = q_start
        for k, Tk in enumerate(Tc):
            sols = ur_analytic_ik.ur5e.inverse_kinematics_closest(Tk, *prev)
            if sols:
                q[k] = sols[0]
                prev = q[k]
        return q

    q = solve()
    run_s = _time(solve, 5 if quick else 20)
    return [
        _row(
            "ur-analytic-ik",
            "closest closed-form solution, loop (path)",
            len(T),
            run_s,
            q=q,
            T=T,
            fk=_np_fk,
        )
    ]


def _urdf_from_dh() -> str:
    parts = ['<robot name="ur5e"><link name="base"/>']
    parent = "base"
    for i in range(6):
        d, a, al = _UR5E_DH["d"][i], _UR5E_DH["a"][i], _UR5E_DH["alpha"][i]
        parts.append(f'<link name="l{i}r"/><link name="l{i}"/>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}r"/>'
            f'<origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>'
            f'<limit lower="-6.2832" upper="6.2832" effort="1" velocity="1"/></joint>'
        )
        parts.append(
            f'<joint name="f{i}" type="fixed"><parent link="l{i}r"/><child link="l{i}"/>'
            f'<origin xyz="{a} 0 {d}" rpy="{al} 0 0"/></joint>'
        )
        parent = f"l{i}"
    parts.append("</robot>")
    return "".join(parts)


def _pk_rows(T: np.ndarray, q_seed: np.ndarray, quick: bool) -> list[dict]:
    import pytorch_kinematics as pk
    import torch

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    chain = pk.build_serial_chain_from_urdf(_urdf_from_dh(), "l5").to(dtype=torch.float64)
    rng = np.random.default_rng(1)
    retry = np.concatenate([q_seed[None], rng.uniform(-math.pi, math.pi, (7, 6))])
    lim = torch.tensor([[-2 * math.pi, 2 * math.pi]] * 6, dtype=torch.float64)
    solver = pk.PseudoInverseIK(
        chain,
        max_iterations=30,
        retry_configs=torch.tensor(retry),
        joint_limits=lim,
        early_stopping_any_converged=True,
        pos_tolerance=1e-4,
        rot_tolerance=1e-4,
    )
    target = pk.Transform3d(matrix=torch.tensor(T, dtype=torch.float64))

    def solve():
        sol = solver.solve(target)
        err = sol.err_pos + sol.err_rot
        k = torch.argmin(err, dim=1)
        return sol.solutions[torch.arange(len(T)), k].numpy()

    q = solve()
    run_s = _time(solve, 2 if quick else 5)
    return [
        _row(
            "pytorch_kinematics",
            "PseudoInverseIK, batched, 8 retries (path)",
            len(T),
            run_s,
            q=q,
            T=T,
            fk=_np_fk,
            tol=1e-4,
            note="converged at 1e-4 m/rad",
        )
    ]


def _jaik_rows(T: np.ndarray, quick: bool) -> list[dict]:
    import jaik
    import jax
    import jax.numpy as jnp

    fk, ik_full, _ = jaik.make_robot("UR5e")
    solve = jax.jit(jax.vmap(ik_full))
    R, p = jnp.asarray(T[:, :3, :3]), jnp.asarray(T[:, :3, 3])
    t0 = time.perf_counter()
    Q, valid = jax.block_until_ready(solve(R, p))
    first = time.perf_counter() - t0
    run_s = _time(lambda: jax.block_until_ready(solve(R, p)), 5 if quick else 20)
    Q = np.asarray(Q)  # (N, 6, 8)
    q = np.where(np.asarray(valid)[:, None, :], Q, np.nan)[..., 0]
    return [
        _row(
            "jaik",
            "closed form, all 8 branches, jit(vmap) (path)",
            len(T),
            run_s,
            compile_s=max(first - run_s, 0.0),
            q=q,
            T=T,
            fk=_np_fk,
            note="converged = branch 0 valid",
        )
    ]


def run(quick: bool = False) -> list[dict]:
    """All benchmark rows (dicts: library, task, n, run_ms, compile_s, converged_pct,
    max_pos_err_m, max_rot_err_rad, note). Peers that are not installed are skipped with a
    row saying so."""
    import jax

    jax.config.update("jax_enable_x64", True)
    rows = _jaxkin_rows(quick)
    T = painting_targets()
    from jaxkin import ik as jik
    from jaxkin.robot import ur5e

    q_path = np.asarray(jik.ik_path(ur5e(), T, mode="pose").q)
    peers = [
        ("Robotics Toolbox", lambda: _rtb_rows(T, q_path[0], quick)),
        ("ur-analytic-ik", lambda: _ur_analytic_rows(T, q_path[0], quick)),
        ("pytorch_kinematics", lambda: _pk_rows(T, q_path[150], quick)),
        ("jaik", lambda: _jaik_rows(T, quick)),
    ]
    for name, fn in peers:
        try:
            rows.extend(fn())
        except Exception as exc:  # a peer that is missing or fails must not sink the benchmark
            rows.append(
                _row(name, "skipped", 0, math.nan, note=f"{type(exc).__name__}: {exc}"[:160])
            )
            traceback.print_exc()
    return rows


def _fmt(x, spec):
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def table(rows: list[dict]) -> str:
    """Markdown table of the rows."""
    lines = [
        "| library | task | N | run [ms] | compile [s] | converged [%] | max pos err [m] "
        "| max rot err [rad] | note |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['library']} | {r['task']} | {r['n']} | {_fmt(r['run_ms'], '.3f')} | "
            f"{_fmt(r['compile_s'], '.2f')} | {_fmt(r['converged_pct'], '.2f')} | "
            f"{_fmt(r['max_pos_err_m'], '.1e')} | {_fmt(r['max_rot_err_rad'], '.1e')} | "
            f"{r['note']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python experiments/bench_ik.py [--quick] [--out results/bench_ik.json]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, 2 000 random targets")
    parser.add_argument("--out", default="results/bench_ik.json")
    args = parser.parse_args(argv)
    rows = run(args.quick)
    print(table(rows))
    import jax

    meta = dict(
        date=time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        python=platform.python_version(),
        jax=jax.__version__,
        device=str(jax.devices()[0]),
        cpu_count=os.cpu_count(),
        load_average=os.getloadavg() if hasattr(os, "getloadavg") else None,
        quick=args.quick,
        targets=TARGETS,
        timing="minimum over repeats of warm calls; jaxkin/jaik compile = first call − warm run",
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(dict(meta=meta, rows=rows), indent=2, default=float))
    print(f"\nwrote {out}")
    return 0
