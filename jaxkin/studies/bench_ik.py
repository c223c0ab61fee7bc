"""Inverse-kinematics benchmark: jaxkin beside peer solvers, on the same targets and seeds.

Like for like (``docs/benchmarks.md`` explains each rule):

* **targets** — the default painting path (301 full-pose targets, tool = flange, see
  ``docs/task.md``) and FK of random in-limit configurations (fixed seed), the same for all;
* **one success criterion** for every row: position error ≤ ``THRESHOLD`` m *and* rotation
  error ≤ ``THRESHOLD`` rad, both computed by one independent NumPy FK
  (:func:`jaxkin.studies.bench.numpy_fk`) from the joint angles each solver returns — for
  jaxkin's rows too; every peer's own stopping tolerance is set so that it can meet it;
* **the same seeds**: iterative solvers all start every via-point from one seed configuration
  (``seed_for_path``), and on random targets all get the same 8 seed configurations per
  target, tried until one converges; nobody is seeded from a solution;
* **one thread budget** for every library (see :func:`jaxkin.studies.bench.pinned_child`);
* **groups** by method: closed forms (all solutions), closed form + selection, iterative;
  the table compares rows within a group only;
* **checks against jaxkin** before a time is printed: a closed form's solution set (and a
  "closest solution" row's solution) must equal jaxkin's within ``CHECK_RAD``; a peer that
  disagrees is recorded as disagreeing and not timed. An iterative solver may legitimately
  reach another of the (up to 8) solutions, so it is judged by the common criterion alone
  (the share that landed on jaxkin's solution is recorded).

``record(quick)`` returns the record (environment and rows) that ``jaxkin bench`` writes to
``benchmarks/bench_ik.json``.

One module on purpose (over 500 lines): the like-for-like rules above and every solver's rows
they constrain (targets, seeds, criterion, checks) are reviewed together, row by row.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

from jaxkin.studies import _common, bench

THRESHOLD = 1e-9  # [m] and [rad], every float64 row
THRESHOLD_F32 = 1e-5  # the float32 group
CHECK_RAD = 1e-6  # joint-space agreement of closed-form solutions with jaxkin's [rad]
N_RANDOM = {False: 10_000, True: 2_000}  # random targets for the closed forms
N_RANDOM_ITER = {False: 1_000, True: 200}  # the first of them for the iterative solvers
N_SEEDS = 8
TARGETS = {  # performance targets of jaxkin (after compilation)
    "path_ms": 1.0,  # ik_path, full pose, 301 via-points
    "analytic_ms": 0.25,  # closed form, all 8 branches, 301 poses
    "random_ms": 50.0,  # 10 000 random targets, closed-form seed + LM
    "compile_s": 2.0,
}


def _e(x: float) -> str:
    """``1e-09`` → ``1e-9``."""
    return f"{x:g}".replace("e-0", "e-")


GROUPS = {
    "closed form, all solutions": "every solution of each target; converged = at least one "
    "returned and every returned one meets the criterion",
    "closed form + selection": "one solution per target: the closed-form solution closest to "
    "the seed (jaxkin polishes it with LM), or one branch for the whole path",
    "iterative, one seed": "every via-point starts from the same seed configuration",
    "iterative, 8 seeds": "the same 8 seed configurations for every target, tried until one "
    "converges",
    "float32": f"jaxkin in float32, criterion {_e(THRESHOLD_F32)} m and rad",
    "closed form, ablation": "jaxkin's closed form with one step switched: the compiled solve "
    "alone (no argument checks, same numbers) with the polynomial or XLA's atan2, and the "
    "one-branch call of the placement sweep",
}


def painting_targets(dtype=np.float64) -> np.ndarray:
    """The default painting path as 301 world tool poses (tool = flange), ``(301, 4, 4)``.

    The default scene (:func:`jaxkin.painting.scene.default_scene`: triangle side 0.40 m,
    door plane y = 0.40 m, stand-off 0.10 m, door moving 0.10 m/s along +x from x0 = −0.15 m)
    painted apex → bottom right → bottom left → apex at the seed's constant speed over 3 s,
    one pose per dt = 0.01 s, tool z into the door (:func:`jaxkin.painting.task.tool_targets`
    with ``law="constant"``). Computed in float64 when ``jax_enable_x64`` is set (as
    :func:`main` does), else in float32.
    """
    from jaxkin.painting import task
    from jaxkin.painting.scene import default_scene

    scene = default_scene()
    T = task.tool_targets(scene, task.via_times(scene), law="constant")
    return np.asarray(T, dtype)


def random_targets(robot, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(q_true (n, 6), T (n, 4, 4))``: configurations uniform in half the joint range (seed 0)
    and their tool poses by the NumPy FK."""
    rng = np.random.default_rng(0)
    q_true = rng.uniform(np.asarray(robot.q_min) / 2, np.asarray(robot.q_max) / 2, (n, 6))
    return q_true, bench.numpy_fk(bench.dh_table(robot), q_true)


