"""``python -m jaxkin.studies.bench_chain``: FK and Jacobian of general serial chains from URDF.

jaxkin's general-chain path (any URDF, :func:`jaxkin.load_urdf`) beside its UR5e standard-DH
fast path and beside Pinocchio and pytorch_kinematics on the same URDF files:

* arms: the UR5e as DH (``jk.ur5e()``, the fast path every row is compared with per joint), the
  same UR5e written to URDF and read back (``jk.write_urdf`` → ``jk.load_urdf``, a general
  chain), the Franka Panda and the xArm7 (the shipped URDFs, :func:`jaxkin.models.urdf_path`);
* the peers read the same URDF file as jaxkin's chain: Pinocchio (``pin.buildModelFromUrdf``,
  every joint off the chain locked by ``pin.buildReducedModel``, one call per configuration in
  a Python loop, float64: its Python API has no batched FK) and pytorch_kinematics
  (``pk.build_serial_chain_from_urdf`` between the same links, float32, batched);
* the same uniform random in-limit configurations (seed 0) for every library of one arm;
* one CPU core for every library (the thread budget of :mod:`jaxkin.studies.bench`);
* every row, jaxkin's included, is checked before it is timed by the same criterion: its
  result on the first ``CHECK_N`` configurations against an independent float64 reference
  (:func:`jaxkin.fk_reference`, plain ``4×4`` products, and ``jax.jacfwd`` of it for the
  Jacobian), max |Δ| of any entry ≤ ``CHECK_TOL`` of the row's dtype; a row that disagrees is
  recorded and not timed. Pinocchio's float64 rows (its own URDF parser and algorithms) meet
  the float64 tolerance, which checks the reference itself;
* N = 10⁶ for jaxkin; pytorch_kinematics (tens of µs per configuration) is timed on the
  first ``TORCH_N`` configurations of the same batch and Pinocchio's loop on the first
  ``LOOP_N``, each reported per configuration;
* time per configuration is the minimum over warm calls (``block_until_ready``); jaxkin's
  compile time apart; per joint = per configuration / number of joints.

The record is ``benchmarks/fk_chain.json``; ``python -m jaxkin.studies.tables`` renders its
table into ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

from jaxkin.studies import _common, bench

OPS = ("fk", "jacobian")
ARMS = ("ur5e_dh", "ur5e", "panda", "xarm7")
ARM_NAMES = {
    "ur5e_dh": "UR5e (DH fast path)",
    "ur5e": "UR5e (URDF, general chain)",
    "panda": "Franka Panda",
    "xarm7": "xArm7",
}
FAST_PATH = "ur5e_dh"  # the row every other arm is compared with, per joint
FULL_N = 1_000_000
LOOP_N = {False: 2_000, True: 100}  # Pinocchio's per-configuration loop is timed on this many
TORCH_N = 100_000  # pytorch_kinematics (~30 µs per configuration here): timed on this many
CHECK_N = 64
CHECK_TOL = bench.CHECK_TOL  # float64 1e-9, float32 1e-4
PEERS = ("pinocchio", "pytorch_kinematics")
TARGET_RATIO = 2.0  # general chains: per joint within this factor of the UR fast path
RECORD = "fk_chain"


# ---------------------------------------------------------------------------------------
# the arms: jaxkin's robot, its URDF file and the chain's two links
# ---------------------------------------------------------------------------------------


def arm_cases(arms, folder: Path) -> dict:
    """``{arm: (robot float64, urdf path or None, base link, tip link)}``; the UR5e's URDF is
    ``jk.write_urdf(jk.ur5e())`` written into ``folder``. Needs ``jax_enable_x64``."""
    import jaxkin as jk
    from jaxkin.models import ARMS as SHIPPED
    from jaxkin.models import urdf_path

    cases = {}
    ur_file = folder / "ur5e.urdf"
    for arm in arms:
        if arm not in ARM_NAMES:
            raise ValueError(f"arms must be among {ARMS}, got {arm!r}")
        if arm == "ur5e_dh":
            cases[arm] = (jk.ur5e(dtype="float64"), None, None, None)
        elif arm == "ur5e":
            jk.write_urdf(jk.ur5e(dtype="float64"), ur_file)
            base, tip = "base_link", "tool"  # the ends write_urdf gives the chain
            robot = jk.load_urdf(str(ur_file), base, tip, dtype="float64")
            cases[arm] = (robot, str(ur_file), base, tip)
        else:
            a = SHIPPED[arm]
            robot = jk.load_urdf(urdf_path(arm), a.base_link, a.tip_link, dtype="float64")
            cases[arm] = (robot, urdf_path(arm), a.base_link, a.tip_link)
    return cases


def configurations(robot, n: int) -> np.ndarray:
    """``(n, n_joints)`` float64 configurations uniform in the robot's joint limits (seed 0)."""
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    return np.random.default_rng(0).uniform(lo, hi, (n, len(lo)))


