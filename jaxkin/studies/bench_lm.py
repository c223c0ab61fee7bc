"""``python -m jaxkin.studies.bench_lm``: Levenberg–Marquardt alone, from random seeds, any arm.

No closed form to lean on: for each of the UR5e, the Franka Panda and the xArm7,

* targets: ``N`` reachable poses, the NumPy FK (:func:`chain_fk_np`) of configurations uniform
  in the joint limits, and ``N_FAR`` unreachable ones (random rotations 2.5× the arm's reach
  away from the base), fixed NumPy seed;
* seeds: one uniform in-limit seed per target (the same array for every library), then fresh
  uniform seeds from the same box for the targets that have not converged, up to ``RESTARTS``
  per target — jaxkin inside one call (``jk.ik(..., restarts=K, key=...)``), each peer in
  rounds over its failing targets (seeds from a fixed NumPy generator);
* criterion, the same for every library: a returned solution counts where the independent
  NumPy FK of it is within ``THRESHOLD`` m and rad of the target (full pose); what a library
  says about convergence is not used, except that jaxkin's ``converged`` flag is counted too
  and must never be set where the criterion fails (unreachable targets above all); the share
  within ``LOOSE`` is reported beside it (a peer keeps its best attempt per target);
* libraries: jaxkin (float64, ``jax.jit`` of the whole solve), optik-py (Rust SE(3) LM, one
  thread, one call per target and seed) and pytorch_kinematics (``PseudoInverseIK``, float64,
  batched over the targets), the peers on the same URDF file as jaxkin's arm (the UR5e's is
  ``jk.write_urdf(jk.ur5e())``), run on the first ``PEER_N`` reachable and ``PEER_FAR``
  unreachable targets of the same batch; each peer's own FK of the URDF is compared with the
  NumPy FK first (``model_fk_max_abs_diff``); a peer's numbers are its own, whatever share it
  reaches;
* one CPU core for every library (the thread budget of :mod:`jaxkin.studies.bench`);
* time per target: one call over the whole batch divided by the batch (jaxkin: the fastest of
  the warm calls after the first, its compile time apart; the peers: their one timed run).

The record is ``benchmarks/bench_lm.json``; ``python -m jaxkin.studies.tables`` renders its
table into ``docs/benchmarks.md``.

One module on purpose (just over 500 lines): the like-for-like rules above and every
library's adapter they constrain (targets, seeds, restarts, criterion) are reviewed together.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from jaxkin.studies import _common, bench, bench_chain

ARMS = ("ur5e", "panda", "xarm7")
ARM_NAMES = {"ur5e": "UR5e", "panda": "Franka Panda", "xarm7": "xArm7"}
PEERS = ("optik", "pytorch_kinematics")
PEER_DISTRIBUTIONS = {"optik": "optik-py", "pytorch_kinematics": "pytorch-kinematics"}
FULL_N, FULL_FAR = 10_000, 1_000
QUICK_N, QUICK_FAR = 500, 100
RESTARTS = 50
THRESHOLD = 1e-9  # m and rad, by the NumPy FK
# jaxkin's IKConfig fields: a larger first damping and an early switch to SQP from random seeds;
# step_tol (redundant arms: how stationary the solution must be on its self-motion towards q_ref)
# loosened, since any solution counts here — the pose tolerances stay at 1e-10
CONFIG = dict(max_iters=100, lambda_init=0.1, axis_switch=0.1, step_tol=1e-3)
OPTIK_CONFIG = dict(max_time=0.01, max_restarts=0, tol_f=1e-20)
PK_CONFIG = dict(max_iterations=50, lm_damping=0.1)
PEER_N = {"optik": 1_000, "pytorch_kinematics": 300}  # peers: the first targets of the batch
PEER_FAR = 50  # … and the first unreachable ones
FK_CHECK_N = 64  # configurations on which each peer's own FK is compared with the NumPy FK
LOOSE = 1e-6  # a second, looser level reported beside the criterion (m and rad)
TARGET_PCT, TARGET_US = 99.9, 50.0
RECORD = "bench_lm"


# ---------------------------------------------------------------------------------------
# targets, seeds and the criterion
# ---------------------------------------------------------------------------------------


def chain_fk_np(robot, q) -> np.ndarray:
    """Tool poses ``(..., 4, 4)`` of ``q (..., n)`` by NumPy products, the criterion's FK:
    ``T_links[0]·Π (M_i(q_i)·T_links[i])·T_flange_tool`` with ``M_i = Rz(q_i)`` (revolute) or
    ``Tz(q_i)`` (prismatic), from the robot's float64 arrays."""
    links = np.asarray(robot.T_links, np.float64)
    q = np.asarray(q, np.float64)
    T = np.broadcast_to(links[0], q.shape[:-1] + (4, 4)).copy()
    for i, kind in enumerate(robot.joint_types):
        M = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
        if kind == "revolute":
            c, s = np.cos(q[..., i]), np.sin(q[..., i])
            M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1] = c, -s, s, c
        else:
            M[..., 2, 3] = q[..., i]
        T = T @ M @ links[i + 1]
    return T @ np.asarray(robot.T_flange_tool, np.float64)