def seed_for_path(q_path_start: np.ndarray) -> np.ndarray:
    """The one seed of every via-point: the path's first configuration rounded to 0.1 rad."""
    return np.round(np.asarray(q_path_start, np.float64), 1)


def random_seeds() -> np.ndarray:
    """The 8 seed configurations ``(8, 6)`` every solver gets for every random target (seed 1)."""
    return np.random.default_rng(1).uniform(-math.pi, math.pi, (N_SEEDS, 6))


def wrap(q):
    """Angles wrapped to [−π, π)."""
    return (np.asarray(q) + math.pi) % (2 * math.pi) - math.pi


def criterion(dh, q, T, threshold: float) -> dict:
    """The common success criterion by the NumPy FK: ``q (N, 6)`` (NaN = no solution) or
    ``(N, K, 6)`` (all solutions; NaN rows absent). Returns converged share [%] and the largest
    errors among converged targets."""
    q = np.asarray(q, np.float64)
    if q.ndim == 2:
        q = q[:, None]
    present = np.all(np.isfinite(q), axis=-1)  # (N, K)
    T_fk = bench.numpy_fk(dh, np.where(present[..., None], q, 0.0).reshape(-1, 6))
    pos, rot = bench.pose_errors(T_fk.reshape(q.shape[:2] + (4, 4)), np.asarray(T)[:, None])
    ok = (pos <= threshold) & (rot <= threshold)
    good = present.any(-1) & np.all(ok | ~present, axis=-1)
    return dict(
        threshold=threshold,
        converged_pct=100.0 * float(np.mean(good)),
        max_pos_err_m=float(np.max(np.where(present & good[:, None], pos, 0.0))),
        max_rot_err_rad=float(np.max(np.where(present & good[:, None], rot, 0.0))),
    )


def same_solutions(q_a, q_b) -> np.ndarray:
    """Per target: the two sets of solutions ``(N, K, 6)`` (NaN rows absent) are equal within
    ``CHECK_RAD`` (angles compared modulo 2π)."""
    a, b = np.asarray(q_a, np.float64), np.asarray(q_b, np.float64)
    if a.ndim == 2:
        a, b = a[:, None], b[:, None]
    pa, pb = np.all(np.isfinite(a), -1), np.all(np.isfinite(b), -1)
    d = np.max(np.abs(wrap(a[:, :, None] - b[:, None, :])), axis=-1)  # (N, Ka, Kb)
    d = np.where(pa[:, :, None] & pb[:, None, :], d, np.inf)
    a_in_b = np.all((d.min(2) <= CHECK_RAD) | ~pa, axis=1)
    b_in_a = np.all((d.min(1) <= CHECK_RAD) | ~pb, axis=1)
    return a_in_b & b_in_a & (pa.sum(1) == pb.sum(1))


# ---------------------------------------------------------------------------------------
# rows
# ---------------------------------------------------------------------------------------