def reference(robot, q: np.ndarray) -> dict[str, np.ndarray]:
    """Float64 tool poses ``(m, 4, 4)`` and geometric Jacobians ``(m, 6, n)`` of ``q (m, n)``
    from :func:`jaxkin.fk_reference` (plain ``4×4`` products) and ``jax.jacfwd`` of it: rows
    ``[v; ω]``, base axes, the tool point."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk

    def one(x):
        return jk.fk_reference(robot, x)

    q = jnp.asarray(q, jnp.float64)
    T = jax.vmap(one)(q)
    dT = jax.vmap(jax.jacfwd(one))(q)  # (m, 4, 4, n)
    W = jnp.einsum("mijk,mlj->mkil", dT[:, :3, :3, :], T[:, :3, :3])  # dR_k Rᵀ, (m, n, 3, 3)
    w = jnp.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)  # (m, n, 3)
    J = jnp.concatenate([dT[:, :3, 3, :], jnp.swapaxes(w, -1, -2)], axis=-2)
    return {"fk": np.asarray(T), "jacobian": np.asarray(J)}


# ---------------------------------------------------------------------------------------
# the libraries: each returns {op: (callable(q) -> array, how it is computed)}
# ---------------------------------------------------------------------------------------


def jaxkin_ops(robot, dtype: str):
    """``jax.jit(jk.fk)`` and ``jax.jit(jk.jacobian)`` on the robot in ``dtype``; the callables
    take a device array (see ``to_device``)."""
    import jax

    import jaxkin as jk

    r = robot.astype(dtype)
    fk, jac = jax.jit(jk.fk), jax.jit(jk.jacobian)
    path = "DH fast path" if robot.dh is not None else "general chain"
    return {
        "fk": (lambda q: fk(r, q).block_until_ready(), f"jax.jit(jk.fk), {path}"),
        "jacobian": (lambda q: jac(r, q).block_until_ready(), f"jax.jit(jk.jacobian), {path}"),
    }


def pinocchio_ops(urdf: str, base: str, tip: str, joint_names):
    """Pinocchio on the URDF, reduced to the chain's joints (``joint_names``, in order)."""
    import pinocchio as pin

    full = pin.buildModelFromUrdf(urdf)
    keep = set(joint_names)
    lock = [full.getJointId(nm) for nm in list(full.names)[1:] if nm not in keep]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    if list(model.names)[1:] != list(joint_names) or model.nq != len(joint_names):
        raise ValueError(f"Pinocchio's joints {list(model.names)[1:]} are not {joint_names}")
    data = model.createData()
    tip_id, base_id = model.getFrameId(tip), model.getFrameId(base)
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    base_pose = data.oMf[base_id].homogeneous
    if model.frames[base_id].parentJoint != 0 or not np.allclose(base_pose, np.eye(4), 0, 1e-15):
        raise ValueError(f"the adapter assumes {base!r} is Pinocchio's world frame")
    rf = pin.LOCAL_WORLD_ALIGNED

    def fk(q):
        out = np.empty((len(q), 4, 4))
        for k, x in enumerate(q):
            pin.forwardKinematics(model, data, x)
            out[k] = pin.updateFramePlacement(model, data, tip_id).homogeneous
        return out

    def jac(q):
        out = np.empty((len(q), 6, model.nv))
        for k, x in enumerate(q):
            out[k] = pin.computeFrameJacobian(model, data, x, tip_id, rf)
        return out

    loop = "one call per configuration, Python loop"
    return {"fk": (fk, "forwardKinematics + updateFramePlacement, " + loop)} | {
        "jacobian": (jac, "computeFrameJacobian (LOCAL_WORLD_ALIGNED), " + loop)
    }


