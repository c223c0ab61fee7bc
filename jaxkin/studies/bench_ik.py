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
    "analytic_ms": 0.3,  # closed form, all 8 branches, 301 poses
    "random_ms": 50.0,  # 10 000 random targets, closed-form seed + LM
    "compile_s": 2.0,
    "lm_alone_pct": 99.9,  # LM alone from random seeds with restarts, each arm
    "lm_alone_us": 50.0,  # … per target
}
# LM alone: no closed form, one uniform seed per target, restarts of the failing targets
LM_ALONE_ARMS = ("ur5e", "panda", "xarm7")
N_LM_ALONE = {False: 10_000, True: 1_000}  # reachable targets per arm
N_UNREACHABLE = {False: 1_000, True: 200}
LM_ALONE_RESTARTS = 30
LM_ALONE_CONFIG = dict(max_iters=100, lambda_init=0.1, axis_switch=0.1)  # IKConfig fields
LM_ALONE = "LM alone, random seeds"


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
    LM_ALONE: "no closed form: FK of uniform random in-limit configurations of each arm, one "
    "uniform in-limit seed per target, then fresh uniform seeds for the targets that have not "
    f"converged (up to {LM_ALONE_RESTARTS} restarts, a fixed key); unreachable targets: 2.5× the "
    "arm's reach away, must never converge; the three ways to schedule the restarts compared "
    "on the UR5e",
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
        judge=None,
    ):
        """``solve()`` returns the solver's raw output, ``to_q`` maps it to joint angles
        ``(N, 6)`` or ``(N, K, 6)`` (NaN = none); ``ref``: jaxkin's solutions to check against
        (peers only); ``judge(q, T)``: the criterion for another arm (default: the UR5e's NumPy
        FK). Returns the joint angles."""
        row = dict(
            group=group, library=library, method=method, targets=targets, n=len(T), seeds=seeds
        )
        if note:
            row["note"] = note
        try:
            out, first = _common.call_timed(solve, block=False)
            q = to_q(out)
            if judge is None:
                row.update(criterion(self.dh, q, T, threshold))
            else:  # another arm than the UR5e of the DH table
                row.update(judge(q, T))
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


def chain_fk_np(robot, q) -> np.ndarray:
    """Tool poses ``(N, 4, 4)`` of any chain by NumPy products (the independent reference of
    the LM-alone rows): ``T_links[0]·Π (M_i(q_i)·T_links[i])·T_flange_tool`` with
    ``M_i = Rz(q_i)`` (revolute) or ``Tz(q_i)`` (prismatic)."""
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


def chain_criterion(robot, q, T, threshold: float = THRESHOLD) -> dict:
    """:func:`criterion` with :func:`chain_fk_np` (any arm); ``q (N, n)``, NaN = none."""
    q = np.asarray(q, np.float64)
    present = np.all(np.isfinite(q), axis=-1)
    pos, rot = bench.pose_errors(chain_fk_np(robot, np.where(present[:, None], q, 0.0)), T)
    good = present & (pos <= threshold) & (rot <= threshold)
    return dict(
        threshold=threshold,
        converged_pct=100.0 * float(np.mean(good)),
        max_pos_err_m=float(np.max(np.where(good, pos, 0.0), initial=0.0)),
        max_rot_err_rad=float(np.max(np.where(good, rot, 0.0), initial=0.0)),
    )


def seed_box(robot) -> tuple[np.ndarray, np.ndarray]:
    """The box of uniform seeds (the one ``ik``'s restarts draw from): the joint limits, revolute
    joints clipped to ±2π."""
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    rev = np.asarray(robot.revolute)
    return np.where(rev, np.maximum(lo, -2 * math.pi), lo), np.where(
        rev, np.minimum(hi, 2 * math.pi), hi
    )