class _Bench:
    """Collects rows: times a solver, applies the criterion and the check against jaxkin."""

    def __init__(self, dh, quick: bool, log):
        self.dh, self.quick, self.log, self.rows = dh, quick, log, []
        self.budget = 0.5 if quick else 2.0

    def add(
        self,
        group,
        library,
        method,
        targets,
        T,
        solve,
        *,
        seeds,
        compile_fn=None,
        to_q=lambda out: out,
        ref=None,
        threshold=THRESHOLD,
        note="",
    ):
        """``solve()`` returns the solver's raw output, ``to_q`` maps it to joint angles
        ``(N, 6)`` or ``(N, K, 6)`` (NaN = none); ``ref``: jaxkin's solutions to check against
        (peers only). Returns the joint angles."""
        row = dict(
            group=group, library=library, method=method, targets=targets, n=len(T), seeds=seeds
        )
        if note:
            row["note"] = note
        try:
            out, first = _common.call_timed(solve, block=False)
            q = to_q(out)
            row.update(criterion(self.dh, q, T, threshold))
            if ref is not None:
                agree = self.check(row, ref, q)
                if not agree.all():
                    row["status"] = "disagrees"
                    return self._done(row, q)
            timing = _common.best_of(
                solve, budget_s=self.budget, max_calls=50, first=first, block=False
            )
        except Exception as exc:
            row.update(status="error", why=f"{type(exc).__name__}: {exc}"[:200])
            traceback.print_exc()
            return self._done(row, None)
        wall = timing.run_s
        row.update(status="timed", run_ms=wall * 1e3, cpu_ms=timing.run_cpu_s * 1e3)
        row.update(calls=timing.calls, per_target_us=wall / len(T) * 1e6)
        if compile_fn is not None:
            row["compile_s"] = timing.compile_s
        return self._done(row, q)

    @staticmethod
    def check(row: dict, ref, q) -> np.ndarray:
        """Per target, whether the peer's solutions agree with jaxkin's (recorded in ``row``).

        ``ref`` all solutions ``(N, 8, 6)``: the peer's set must equal it. ``ref`` a pair
        ``(all (N, 8, 6), chosen (N, 6))``: the peer's one solution must be one of jaxkin's
        (its choice may follow another rule; the share equal to jaxkin's choice is recorded).
        """
        if isinstance(ref, tuple):
            every, chosen = ref
            q_all = np.asarray(q, np.float64)[:, None]
            d = np.max(np.abs(wrap(q_all - np.asarray(every))), axis=-1)  # (N, 8)
            agree = np.min(np.where(np.isfinite(d), d, np.inf), axis=1) <= CHECK_RAD
            none = ~np.all(np.isfinite(q_all[:, 0]), -1) & ~np.isfinite(every).all(-1).any(-1)
            agree |= none  # neither has a solution
            row["check"] = f"each solution is one of jaxkin's within {_e(CHECK_RAD)} rad"
            row["same_choice_pct"] = 100.0 * float(np.mean(same_solutions(chosen, q)))
        else:
            agree = same_solutions(ref, q)
            row["check"] = f"solution sets equal jaxkin's within {_e(CHECK_RAD)} rad"
        row["agree_pct"] = 100.0 * float(np.mean(agree))
        return agree

    def _done(self, row, q):
        self.rows.append(row)
        what = (
            f"{row['run_ms']:.2f} ms, {row['converged_pct']:.2f} % converged"
            if row.get("status") == "timed"
            else f"{row['status'].upper()} {row.get('agree_pct', row.get('why', ''))}"
        )
        self.log(f"  {row['group']:<27} {row['library']:<19} {row['targets']:<7} {what}")
        return q

    def skip(self, library: str, why: str) -> None:
        self.rows.append(dict(group="skipped", library=library, status="skipped", why=why[:200]))
        self.log(f"  SKIPPING {library}: {why}")