def pytorch_kinematics_ops(urdf: str, base: str, tip: str, dtype: str):
    """pytorch_kinematics' serial chain ``base → tip`` of the URDF, batched, in ``dtype``."""
    import pytorch_kinematics as pk
    import torch

    tdtype = getattr(torch, dtype)
    chain = pk.build_serial_chain_from_urdf(Path(urdf).read_bytes(), tip, base).to(dtype=tdtype)

    def fk(q):
        with torch.no_grad():
            return chain.forward_kinematics(torch.as_tensor(q)).get_matrix().numpy()

    def jac(q):
        with torch.no_grad():
            return chain.jacobian(torch.as_tensor(q)).numpy()

    how = f"batched torch on the CPU, {torch.get_num_threads()} thread(s)"
    return {"fk": (fk, "forward_kinematics, " + how), "jacobian": (jac, "jacobian, " + how)}


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------


def check_and_time(base: dict, fn, q: np.ndarray, ref: np.ndarray, budget_s: float, prepare):
    """One row: the first call of ``fn`` on all of ``q`` (jaxkin: trace, compile, run) is
    checked on its first ``CHECK_N`` configurations against ``ref`` (max |Δ| of any entry ≤
    ``CHECK_TOL[dtype]``); a row that agrees is then timed over warm calls.

    ``prepare(q)`` puts the configurations where ``fn`` reads them (a device array for jaxkin);
    jaxkin's compile time is its first call's excess over a warm call.
    """
    tol = CHECK_TOL[base["dtype"]]
    row = dict(base, check_tol=tol, timed_n=len(q))
    try:
        qd = prepare(q)
        out, first = _common.call_timed(lambda: fn(qd), block=False)
        out = np.asarray(out[:CHECK_N], np.float64)
        diff = float(np.max(np.abs(out - ref))) if out.shape == ref.shape else float("inf")
        row["max_abs_diff"] = diff
        if not diff <= tol:
            return dict(row, status="disagrees")
        timing = _common.best_of(lambda: fn(qd), budget_s=budget_s, first=first, block=False)
    except Exception:
        row.update(status="error", why=traceback.format_exc().splitlines()[-1][:200])
        return row
    ns = timing.run_s / len(q) * 1e9
    row.update(status="timed", ns=ns, ns_per_joint=ns / base["joints"])
    row.update(cpu_ns=timing.run_cpu_s / len(q) * 1e9, calls=timing.calls)
    if base["library"] == "jaxkin":
        row["compile_s"] = timing.compile_s
    return row


def _skip(peer: str, exc: Exception, skipped: dict, log) -> None:
    skipped[peer] = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
    log(f"  SKIPPING {peer}: {skipped[peer]}")