def lm_alone_targets(robot, n: int, n_far: int, seed: int = 0):
    """``(T (n, 4, 4), q0 (n, n_joints), T_far (n_far, 4, 4), q0_far)``: FK (NumPy) of uniform
    in-limit configurations, uniform seeds from the same box, and unreachable targets — random
    rotations at 2.5× the arm's reach (the sum of its link offsets) from the base."""
    rng = np.random.default_rng(seed)
    lo, hi = seed_box(robot)
    T = chain_fk_np(robot, rng.uniform(lo, hi, (n, len(lo))))
    q0 = rng.uniform(lo, hi, (n + n_far, len(lo)))
    reach = float(np.sum(np.linalg.norm(np.asarray(robot.T_links)[:, :3, 3], axis=-1)))
    A = rng.normal(size=(n_far, 3, 3))
    Q, R = np.linalg.qr(A)
    Q = Q * np.sign(np.diagonal(R, axis1=-2, axis2=-1))[:, None, :]
    Q[np.linalg.det(Q) < 0] *= -1.0
    d = rng.normal(size=(n_far, 3))
    T_far = np.tile(np.eye(4), (n_far, 1, 1))
    T_far[:, :3, :3] = Q
    T_far[:, :3, 3] = 2.5 * reach * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return T, q0[:n], T_far, q0[n:]


def _lm_alone_config():
    from jaxkin import inverse as jik

    return jik.IKConfig(**LM_ALONE_CONFIG)


def masked_rounds(robot, config, rounds: int):
    """Restarts scheduled as whole-batch rounds under one ``jit``: round 0 from the given seeds,
    then ``rounds`` more calls of ``ik`` on the whole batch, the converged targets seeded with
    their solution (they stop after one evaluation), the others with fresh uniform seeds.
    Returns ``solve(T, q0, key) -> (q, converged)``."""
    import jax
    import jax.numpy as jnp

    from jaxkin import inverse as jik

    lo, hi = (jnp.asarray(x) for x in seed_box(robot))

    @jax.jit
    def solve(T, q0, key):
        res = jik.ik(robot, T, q0, config=config)

        def one(r, carry):
            q, conv = carry
            u = jax.random.uniform(jax.random.fold_in(key, r), q.shape, q.dtype)
            new = jik.ik(robot, T, jnp.where(conv[:, None], q, lo + u * (hi - lo)), config=config)
            return jnp.where(conv[:, None], q, new.q), conv | new.converged

        return jax.lax.fori_loop(0, rounds, one, (res.q, res.converged))

    return solve


def compacted_rounds(robot, config, rounds: int):
    """Restarts scheduled on the host: after each round the targets that have not converged are
    gathered, padded to the next power of two (one compile per bucket size) and solved again
    from fresh uniform seeds (NumPy generator ``seed``). Returns
    ``solve(T, q0, seed) -> (q, converged)`` (NumPy)."""
    from jaxkin import inverse as jik

    lo, hi = seed_box(robot)

    def solve(T, q0, seed):
        rng = np.random.default_rng(seed)
        res = jik.ik(robot, T, q0, config=config)
        q, conv = np.array(res.q), np.array(res.converged)
        for _ in range(rounds):
            idx = np.flatnonzero(~conv)
            if not idx.size:
                break
            size = 1 << (int(idx.size) - 1).bit_length()
            take = np.concatenate([idx, np.full(size - idx.size, idx[0])])
            seeds = rng.uniform(lo, hi, (size, len(lo)))
            out = jik.ik(robot, T[take], seeds, config=config)
            q[idx] = np.asarray(out.q)[: idx.size]
            conv[idx] = np.asarray(out.converged)[: idx.size]
        return q, conv

    return solve