def _jaxkin_rows(b: _Bench, robot, T_path, q_seed, T_rand, seeds8, n_iter) -> dict:
    """jaxkin's rows; returns its solutions for the checks of the peers."""
    import jax
    import jax.numpy as jnp

    from jaxkin import inverse as jik

    def ready(f):
        return lambda: jax.block_until_ready(f())

    def all_solutions(out):
        q, valid = (np.asarray(x) for x in out)
        return np.where(valid[..., None], q, np.nan)

    T_p, T_r = jnp.asarray(T_path), jnp.asarray(T_rand)
    ref = {}
    cf, sel = "closed form, all solutions", "closed form + selection"
    for name, T_, T_np in (("path", T_p, T_path), ("random", T_r, T_rand)):
        ref[("all", name)] = b.add(
            cf,
            "jaxkin",
            "ik_analytic: 8 branches + FK round-trip validity",
            name,
            T_np,
            ready(lambda T_=T_: jik.ik_analytic(robot, T_)),
            seeds="—",
            compile_fn=True,
            to_q=all_solutions,
        )
    _closed_form_ablation(b, robot, T_p, T_path, all_solutions)
    q_ref = jnp.asarray(q_seed)
    for name, T_, T_np in (("path", T_p, T_path), ("random", T_r, T_rand)):
        ref[("closest", name)] = b.add(
            sel,
            "jaxkin",
            "ik: closed-form solution closest to the seed + LM polish",
            name,
            T_np,
            ready(lambda T_=T_: jik.ik(robot, T_, q_ref=q_ref)),
            seeds="1 (q_ref)",
            compile_fn=True,
            to_q=lambda r: _q_or_nan(r),
        )
    b.add(
        sel,
        "jaxkin",
        "ik_path, full pose: one branch for the whole path + LM polish",
        "path",
        T_path,
        ready(lambda: jik.ik_path(robot, T_p, mode="pose", q_start=q_ref)),
        seeds="1 (q_start)",
        compile_fn=True,
        to_q=lambda r: _q_or_nan(r),
    )
    it1, it8 = "iterative, one seed", "iterative, 8 seeds"
    q0 = jnp.broadcast_to(q_ref, (len(T_path), 6))
    ref[("lm", "path")] = b.add(
        it1,
        "jaxkin",
        "ik: Levenberg–Marquardt (Nielsen damping)",
        "path",
        T_path,
        ready(lambda: jik.ik(robot, T_p, q0)),
        seeds="1",
        compile_fn=True,
        to_q=lambda r: _q_or_nan(r),
    )
    dls = _dls(robot)
    b.add(
        it1,
        "JAX baseline",
        "naive damped least squares, 30 fixed iterations (in this file)",
        "path",
        T_path,
        ready(lambda: dls(T_p, q_ref)),
        seeds="1",
        compile_fn=True,
        note="a plain-JAX reference point",
    )
    T_ri = T_r[:n_iter]
    s8 = jnp.broadcast_to(jnp.asarray(seeds8), (n_iter, N_SEEDS, 6))
    ref[("lm", "random")] = b.add(
        it8,
        "jaxkin",
        "ik: LM on all 8 seeds at once, per-element stop, best seed",
        "random",
        T_rand[:n_iter],
        ready(lambda: jik.ik(robot, T_ri, s8)),
        seeds="8",
        compile_fn=True,
        to_q=lambda r: _q_or_nan(r),
    )
    r32 = robot.astype(jnp.float32)
    T32 = T_p.astype(jnp.float32)
    b.add(
        "float32",
        "jaxkin",
        "ik_path, full pose, float32",
        "path",
        T_path,
        ready(lambda: jik.ik_path(r32, T32, mode="pose", q_start=q_ref.astype(jnp.float32))),
        seeds="1 (q_start)",
        compile_fn=True,
        to_q=lambda r: _q_or_nan(r),
        threshold=THRESHOLD_F32,
    )
    return ref