def pose_errors(T: np.ndarray, T_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] and rotation angle of ``R_targetᵀ·R`` [rad], each ``(N,)``."""
    pos = np.linalg.norm(T[..., :3, 3] - T_target[..., :3, 3], axis=-1)
    R = np.einsum("...ji,...jk->...ik", T_target[..., :3, :3], T[..., :3, :3])
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    rot = np.arctan2(np.linalg.norm(w, axis=-1) / 2.0, c)
    return pos, rot


def solved(robot, q, T, threshold: float = THRESHOLD) -> np.ndarray:
    """``(N,)`` bool: ``q (N, n)`` (NaN = no solution) within ``threshold`` m and rad of
    ``T (N, 4, 4)`` by :func:`chain_fk_np`, and inside the joint limits."""
    q = np.asarray(q, np.float64)
    present = np.all(np.isfinite(q), axis=-1)
    q0 = np.where(present[:, None], q, 0.0)
    pos, rot = pose_errors(chain_fk_np(robot, q0), T)
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    inside = np.all((q0 >= lo - 1e-12) & (q0 <= hi + 1e-12), axis=-1)
    return present & inside & (pos <= threshold) & (rot <= threshold)


def seed_box(robot) -> tuple[np.ndarray, np.ndarray]:
    """The box seeds and targets are drawn from (the one ``jk.ik``'s restarts draw from): the
    joint limits, revolute joints clipped to ±2π."""
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    rev = np.asarray([k == "revolute" for k in robot.joint_types])
    return np.where(rev, np.maximum(lo, -2 * math.pi), lo), np.where(
        rev, np.minimum(hi, 2 * math.pi), hi
    )


def targets(robot, n: int, n_far: int, seed: int = 0) -> dict[str, np.ndarray]:
    """``{"T", "q0", "T_far", "q0_far"}``: ``T (n, 4, 4)`` the NumPy FK of uniform in-limit
    configurations, ``q0 (n, n_joints)`` uniform seeds from the same box, ``T_far (n_far, 4, 4)``
    unreachable poses (random rotations at 2.5× the arm's reach — the sum of its link offsets
    — from the base) and their seeds."""
    rng = np.random.default_rng(seed)
    lo, hi = seed_box(robot)
    T = chain_fk_np(robot, rng.uniform(lo, hi, (n, len(lo))))
    q0 = rng.uniform(lo, hi, (n + n_far, len(lo)))
    links = np.asarray(robot.T_links, np.float64)
    reach = float(np.sum(np.linalg.norm(links[:, :3, 3], axis=-1)))
    reach += float(np.linalg.norm(np.asarray(robot.T_flange_tool)[:3, 3]))
    Q, R = np.linalg.qr(rng.normal(size=(n_far, 3, 3)))
    Q = Q * np.sign(np.diagonal(R, axis1=-2, axis2=-1))[:, None, :]
    Q[np.linalg.det(Q) < 0] *= -1.0
    d = rng.normal(size=(n_far, 3))
    T_far = np.tile(np.eye(4), (n_far, 1, 1))
    T_far[:, :3, :3] = Q
    T_far[:, :3, 3] = 2.5 * reach * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return dict(T=T, q0=q0[:n], T_far=T_far, q0_far=q0[n:])


def pose_error(robot, q, T) -> np.ndarray:
    """``(N,)`` the larger of the position [m] and rotation [rad] errors of ``q`` by
    :func:`chain_fk_np`; ``inf`` where ``q`` has a NaN."""
    q = np.asarray(q, np.float64)
    present = np.all(np.isfinite(q), axis=-1)
    pos, rot = pose_errors(chain_fk_np(robot, np.where(present[:, None], q, 0.0)), T)
    return np.where(present, np.maximum(pos, rot), np.inf)


def restart_rounds(robot, attempt, T, q0, restarts: int, seed: int = 1):
    """A peer's restarts: ``attempt(T_sub, q_seed) -> q (m, n)`` (NaN = none) on every target,
    then on the targets not :func:`solved` yet with fresh uniform seeds (NumPy generator
    ``seed``), up to ``restarts`` rounds; each target keeps its best attempt (the smallest
    :func:`pose_error`). Returns ``(q (N, n), solved (N,), attempts (N,))``."""
    rng = np.random.default_rng(seed)
    lo, hi = seed_box(robot)
    q = np.asarray(attempt(T, q0), np.float64)
    err = pose_error(robot, q, T)
    ok = solved(robot, q, T)
    tries = np.ones(len(T), np.int64)
    for _ in range(restarts):
        idx = np.flatnonzero(~ok)
        if not idx.size:
            break
        new = np.asarray(attempt(T[idx], rng.uniform(lo, hi, (idx.size, len(lo)))), np.float64)
        good = solved(robot, new, T[idx])
        better = good | (pose_error(robot, new, T[idx]) < err[idx])
        q[idx[better]] = new[better]
        err[idx[better]] = pose_error(robot, new[better], T[idx[better]])
        ok[idx[good]] = True
        tries[idx] += 1
    return q, ok, tries


# ---------------------------------------------------------------------------------------
# the libraries
# ---------------------------------------------------------------------------------------


def jaxkin_solver(robot):
    """``jax.jit`` of ``jk.ik(robot, T, q0, config=IKConfig(**CONFIG), restarts=K, key=key)``;
    returns ``solve(T, q0, key) -> IKResult`` (``K`` static)."""
    import functools

    import jax

    import jaxkin as jk

    config = jk.IKConfig(**CONFIG)

    @functools.partial(jax.jit, static_argnums=3)
    def solve(T, q0, key, restarts):
        return jk.ik(robot, T, q0, config=config, restarts=restarts, key=key)

    return solve


def optik_attempt(urdf: str, base: str, tip: str):
    """optik-py on the URDF, one thread: ``(attempt, fk)`` — ``attempt(T (m, 4, 4), q0 (m, n))
    -> q`` (NaN = none), one ``Robot.ik`` call per target (its own random restarts off), and its
    FK ``fk(q (m, n)) -> (m, 4, 4)``."""
    import optik

    robot = optik.Robot.from_urdf_file(urdf, base, tip)
    robot.set_parallelism(1)
    config = optik.SolverConfig(**OPTIK_CONFIG)

    def attempt(T, q0):
        out = np.full(q0.shape, np.nan)
        for k in range(len(T)):
            sol = robot.ik(config, T[k], list(q0[k]))
            if sol is not None:
                out[k] = sol[0]
        return out

    def fk(q):
        return np.stack([np.asarray(robot.fk(list(x)), np.float64) for x in q])

    return attempt, fk


def pk_attempt(urdf: str, base: str, tip: str, lo: np.ndarray, hi: np.ndarray):
    """pytorch_kinematics' ``PseudoInverseIK`` on the URDF's serial chain in float64, one seed
    per target, batched: ``(attempt, fk)`` — ``attempt(T, q0) -> q`` (its solutions, converged
    or not) and its FK ``fk(q) -> (m, 4, 4)``."""
    import pytorch_kinematics as pk
    import torch

    chain = pk.build_serial_chain_from_urdf(Path(urdf).read_bytes(), tip, base)
    chain = chain.to(dtype=torch.float64)
    limits = torch.tensor(np.stack([lo, hi], -1))

    def attempt(T, q0):
        solver = pk.PseudoInverseIK(
            chain,
            retry_configs=torch.tensor(q0[:1]),
            joint_limits=limits,
            pos_tolerance=THRESHOLD / 10,
            rot_tolerance=THRESHOLD / 10,
            **PK_CONFIG,
        )
        solver.initial_config = torch.tensor(q0)  # one seed per target
        sol = solver.solve(pk.Transform3d(matrix=torch.tensor(T), dtype=torch.float64))
        return sol.solutions.numpy()[:, 0]  # judged by the criterion, whatever it reports

    def fk(q):
        return chain.forward_kinematics(torch.tensor(q)).get_matrix().numpy()

    return attempt, fk


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------


def _row(arm, robot, library, method, kind, T, q, ok_flag, tries, wall_s, extra) -> dict:
    good = solved(robot, q, T)
    row = dict(arm=arm, joints=robot.n_joints, library=library, method=method, targets=kind)
    row.update(n=len(T), restarts=RESTARTS, threshold=THRESHOLD, status="timed")
    row.update(solved_pct=100.0 * float(good.mean()), solved=int(good.sum()))
    row["solved_loose_pct"] = 100.0 * float(solved(robot, q, T, LOOSE).mean())
    if ok_flag is not None:
        row["flagged_converged"] = int(np.sum(ok_flag))
        row["flagged_but_not_solved"] = int(np.sum(ok_flag & ~good))
    row.update(mean_attempts=float(np.mean(tries)), max_attempts=int(np.max(tries)))
    row.update(run_s=wall_s, per_target_us=wall_s / len(T) * 1e6)
    return dict(row, **extra)


def _jaxkin_rows(arm, robot, data, quick: bool, log) -> list[dict]:
    import jax
    import jax.numpy as jnp

    solve = jaxkin_solver(robot)
    rows = []
    note = ", ".join(f"{k}={v:g}" for k, v in CONFIG.items())
    method = f"jk.ik(restarts={RESTARTS}), IKConfig({note}), jax.jit, float64"
    for kind, T, q0 in (
        ("reachable", data["T"], data["q0"]),
        ("unreachable", data["T_far"], data["q0_far"]),
    ):
        Tj, qj, key = jnp.asarray(T), jnp.asarray(q0), jax.random.key(0)

        def call(Tj=Tj, qj=qj, key=key):
            return jax.block_until_ready(solve(Tj, qj, key, RESTARTS))

        res, first = _common.call_timed(call, block=False)
        timing = _common.best_of(call, repeats=1 if not quick else 2, first=first, block=False)
        q = np.where(np.asarray(res.converged)[:, None], np.asarray(res.q), np.nan)
        extra = dict(compile_s=timing.compile_s, cpu_s=timing.run_cpu_s)
        row = _row(
            arm,
            robot,
            "jaxkin",
            method,
            kind,
            T,
            np.asarray(res.q),
            np.asarray(res.converged),
            np.asarray(res.attempts),
            timing.run_s,
            extra,
        )
        row["solved_flagged_pct"] = 100.0 * float(solved(robot, q, T).mean())
        rows.append(row)
        log(_line(row))
    return rows


def _peer_rows(arm, robot, library, adapter, method, data, log) -> list[dict]:
    """``adapter = (attempt, fk)``; every row records ``model_fk_max_abs_diff``: the largest
    entry of the peer's own FK of the URDF minus :func:`chain_fk_np`, on ``FK_CHECK_N`` seeds
    (a peer whose model of the arm is off cannot meet the criterion, whatever it solves)."""
    attempt, fk = adapter
    try:
        q = data["q0"][:FK_CHECK_N]
        model_diff = float(np.max(np.abs(fk(q) - chain_fk_np(robot, q))))
    except Exception:
        model_diff = None
    rows = []
    m = PEER_N[library]
    for kind, T, q0 in (
        ("reachable", data["T"][:m], data["q0"][:m]),
        ("unreachable", data["T_far"][:PEER_FAR], data["q0_far"][:PEER_FAR]),
    ):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            q, ok, tries = restart_rounds(robot, attempt, T, q0, RESTARTS)
        except Exception:
            why = traceback.format_exc().splitlines()[-1][:200]
            rows.append(
                dict(arm=arm, library=library, method=method, targets=kind, status="error", why=why)
            )
            log(f"  {arm:<6} {library:<19} {kind:<11} ERROR {why}")
            continue
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        extra = dict(cpu_s=cpu, model_fk_max_abs_diff=model_diff)
        row = _row(arm, robot, library, method, kind, T, q, None, tries, wall, extra)
        rows.append(row)
        log(_line(row))
    return rows


def _line(row) -> str:
    return (
        f"  {row['arm']:<6} {row['library']:<19} {row['targets']:<11} {row['solved_pct']:7.2f} % "
        f"solved, {row['per_target_us']:9.1f} µs/target, attempts {row['mean_attempts']:.2f} "
        f"(max {row['max_attempts']})"
        + (f", compile {row['compile_s']:.1f} s" if "compile_s" in row else "")
    )


def run(n: int, n_far: int, quick: bool, arms=ARMS, peers=PEERS, log=print) -> dict:
    """Every (arm, library, reachable/unreachable) row (``{"rows", "versions", "skipped"}``).
    Needs ``jax_enable_x64`` (set by :func:`main`)."""
    import jax

    import jaxkin as jk

    _common.require_x64("jaxkin.studies.bench_lm.run")
    versions = dict(jax=jax.__version__, jaxlib=_common.dist_version("jaxlib"))
    skipped, rows = {}, []
    for peer in peers:
        try:
            if peer == "optik":
                import optik  # noqa: F401
            else:
                import pytorch_kinematics  # noqa: F401
                import torch

                torch.set_num_threads(len(bench.thread_budget()["pinned_cpus"]))
                versions["torch"] = torch.__version__
            versions[peer] = _common.dist_version(PEER_DISTRIBUTIONS[peer])
        except ImportError as exc:
            skipped[peer] = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
            log(f"  SKIPPING {peer}: {skipped[peer]}")
    presets = {"ur5e": jk.ur5e, "panda": jk.panda, "xarm7": jk.xarm7}
    with tempfile.TemporaryDirectory() as folder:
        cases = bench_chain.arm_cases(arms, Path(folder))
        for arm, (_, urdf, base_link, tip_link) in cases.items():
            robot = presets[arm](dtype="float64")
            data = targets(robot, n, n_far)
            rows += _jaxkin_rows(arm, robot, data, quick, log)
            lo, hi = seed_box(robot)
            if "optik" in peers and "optik" not in skipped:
                o = OPTIK_CONFIG
                method = (
                    f"Robot.ik (Rust), max_time {o['max_time']:g} s, tol_f {o['tol_f']:g}, "
                    "its restarts off, 1 thread, a loop over targets"
                )
                rows += _peer_rows(
                    arm, robot, "optik", optik_attempt(urdf, base_link, tip_link), method, data, log
                )
            if "pytorch_kinematics" in peers and "pytorch_kinematics" not in skipped:
                method = (
                    f"PseudoInverseIK, max_iterations {PK_CONFIG['max_iterations']}, "
                    f"lm_damping {PK_CONFIG['lm_damping']:g}, tolerances {THRESHOLD / 10:g}, "
                    "float64, batched"
                )
                att = pk_attempt(urdf, base_link, tip_link, lo, hi)
                rows += _peer_rows(arm, robot, "pytorch_kinematics", att, method, data, log)
    return {"rows": rows, "versions": versions, "skipped": skipped}


def target_checks(rows: list[dict], n_full: int = FULL_N) -> list[dict]:
    """Per arm, jaxkin's reachable row: solved ≥ ``TARGET_PCT`` % and ≤ ``TARGET_US`` µs per
    target; its unreachable row: 0 flagged converged and 0 solved. Judged only on full-size
    rows (``n == n_full``), else ``met`` is None."""
    out = []
    for r in rows:
        if r["library"] != "jaxkin" or r.get("status") != "timed":
            continue
        full = r["n"] == n_full if r["targets"] == "reachable" else True
        arm = ARM_NAMES[r["arm"]]
        if r["targets"] == "reachable":
            for what, got, unit, ok in (
                (
                    f"{arm}: solved ≥ {TARGET_PCT:g} %",
                    r["solved_pct"],
                    "%",
                    r["solved_pct"] >= TARGET_PCT,
                ),
                (
                    f"{arm}: ≤ {TARGET_US:g} µs/target",
                    r["per_target_us"],
                    "µs/target",
                    r["per_target_us"] <= TARGET_US,
                ),
            ):
                out.append(dict(target=what, got=got, unit=unit, met=ok if full else None))
        else:
            got = r["flagged_converged"]
            out.append(
                dict(
                    target=f"{arm}: unreachable, 0 converged",
                    got=got,
                    unit="targets",
                    met=got == 0 and r["solved"] == 0,
                )
            )
    return out


RULES = {
    "targets": "NumPy FK of uniform in-limit configurations (revolute joints within ±2π), fixed "
    "seed; unreachable: random rotations at 2.5× the arm's reach from the base",
    "seeds": f"one uniform in-limit seed per target, the same array for every library; then up "
    f"to {RESTARTS} fresh uniform seeds for the targets not solved yet (jaxkin: inside jk.ik, "
    "jax.random key 0; peers: rounds over their failing targets, NumPy generator 1)",
    "criterion": f"NumPy FK of the returned q within {THRESHOLD:g} m and {THRESHOLD:g} rad of "
    "the target (full pose), inside the joint limits; the same for every library",
    "threads": "see environment.threads",
    "timing": "µs per target = one call over the whole batch / batch size; jaxkin: fastest warm "
    "call after the first (compile time = first call − warm call), the peers: one run",
    "model": "each peer's own FK of the URDF against the NumPy FK on 64 seeds, max |Δ| of any "
    "entry (column 'model Δ'): a peer whose model is off by more than the criterion cannot meet "
    "it",
    "urdf": "the peers load the URDF of jaxkin's arm: jk.write_urdf(jk.ur5e()) for the UR5e, "
    "jaxkin.models.urdf_path(arm) for the Panda and the xArm7",
}


def main(argv: list[str] | None = None) -> int:
    """Runs the benchmark, prints its table, writes the record. Returns 0."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(
        prog="python -m jaxkin.studies.bench_lm", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--quick", action="store_true", help="small N, writes to results/")
    parser.add_argument("--n", type=int, help=f"reachable targets per arm (default {FULL_N:,})")
    parser.add_argument("--far", type=int, help=f"unreachable targets (default {FULL_FAR:,})")
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    parser.add_argument("--peers", nargs="*", default=list(PEERS), choices=PEERS)
    parser.add_argument(
        "--out", type=Path, help="folder for the record (default benchmarks/, results/ if --quick)"
    )
    parser.add_argument("--cores", choices=("1", "all"), default="1")
    parser.add_argument("--cpu", type=int, help="the CPU to pin to with --cores 1 (default: last)")
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not args.in_process:
        return bench.pinned_child(argv, "jaxkin.studies.bench_lm", args.cores, args.cpu)
    bench.apply_pin()
    _common.enable_x64()
    n = args.n or (QUICK_N if args.quick else FULL_N)
    n_far = args.far or (QUICK_FAR if args.quick else FULL_FAR)
    out = args.out or (Path("results") if args.quick else bench.RECORDS)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    env = bench.environment()
    log(f"bench_lm: N = {n}, unreachable {n_far}, {env['threads']['policy']}, {env['cpu']}")
    clock = _common.Stopwatch()
    report = run(n, n_far, args.quick, arms=args.arms, peers=args.peers, log=log)
    env["versions"].update(report["versions"])
    record = dict(
        record=RECORD,
        command=" ".join(
            ["python -m jaxkin.studies.bench_lm", *(a for a in argv if a != "--in-process")]
        ),
        quick=args.quick,
        n=n,
        n_unreachable=n_far,
        restarts=RESTARTS,
        config=CONFIG,
        environment=_common.finish_environment(env),
        rules=dict(RULES, threads=env["threads"]["policy"]),
        skipped=report["skipped"],
        rows=report["rows"],
        targets=target_checks(report["rows"]),
    )
    record["wall_s"] = clock.wall_s
    _common.write_json(out / f"{RECORD}.json", record)
    log(f"wrote {out / f'{RECORD}.json'} ({record['wall_s']:.0f} s)")
    from jaxkin.studies import tables

    print(tables.render("bench-lm", {RECORD: record}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