def _lm_alone_rows(b: _Bench, quick: bool) -> None:
    """LM alone on each arm of :data:`LM_ALONE_ARMS` (reachable and unreachable targets), and
    the three restart schedules on the UR5e."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import inverse as jik

    config = _lm_alone_config()
    K = LM_ALONE_RESTARTS
    seeds = f"1 + up to {K} restarts"
    method = f"ik(restarts={K}): LM, failing targets re-seeded inside the solve"
    note = ", ".join(f"{k}={v:g}" for k, v in LM_ALONE_CONFIG.items())
    for name in LM_ALONE_ARMS:
        robot = getattr(jk, name)()
        T, q0, T_far, q0_far = lm_alone_targets(robot, N_LM_ALONE[quick], N_UNREACHABLE[quick])
        label = robot.name
        for kind, T_, q0_ in (("random", T, q0), ("unreachable", T_far, q0_far)):
            T_j, q0_j = jnp.asarray(T_), jnp.asarray(q0_)

            def solve(T_j=T_j, q0_j=q0_j, robot=robot):
                res = jik.ik(robot, T_j, q0_j, config=config, restarts=K, key=jax.random.key(0))
                return jax.block_until_ready(res)

            b.add(
                LM_ALONE,
                "jaxkin",
                method,
                f"{kind} ({label})",
                T_,
                solve,
                seeds=seeds,
                compile_fn=True,
                to_q=lambda r: _q_or_nan(r),
                judge=lambda q, T__, robot=robot: chain_criterion(robot, q, T__),
                note=f"IKConfig({note})",
            )
        if name != "ur5e":
            continue
        T_j, q0_j = jnp.asarray(T), jnp.asarray(q0)
        masked = masked_rounds(robot, config, K)
        b.add(
            LM_ALONE,
            "jaxkin",
            f"masked rounds: ik on the whole batch {K} more times under one jit",
            f"random ({label})",
            T,
            lambda f=masked, T_j=T_j, q0_j=q0_j: jax.block_until_ready(
                f(T_j, q0_j, jax.random.key(0))
            ),
            seeds=seeds,
            compile_fn=True,
            to_q=lambda out: np.where(np.asarray(out[1])[:, None], np.asarray(out[0]), np.nan),
            judge=lambda q, T__, robot=robot: chain_criterion(robot, q, T__),
            note=f"IKConfig({note})",
        )
        compacted = compacted_rounds(robot, config, K)
        b.add(
            LM_ALONE,
            "jaxkin",
            f"host compaction: the failing targets in power-of-two buckets, up to {K} rounds",
            f"random ({label})",
            T,
            lambda f=compacted, T=T, q0=q0: f(T, q0, 0),
            seeds=seeds,
            compile_fn=True,
            to_q=lambda out: np.where(out[1][:, None], out[0], np.nan),
            judge=lambda q, T__, robot=robot: chain_criterion(robot, q, T__),
            note=f"IKConfig({note})",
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
    only: str | None = None,
) -> list[dict]:
    """Every row (dicts: group, library, method, targets, n, seeds, status, run_ms,
    per_target_us, compile_s, converged_pct, max errors, check/agree_pct). Peers that are not
    installed get a row with ``status = "skipped"`` and why. float64 (``jax_enable_x64``, set
    by the entry point). ``only="lm-alone"``: the rows of the :data:`LM_ALONE` group alone."""
    import jaxkin as jk
    from jaxkin import inverse as jik

    _common.require_x64("jaxkin.studies.bench_ik.run")

    robot = jk.ur5e()
    dh = bench.dh_table(robot)
    if only == "lm-alone":
        b = _Bench(dh, quick, log)
        _lm_alone_rows(b, quick)
        return b.rows
    limits = np.stack([np.asarray(robot.q_min), np.asarray(robot.q_max)], -1)  # (6, 2)
    T_path = painting_targets()
    q_seed = seed_for_path(np.asarray(jik.ik_path(robot, T_path, mode="pose").q)[0])
    _, T_rand = random_targets(robot, N_RANDOM[quick])
    n_iter = N_RANDOM_ITER[quick]
    seeds8 = random_seeds()
    b = _Bench(dh, quick, log)
    ref = _jaxkin_rows(b, robot, T_path, q_seed, T_rand, seeds8, n_iter)
    _lm_alone_rows(b, quick)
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
    for r in rows:  # LM alone, per arm
        if not (
            r.get("group") == LM_ALONE
            and r["method"].startswith("ik(")
            and r.get("status") == "timed"
            and r["n"] in (N_LM_ALONE[False], N_UNREACHABLE[False])
        ):
            continue
        kind, arm = r["targets"].rstrip(")").split(" (")
        if kind == "random":
            pct, us = TARGETS["lm_alone_pct"], TARGETS["lm_alone_us"]
            label = f"LM alone, {arm}, random targets"
            checks.append((f"{label}, converged", r, "converged_pct", pct, "%"))
            checks.append((label, r, "per_target_us", us, "µs/target"))
        else:
            out.append(
                dict(
                    target=f"LM alone, {arm}, unreachable targets: 0 % converged",
                    got=r["converged_pct"],
                    unit="%",
                    met=r["converged_pct"] == 0.0,
                )
            )
    for name, r, key, limit, unit in checks:
        if r is None:
            continue
        if unit == "%":  # a share that must reach its target
            out.append(
                dict(target=f"{name}: ≥ {limit:g} %", got=r[key], unit=unit, met=r[key] >= limit)
            )
            continue
        out.append(
            dict(target=f"{name}: ≤ {limit:g} {unit}", got=r[key], unit=unit, met=r[key] <= limit)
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


def merge(rec: dict, rows: list[dict], argv: list[str], env: dict, prog: str) -> dict:
    """``rec`` (a committed record) with its :data:`LM_ALONE` rows replaced by ``rows``, its
    groups and targets brought up to date, and the partial run's command and environment under
    ``partial_runs`` (the record's own environment stays that of the full run)."""
    rec = dict(rec)
    rec["rows"] = [r for r in rec["rows"] if r.get("group") != LM_ALONE] + rows
    rec["rules"] = dict(rec["rules"], groups=GROUPS)
    rec["targets"] = targets(rec["rows"])
    runs = [p for p in rec.get("partial_runs", []) if p.get("group") != LM_ALONE]
    command = " ".join([prog, *(a for a in argv if a != "--in-process")])
    rec["partial_runs"] = runs + [dict(group=LM_ALONE, command=command, environment=env)]
    return rec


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
    """``python experiments/bench_ik.py [--quick] [--out DIR] [--cores 1|all] [--only lm-alone]``
    (``--only``: those rows alone, merged into the record already in the folder)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer targets and repeats")
    parser.add_argument("--out", type=Path, help="record folder (default benchmarks/, results/)")
    parser.add_argument("--cores", choices=("1", "all"), default="1")
    parser.add_argument("--cpu", type=int)
    parser.add_argument(
        "--only",
        choices=("lm-alone",),
        help="run only these rows and merge them into the existing record",
    )
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not args.in_process:
        return bench.pinned_child(argv, "jaxkin.studies.bench_ik", args.cores, args.cpu)
    bench.apply_pin()
    _common.enable_x64()
    out = (args.out or (Path("results") if args.quick else bench.RECORDS)) / "bench_ik.json"
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    prog = "python experiments/bench_ik.py"
    if args.only:
        if not out.exists():
            raise SystemExit(f"--only needs an existing record to merge into: {out} is missing")
        env = bench.environment({})
        rows = run(args.quick, log=log, only=args.only)
        env["versions"]["jax"] = _common.dist_version("jax")
        import json

        old = json.loads(out.read_text())
        rec = merge(old, rows, argv, _common.finish_environment(env), prog)
    else:
        rec = record(args.quick, argv, log=log, prog=prog)
    _common.write_json(out, rec)
    from jaxkin.studies import tables

    print(tables.render("bench-ik", {"bench_ik": rec}))
    print(f"\nwrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