def _closed_form_ablation(b: _Bench, robot, T_p, T_path, all_solutions) -> None:
    """Rows that show each switchable step of the closed form on the path: the compiled
    solve alone (no argument checks) with the polynomial ``atan2`` of :mod:`jaxkin._fastmath`
    and with XLA's, and the one-branch call of the placement sweep (``verify=False``)."""
    import jax

    from jaxkin import _backend
    from jaxkin import inverse as jik
    from jaxkin.inverse import closed_form

    core = closed_form._ik_analytic_jit.__wrapped__
    tol = np.asarray(np.finfo(np.float64).eps ** 0.5)
    for poly in (True, False):
        with _backend.override(poly_atan2=poly):  # traced and compiled afresh here
            f = jax.jit(core).lower(robot, T_p, None, None, tol).compile()
        b.add(
            "closed form, ablation",
            "jaxkin",
            f"ik_analytic's compiled solve, {'polynomial' if poly else 'XLA'} atan2",
            "path",
            T_path,
            lambda f=f: jax.block_until_ready(f(robot, T_p, None, None, tol)[:2]),
            seeds="—",
            to_q=all_solutions,
        )
    b.add(
        "closed form, ablation",
        "jaxkin",
        "ik_analytic_branch: one branch, verify=False (the placement sweep's call)",
        "path",
        T_path,
        lambda: jax.block_until_ready(jik.ik_analytic_branch(robot, T_p, 0, verify=False)),
        seeds="—",
        to_q=lambda out: np.where(np.asarray(out[1])[..., None], np.asarray(out[0]), np.nan),
    )


def _q_or_nan(result) -> np.ndarray:
    """An ``IKResult``'s/``PathResult``'s joint angles, NaN where it says it did not converge."""
    q = np.asarray(result.q, np.float64)
    return np.where(np.asarray(result.converged)[..., None], q, np.nan)


def _dls(robot):
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import lie

    @jax.jit
    def dls(T_t, q0):
        def body(_, q):
            T_c, J = jk.fk_and_jacobian(robot, q)
            R_err = T_t[:, :3, :3] @ jnp.swapaxes(T_c[:, :3, :3], -1, -2)
            e = jnp.concatenate([T_t[:, :3, 3] - T_c[:, :3, 3], lie.so3_log(R_err)], -1)
            JJt = J @ jnp.swapaxes(J, -1, -2) + 1e-4 * jnp.eye(6)
            return q + jnp.einsum("nji,nj->ni", J, jnp.linalg.solve(JJt, e[..., None])[..., 0])

        return jax.lax.fori_loop(0, 30, body, jnp.broadcast_to(q0, (T_t.shape[0], 6)))

    return dls


# ---------------------------------------------------------------------------------------
# peers
# ---------------------------------------------------------------------------------------


def _seed_loop(solve_one, T, seeds) -> np.ndarray:
    """For each target, ``solve_one(T_k, seed)`` over the seeds in order until one returns a
    solution (``None`` = not converged by the solver's own test); NaN where none did."""
    q = np.full((len(T), 6), np.nan)
    for k, Tk in enumerate(T):
        for s in seeds:
            sol = solve_one(Tk, s)
            if sol is not None:
                q[k] = sol
                break
    return q


def _rtb_rows(b: _Bench, dh, limits, T_path, q_seed, T_rand, seeds8):
    ets = bench._rtb_ets(dh)
    ets.qlim = np.asarray(limits).T  # (2, 6)
    tol = 1e-20  # on its cost ½‖e‖²: ‖e‖ ≈ 1.4e-10 at the stop, inside THRESHOLD

    def one(Tk, s):
        sol = ets.ik_LM(Tk, q0=np.array(s), tol=tol, joint_limits=1, slimit=1)
        return sol.q if sol.success else None

    note = f"ik_LM (C++), tol {tol:g} on ½‖e‖², joint limits on, Python loop over targets"
    for group, name, T, seeds, label in (
        ("iterative, one seed", "path", T_path, [q_seed], "1"),
        ("iterative, 8 seeds", "random", T_rand, seeds8, "8"),
    ):
        b.add(
            group,
            "Robotics Toolbox",
            note,
            name,
            T,
            lambda T=T, seeds=seeds: _seed_loop(one, T, seeds),
            seeds=label,
        )