def run(n: int, quick: bool, arms=ARMS, peers=PEERS, dtypes=("float32",), log=print) -> dict:
    """Every (op, arm, library) row at batch size ``n`` (``{"rows", "versions", "skipped"}``).

    ``dtypes``: jaxkin's dtypes (Pinocchio computes in float64, pytorch_kinematics here in
    float32). Each row: ``op, arm, joints, library, method, dtype, n, timed_n, status`` (``timed``,
    ``disagrees``, ``error``), ``max_abs_diff``, ``check_tol`` and, when timed, ``ns`` and
    ``cpu_ns`` per configuration, ``ns_per_joint``, ``calls``, ``per_joint_vs_fast_path``
    (over the UR5e DH row of the same op and dtype); jaxkin's rows add ``compile_s``. Needs
    ``jax_enable_x64`` (set by :func:`main`).
    """
    import jax
    import jax.numpy as jnp

    _common.require_x64("jaxkin.studies.bench_chain.run")
    budget = 0.2 if quick else 1.0
    versions = dict(jax=jax.__version__, jaxlib=_common.dist_version("jaxlib"))
    skipped, rows = {}, []
    if "pytorch_kinematics" in peers:
        try:
            import torch

            torch.set_num_threads(len(bench.thread_budget()["pinned_cpus"]))
            versions.update(torch=torch.__version__)
            versions["pytorch_kinematics"] = _common.dist_version("pytorch-kinematics")
        except ImportError as exc:
            _skip("pytorch_kinematics", exc, skipped, log)
    if "pinocchio" in peers:
        try:
            import pinocchio

            versions.update(pinocchio=pinocchio.__version__)
        except ImportError as exc:
            _skip("pinocchio", exc, skipped, log)
    with tempfile.TemporaryDirectory() as folder:
        cases = arm_cases(arms, Path(folder))
        for arm, (robot, urdf, base_link, tip_link) in cases.items():
            q = configurations(robot, n)
            ref = reference(robot, q[:CHECK_N])
            libs = [("jaxkin", d, jaxkin_ops(robot, d), jnp.asarray) for d in dtypes]
            if urdf is not None and "pinocchio" in peers and "pinocchio" not in skipped:
                try:
                    ops = pinocchio_ops(urdf, base_link, tip_link, robot.joint_names)
                    libs.append(("pinocchio", "float64", ops, np.asarray))
                except Exception as exc:
                    _skip("pinocchio", exc, skipped, log)
            if urdf is not None and "pytorch_kinematics" in peers:
                if "pytorch_kinematics" not in skipped:
                    try:
                        ops = pytorch_kinematics_ops(urdf, base_link, tip_link, "float32")
                        libs.append(("pytorch_kinematics", "float32", ops, np.asarray))
                    except Exception as exc:
                        _skip("pytorch_kinematics", exc, skipped, log)
            for op in OPS:
                for library, dtype, ops, prepare in libs:
                    fn, how = ops[op]
                    base = dict(op=op, arm=arm, joints=robot.n_joints, library=library)
                    base.update(method=how, dtype=dtype, n=n)
                    m = {"pinocchio": LOOP_N[quick], "pytorch_kinematics": TORCH_N}.get(library, n)
                    qs = q.astype(dtype)[:m]
                    row = check_and_time(base, fn, qs, ref[op], budget, prepare)
                    rows.append(row)
                    log(_row_line(row))
    _add_ratios(rows)
    return {"rows": rows, "versions": versions, "skipped": skipped}


def _add_ratios(rows: list[dict]) -> None:
    """Adds ``per_joint_vs_fast_path`` (wall) and ``cpu_per_joint_vs_fast_path`` (process CPU
    time) over the float32 UR5e DH row of the same op to every timed row."""
    fast = {
        r["op"]: r
        for r in rows
        if (r["arm"], r["library"], r["dtype"], r["status"])
        == (FAST_PATH, "jaxkin", "float32", "timed")
    }
    for r in rows:
        ref = fast.get(r["op"])
        if r["status"] == "timed" and ref is not None:
            r["per_joint_vs_fast_path"] = r["ns_per_joint"] / ref["ns_per_joint"]
            ratio = (r["cpu_ns"] / r["joints"]) / (ref["cpu_ns"] / ref["joints"])
            r["cpu_per_joint_vs_fast_path"] = ratio


def _row_line(row) -> str:
    if row["status"] == "timed":
        what = f"{row['ns']:.1f} ns/config, {row['ns_per_joint']:.2f} ns/joint"
        what += f" (timed on {row['timed_n']}, check Δ {row['max_abs_diff']:.1e})"
    else:
        what = f"{row['status'].upper()} {row.get('max_abs_diff', row.get('why', ''))}"
    return f"  {row['op']:<9} {row['arm']:<8} {row['dtype']} {row['library']:<19} {what}"