def _optik_rows(b: _Bench, dh, limits, T_path, q_seed, T_rand, seeds8):
    import optik

    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
        fh.write(bench.dh_urdf(dh, limits))
    robot = optik.Robot.from_urdf_file(fh.name, "base", "tool")
    Path(fh.name).unlink()
    robot.set_parallelism(1)
    config = optik.SolverConfig(max_time=1.0, max_restarts=0, tol_f=1e-20)

    def one(Tk, s):
        out = robot.ik(config, Tk, list(s))
        return None if out is None else out[0]

    note = "ik (SE(3) LM, Rust), tol_f 1e-20, no random restarts, 1 thread, loop over targets"
    for group, name, T, seeds, label in (
        ("iterative, one seed", "path", T_path, [q_seed], "1"),
        ("iterative, 8 seeds", "random", T_rand, seeds8, "8"),
    ):
        b.add(
            group,
            "optik",
            note,
            name,
            T,
            lambda T=T, seeds=seeds: _seed_loop(one, T, seeds),
            seeds=label,
        )


def _pk_rows(b: _Bench, dh, limits, T_path, q_seed, T_rand, seeds8):
    import pytorch_kinematics as pk
    import torch

    chain = bench.pytorch_kinematics_chain(dh, "float64", limits)
    lim = torch.tensor(np.asarray(limits), dtype=torch.float64)

    def solver(seeds):
        return pk.PseudoInverseIK(
            chain,
            max_iterations=50,
            retry_configs=torch.tensor(np.asarray(seeds)),
            joint_limits=lim,
            early_stopping_any_converged=True,
            pos_tolerance=THRESHOLD / 10,
            rot_tolerance=THRESHOLD / 10,
        )

    def solve(s, T):
        target = pk.Transform3d(matrix=torch.tensor(T, dtype=torch.float64))
        sol = s.solve(target)
        ok = sol.converged.numpy()  # (N, seeds)
        k = np.argmax(ok, axis=1)
        q = sol.solutions.numpy()[np.arange(len(T)), k]
        return np.where(ok.any(1)[:, None], q, np.nan)

    note = (
        f"PseudoInverseIK, batched, 50 iterations, tolerance {THRESHOLD / 10:g}, "
        f"{torch.get_num_threads()} torch thread(s)"
    )
    s1, s8 = solver([q_seed]), solver(seeds8)
    b.add(
        "iterative, one seed",
        "pytorch_kinematics",
        note,
        "path",
        T_path,
        lambda: solve(s1, T_path),
        seeds="1",
    )
    b.add(
        "iterative, 8 seeds",
        "pytorch_kinematics",
        note,
        "random",
        T_rand,
        lambda: solve(s8, T_rand),
        seeds="8",
    )


def _ur_analytic_rows(b: _Bench, T_path, q_seed, T_rand, ref):
    import ur_analytic_ik

    ur = ur_analytic_ik.ur5e

    def all_solutions(T):
        out = np.full((len(T), 8, 6), np.nan)
        for k, Tk in enumerate(T):
            for j, q in enumerate(ur.inverse_kinematics(np.ascontiguousarray(Tk))[:8]):
                out[k, j] = q
        return out

    def closest(T):
        out = np.full((len(T), 6), np.nan)
        for k, Tk in enumerate(T):
            sols = ur.inverse_kinematics_closest(np.ascontiguousarray(Tk), *q_seed)
            if sols:
                out[k] = sols[0]
        return out

    for name, T in (("path", T_path), ("random", T_rand)):
        b.add(
            "closed form, all solutions",
            "ur-analytic-ik",
            "inverse_kinematics (C++), Python loop over targets",
            name,
            T,
            lambda T=T: all_solutions(T),
            seeds="—",
            ref=ref[("all", name)],
        )
    for name, T in (("path", T_path), ("random", T_rand)):
        b.add(
            "closed form + selection",
            "ur-analytic-ik",
            "inverse_kinematics_closest to the seed (C++; no joint limits), Python loop",
            name,
            T,
            lambda T=T: closest(T),
            seeds="1 (q_ref)",
            ref=(ref[("all", name)], ref[("closest", name)]),
        )


def _jaik_rows(b: _Bench, dh, T_path, T_rand, ref):
    import jaik
    import jax
    import jax.numpy as jnp

    bench._require_jaik_ur5e(dh)
    _, ik_full, _ = jaik.make_robot("UR5e", format="T")
    solve = jax.jit(jax.vmap(ik_full))

    for name, T in (("path", T_path), ("random", T_rand)):
        T_j = jnp.asarray(T)

        def to_q(out):
            Q, valid = (np.asarray(x) for x in out)  # (N, 6, 8), (N, 8)
            return np.where(valid[:, :, None], np.swapaxes(Q, 1, 2), np.nan)

        b.add(
            "closed form, all solutions",
            "jaik",
            "ik_full: generated closed form, jit(vmap)",
            name,
            T,
            lambda T_j=T_j: jax.block_until_ready(solve(T_j)),
            seeds="—",
            compile_fn=True,
            to_q=to_q,
            ref=ref[("all", name)],
        )


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------


def run(
    quick: bool = False,
    peers=("rtb", "optik", "pytorch_kinematics", "ur-analytic-ik", "jaik"),
    log=print,
) -> list[dict]:
    """Every row (dicts: group, library, method, targets, n, seeds, status, run_ms,
    per_target_us, compile_s, converged_pct, max errors, check/agree_pct). Peers that are not
    installed get a row with ``status = "skipped"`` and why. float64 (``jax_enable_x64``, set
    by the entry point)."""
    import jaxkin as jk
    from jaxkin import inverse as jik

    _common.require_x64("jaxkin.studies.bench_ik.run")

    robot = jk.ur5e()
    dh = bench.dh_table(robot)
    limits = np.stack([np.asarray(robot.q_min), np.asarray(robot.q_max)], -1)  # (6, 2)
    T_path = painting_targets()
    q_seed = seed_for_path(np.asarray(jik.ik_path(robot, T_path, mode="pose").q)[0])
    _, T_rand = random_targets(robot, N_RANDOM[quick])
    n_iter = N_RANDOM_ITER[quick]
    seeds8 = random_seeds()
    b = _Bench(dh, quick, log)
    ref = _jaxkin_rows(b, robot, T_path, q_seed, T_rand, seeds8, n_iter)
    calls = {
        "ur-analytic-ik": lambda: _ur_analytic_rows(b, T_path, q_seed, T_rand, ref),
        "jaik": lambda: _jaik_rows(b, dh, T_path, T_rand, ref),
        "rtb": lambda: _rtb_rows(b, dh, limits, T_path, q_seed, T_rand[:n_iter], seeds8),
        "optik": lambda: _optik_rows(b, dh, limits, T_path, q_seed, T_rand[:n_iter], seeds8),
        "pytorch_kinematics": lambda: _pk_rows(
            b, dh, limits, T_path, q_seed, T_rand[:n_iter], seeds8
        ),
    }
    for name in peers:
        try:
            calls[name]()
        except Exception as exc:  # a peer that is missing or fails must not sink the benchmark
            b.skip(name, f"{type(exc).__name__}: {exc}".splitlines()[0])
    return b.rows