def targets(rows: list[dict]) -> list[dict]:
    """Per op, for each general-chain arm: jaxkin float32 per joint ≤ ``TARGET_RATIO`` × the
    UR5e DH fast path's, and faster per configuration than every timed peer row of that arm —
    each judged on process CPU time (``cpu``: the work, robust to a shared core) and on wall
    time (``wall``); ``met`` needs both."""
    out = []
    for op in OPS:
        for arm in ARMS:
            if arm == FAST_PATH:
                continue
            here = [r for r in rows if (r["op"], r["arm"]) == (op, arm) and r["status"] == "timed"]
            mine = [r for r in here if (r["library"], r["dtype"]) == ("jaxkin", "float32")]
            if not mine or "per_joint_vs_fast_path" not in mine[0]:
                continue
            t = dict(op=op, arm=arm)
            for clock, key, ratio in (
                ("cpu", "cpu_ns", "cpu_per_joint_vs_fast_path"),
                ("wall", "ns", "per_joint_vs_fast_path"),
            ):
                peers = {r["library"]: r[key] for r in here if r["library"] != "jaxkin"}
                t[clock] = dict(
                    per_joint_vs_fast_path=mine[0][ratio],
                    within_ratio=mine[0][ratio] <= TARGET_RATIO,
                    behind=sorted(p for p, ns in peers.items() if mine[0][key] >= ns),
                    ahead_of=sorted(p for p, ns in peers.items() if mine[0][key] < ns),
                )
                t[clock]["met"] = t[clock]["within_ratio"] and not t[clock]["behind"]
            t["met"] = t["cpu"]["met"] and t["wall"]["met"]
            out.append(t)
    return out


RULES = {
    "configurations": "uniform random in each arm's joint limits (seed 0), the same for every "
    "library of one arm",
    "threads": "see environment.threads",
    "check": (
        f"every row, jaxkin's included: its result on the first {CHECK_N} configurations against "
        "the float64 reference (jk.fk_reference, plain 4×4 products; jax.jacfwd of it for the "
        "Jacobian), max |Δ| of any entry ≤ check_tol (float64 1e-9, float32 1e-4), before it "
        "is timed"
    ),
    "timing": (
        "minimum over warm calls (the first call is a warm-up); per configuration = call time "
        "/ timed_n; per joint = per configuration / joints; jaxkin's compile time apart; "
        "Pinocchio's per-configuration Python loop and pytorch_kinematics timed on the first "
        "configurations of the batch (column 'timed on')"
    ),
    "ratio": (
        "per joint over the float32 UR5e DH fast path of the same op, by process CPU time "
        "(the work itself: on a shared core the wall time also holds the waits; both are in "
        "the record)"
    ),
}


def main(argv: list[str] | None = None) -> int:
    """Runs the benchmark, prints its table, writes the record. Returns 0."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(
        prog="python -m jaxkin.studies.bench_chain", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--quick", action="store_true", help="small N, writes to results/")
    parser.add_argument("--n", type=int, help=f"batch size (default {FULL_N:,}; --quick 2 000)")
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    parser.add_argument("--peers", nargs="*", default=list(PEERS), choices=PEERS)
    parser.add_argument(
        "--out", type=Path, help="folder for the record (default benchmarks/, results/ if --quick)"
    )
    parser.add_argument("--float64", action="store_true", help="add jaxkin float64 rows")
    parser.add_argument("--cores", choices=("1", "all"), default="1")
    parser.add_argument("--cpu", type=int, help="the CPU to pin to with --cores 1 (default: last)")
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not args.in_process:
        return bench.pinned_child(argv, "jaxkin.studies.bench_chain", args.cores, args.cpu)
    bench.apply_pin()
    _common.enable_x64()
    n = args.n or (2_000 if args.quick else FULL_N)
    out = args.out or (Path("results") if args.quick else bench.RECORDS)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    env = bench.environment()
    log(f"bench_chain: N = {n}, {env['threads']['policy']}, {env['cpu']}")
    clock = _common.Stopwatch()
    dtypes = ("float32", "float64") if args.float64 else ("float32",)
    report = run(n, args.quick, arms=args.arms, peers=args.peers, dtypes=dtypes, log=log)
    env["versions"].update(report["versions"])
    record = dict(
        record=RECORD,
        command=" ".join(
            ["python -m jaxkin.studies.bench_chain", *(a for a in argv if a != "--in-process")]
        ),
        quick=args.quick,
        n=n,
        loop_n=LOOP_N[args.quick],
        torch_n=TORCH_N,
        environment=_common.finish_environment(env),
        rules=dict(RULES, threads=env["threads"]["policy"]),
        skipped=report["skipped"],
        rows=report["rows"],
        targets=targets(report["rows"]),
    )
    record["wall_s"] = clock.wall_s
    _common.write_json(out / f"{RECORD}.json", record)
    log(f"wrote {out / f'{RECORD}.json'} ({record['wall_s']:.0f} s)")
    from jaxkin.studies import tables

    print(tables.render("bench-chain", {RECORD: record}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