def targets(rows: list[dict]) -> list[dict]:
    """Which of jaxkin's IK performance targets the rows meet."""

    def row(group, method_start, targets_):
        return next(
            (
                r
                for r in rows
                if r["library"] == "jaxkin"
                and r.get("group") == group
                and r.get("targets") == targets_
                and r["method"].startswith(method_start)
                and r.get("status") == "timed"
            ),
            None,
        )

    out = []
    checks = [
        (
            "ik_path, full pose, 301 via-points",
            row("closed form + selection", "ik_path", "path"),
            "run_ms",
            TARGETS["path_ms"],
            "ms",
        ),
        (
            "closed form, all 8 branches, 301 poses",
            row("closed form, all solutions", "ik_analytic", "path"),
            "run_ms",
            TARGETS["analytic_ms"],
            "ms",
        ),
    ]
    r = row("closed form + selection", "ik:", "random")
    if r is not None and r["n"] == 10_000:
        checks.append(
            (
                "10 000 random targets, closed-form seed + LM",
                r,
                "run_ms",
                TARGETS["random_ms"],
                "ms",
            )
        )
    for name, r, key, limit, unit in checks:
        if r is not None:
            out.append(
                dict(
                    target=f"{name}: ≤ {limit:g} {unit}", got=r[key], unit=unit, met=r[key] <= limit
                )
            )
    compiles = [r["compile_s"] for r in rows if r["library"] == "jaxkin" and "compile_s" in r]
    if compiles:
        worst = max(compiles)
        out.append(
            dict(
                target=f"compile time of every jaxkin row: ≤ {TARGETS['compile_s']:g} s",
                got=worst,
                unit="s",
                met=worst <= TARGETS["compile_s"],
            )
        )
    return out


RULES = {
    "targets": "the painting path (301 poses, tool = flange) and FK of random configurations "
    "in half the joint range (seed 0), the same for every solver",
    "criterion": f"position ≤ {_e(THRESHOLD)} m and rotation ≤ {_e(THRESHOLD)} rad by one NumPy "
    f"FK of the returned joint angles, every row (float32 group: {_e(THRESHOLD_F32)})",
    "seeds": "path: every via-point from one seed (the path's first configuration rounded to "
    "0.1 rad); random: the same 8 seed configurations for every target (seed 1)",
    "check": f"closed forms: solution sets equal jaxkin's within {_e(CHECK_RAD)} rad, else "
    "'disagrees' and not timed; iterative solvers: the criterion",
    "timing": "minimum over warm calls (the first is a warm-up); jaxkin compile = first call "
    "minus a warm one",
    "groups": GROUPS,
}


def record(quick: bool, argv: list[str], log=print, prog: str = "jaxkin bench") -> dict:
    """The IK benchmark's record: environment, rules, rows, targets (``prog argv``: the
    command that ran it)."""
    env = bench.environment({})
    clock = _common.Stopwatch()
    rows = run(quick, log=log)
    for name in (
        "jax",
        "jaxlib",
        "roboticstoolbox-python",
        "optik-py",
        "pytorch-kinematics",
        "torch",
        "ur_analytic_ik",
        "jaik",
    ):
        env["versions"][name] = _common.dist_version(name)
    return dict(
        record="bench_ik",
        command=" ".join([prog, *(a for a in argv if a != "--in-process")]),
        quick=quick,
        environment=_common.finish_environment(env),
        rules=dict(RULES, threads=env["threads"]["policy"]),
        rows=rows,
        targets=targets(rows),
        wall_s=clock.wall_s,
    )


def main(argv: list[str] | None = None) -> int:
    """``python experiments/bench_ik.py [--quick] [--out DIR] [--cores 1|all]``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer targets and repeats")
    parser.add_argument("--out", type=Path, help="record folder (default benchmarks/, results/)")
    parser.add_argument("--cores", choices=("1", "all"), default="1")
    parser.add_argument("--cpu", type=int)
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not args.in_process:
        return bench.pinned_child(argv, "jaxkin.studies.bench_ik", args.cores, args.cpu)
    bench.apply_pin()
    _common.enable_x64()
    out = (args.out or (Path("results") if args.quick else bench.RECORDS)) / "bench_ik.json"
    rec = record(
        args.quick,
        argv,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        prog="python experiments/bench_ik.py",
    )
    _common.write_json(out, rec)
    from jaxkin.studies import tables

    print(tables.render("bench-ik", {"bench_ik": rec}))
    print(f"\nwrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
