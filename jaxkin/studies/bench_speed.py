"""``python -m jaxkin.studies.bench_speed``: the speed-and-scale targets, measured in one run.

Each row is one piece of work with its target, jaxkin's time and, where a peer does the same
work, the peer's time on the same inputs in the same run:

* **closed form** — every closed-form solution (8 branches) of the 301 poses of the painting
  path (:func:`jaxkin.studies.bench_ik.painting_targets`, float64): one warm call of
  ``jax.jit(jk.ik_analytic)`` (validity by the FK round trip included), beside jaik's
  generated closed form (``jit(vmap(ik_full))``) and ur-analytic-ik (C++, a Python loop over
  the targets). Every peer's solution sets are checked against jaxkin's
  (:func:`jaxkin.studies.bench_ik.same_solutions`, 1e-6 rad) before it is timed.
* **FK dispatch** — one call of ``jax.jit(jk.fk)`` on 301 UR5e configurations, the call's
  dispatch included: the median (the target) and the minimum over ``CALLS`` calls, beside
  jaik's ``jit(vmap(fk))`` and NumPy's batched DH products; each checked against jaxkin's
  poses (1e-9); the same FK with the arm fixed (``functools.partial(jk.fk, robot)``: its
  arrays are constants of the program instead of arguments of every call); and the dispatch
  floor, a jitted ``x + 1`` on the same array.
* **synchronous dispatch** — the closed-form and FK rows again, peers included, in a child
  process whose CPU client runs each call on the calling thread
  (``jax_cpu_enable_async_dispatch=False``, :func:`sync_rows`): JAX's default hands every call
  to a dispatch thread, which costs tens of µs on a call this small. A caller that makes
  single small calls and waits on each can choose it (before JAX's first computation).
* **inverse dynamics** — ``jk.inverse_dynamics`` on 30 100 UR5e configurations (float64, 2 kg
  payload) beside the same recursion written with stacked arrays and prefix sums (the
  implementation it replaced; the tests keep it as their second implementation), per
  configuration, with their largest difference.
* **placement sweep** — the exhaustive sweep of ``jaxkin place``: the default grid of 10⁵
  candidate placements (40 × 25 × 10 × 10 over base x, y, z and stand-off), every metric of
  every candidate over its 301 via-points (closed-form path, spline velocities, inverse
  dynamics, link clearance), on every local device in chunks
  (:func:`jaxkin.painting.optimiser.sweep`); the compilation (one chunk) apart. No peer does
  this work.
* **paint cold start** — the whole ``jaxkin paint`` command (default scene, figures and
  animation) in a subprocess: with a new, empty compilation cache (a fresh install) and again
  with the cache that run filled (:func:`run_paint`).
* **test suite** — ``python -m pytest -q`` in a subprocess, wall time (only with ``--suite``:
  it takes minutes).

Thread budget: the closed-form and FK rows are single calls on 301 items, which every library
here runs on one thread; the sweep, the paint command and the suite use the machine's cores (the
record's environment says how many). The record is ``benchmarks/bench_speed.json``;
``python -m jaxkin.studies.tables`` renders it into ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jaxkin.studies import _common, bench, bench_ik

RECORD = "bench_speed"
CALLS = 2_000  # calls per timed single-call row (the median and the minimum are reported)
#: the targets, in the rows' units
TARGETS = dict(
    closed_form_ms=0.25,  # jaik's generated code: 0.23 ms
    fk_dispatch_us=30.0,
    sweep_s=30.0,
    paint_cold_s=10.0,
    suite_s=240.0,
)
ROOT = Path(__file__).resolve().parents[2]


def _calls(fn, n: int) -> dict:
    """``fn()`` once (the warm-up), then ``n`` timed calls: median and minimum [µs]."""
    fn()
    t = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        fn()
        t[k] = time.perf_counter() - t0
    return dict(median_us=float(np.median(t) * 1e6), min_us=float(t.min() * 1e6), calls=n)


def closed_form_rows(calls: int, log=print) -> list[dict]:
    """The closed-form row: jaxkin, jaik, ur-analytic-ik on the 301 painting poses."""
    import jax

    import jaxkin as jk

    robot = jk.ur5e()
    T = bench_ik.painting_targets()
    Tj = jax.device_put(T)
    solve = jax.jit(jk.ik_analytic)
    t0 = time.perf_counter()
    q, valid = jax.block_until_ready(solve(robot, Tj))
    compile_s = time.perf_counter() - t0
    ref = np.where(np.asarray(valid)[..., None], np.asarray(q), np.nan)
    rows = [
        dict(
            library="jaxkin",
            how="jax.jit(jk.ik_analytic): 8 branches + FK round-trip validity",
            compile_s=compile_s,
            **_calls(lambda: jax.block_until_ready(solve(robot, Tj)), calls),
        )
    ]

    def peer(library, how, make):
        try:
            fn, to_q = make()
            agrees = bool(np.all(bench_ik.same_solutions(to_q(fn()), ref)))
            row = dict(library=library, how=how, check="agrees" if agrees else "disagrees")
            if agrees:
                row.update(_calls(fn, calls if library != "ur-analytic-ik" else calls // 10))
        except Exception as exc:  # a peer that is not installed or fails is recorded, not fatal
            row = dict(library=library, how=how, skipped=f"{type(exc).__name__}: {exc}")
        log(f"  closed form: {row}")
        rows.append(row)

    def jaik_solver():
        import jaik

        bench._require_jaik_ur5e(bench.dh_table(robot))
        f = jax.jit(jax.vmap(jaik.make_robot("UR5e", format="T")[1]))
        jax.block_until_ready(f(Tj))

        def to_q(out):
            Q, ok = (np.asarray(x) for x in out)  # (N, 6, 8), (N, 8)
            return np.where(ok[:, :, None], np.swapaxes(Q, 1, 2), np.nan)

        return (lambda: jax.block_until_ready(f(Tj))), to_q

    def ur_solver():
        import ur_analytic_ik

        ur = ur_analytic_ik.ur5e
        Tc = [np.ascontiguousarray(Tk) for Tk in T]

        def solve_all():
            return [ur.inverse_kinematics(Tk)[:8] for Tk in Tc]

        def to_q(out):
            Q = np.full((len(T), 8, 6), np.nan)
            for k, sols in enumerate(out):
                for j, s in enumerate(sols):
                    Q[k, j] = s
            return Q

        return solve_all, to_q

    peer("jaik", "ik_full: generated closed form, jit(vmap)", jaik_solver)
    peer("ur-analytic-ik", "inverse_kinematics (C++), Python loop over targets", ur_solver)
    return rows


def fk_rows(calls: int, log=print) -> list[dict]:
    """The FK-dispatch row: one call on 301 configurations, jaxkin, jaik, NumPy."""
    import jax

    import jaxkin as jk

    robot = jk.ur5e()
    dh = bench.dh_table(robot)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (301, 6))
    qj = jax.device_put(q)
    fk = jax.jit(jk.fk)
    ref = np.asarray(fk(robot, qj))
    fixed = jax.jit(functools.partial(jk.fk, robot))  # the arm's arrays constants of the program
    rows = [
        dict(
            library="jaxkin",
            how="jax.jit(jk.fk)(robot, q)",
            **_calls(lambda: fk(robot, qj).block_until_ready(), calls),
        )
    ]

    def peer(library, how, make):
        try:
            fn = make()
            err = float(np.max(np.abs(np.asarray(fn()) - ref)))
            row = dict(library=library, how=how, check_max_abs=err)
            if err <= 1e-9:
                row.update(_calls(fn, calls))
        except Exception as exc:
            row = dict(library=library, how=how, skipped=f"{type(exc).__name__}: {exc}")
        log(f"  fk: {row}")
        rows.append(row)

    def jaik_fk():
        import jaik

        bench._require_jaik_ur5e(dh)
        f = jax.jit(jax.vmap(jaik.make_robot("UR5e", format="T")[0]))
        return lambda: f(qj).block_until_ready()

    peer("jaxkin, arm fixed", "jax.jit(functools.partial(jk.fk, robot))(q)",
         lambda: lambda: fixed(qj).block_until_ready())  # fmt: skip
    peer("jaik", "generated closed form, jit(vmap)", jaik_fk)
    peer("NumPy", "batched 4×4 DH products", lambda: lambda: bench.numpy_fk(dh, q))
    floor = jax.jit(lambda x: x + 1.0)  # no FK: what one call of any jitted function costs
    rows.append(dict(library="JAX", how="dispatch floor: jax.jit(lambda x: x + 1)(q)",
                     **_calls(lambda: floor(qj).block_until_ready(), calls)))  # fmt: skip
    log(f"  fk: {rows[-1]}")
    return rows


ASYNC_FLAG = "jax_cpu_enable_async_dispatch"
_SYNC_CHILD = """
import json, sys
import jax
jax.config.update({flag!r}, False)
from jaxkin.studies import _common, bench_speed
_common.enable_x64()
log = lambda *a: print(*a, file=sys.stderr)
out = {{k: getattr(bench_speed, k + "_rows")({calls}, log=log) for k in {rows!r}}}
out["async_dispatch"] = bool(jax.config.read({flag!r}))
print(json.dumps(out))
"""


def sync_rows(calls: int, rows=("closed_form", "fk"), root: Path = ROOT) -> dict:
    """:func:`closed_form_rows` and :func:`fk_rows` (``rows``) in a child process with
    synchronous CPU dispatch (``jax_cpu_enable_async_dispatch=False``: read once, when the CPU
    client is created, hence the child): ``{row: [rows], "async_dispatch": False}``."""
    code = _SYNC_CHILD.format(flag=ASYNC_FLAG, calls=int(calls), rows=tuple(rows))
    env = dict(os.environ, PYTHONPATH=str(root))
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True,
                          text=True)  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError(f"the synchronous-dispatch child failed ({proc.returncode}):\n"
                           f"{proc.stderr[-4000:]}")  # fmt: skip
    return json.loads(proc.stdout.strip().splitlines()[-1])


def dynamics_rows(n: int = 30_100, log=print) -> list[dict]:
    """Inverse dynamics of ``n`` UR5e configurations (float64, 2 kg payload): the unrolled
    struct-of-arrays recursion every caller gets, beside the same sums with stacked
    ``(..., n, 3)`` arrays and prefix sums (the implementation it replaced, kept as the tests'
    reference): the minimum over warm calls, per configuration [ns], and their agreement."""
    import jax

    import jaxkin as jk
    from jaxkin import dynamics

    robot = jk.ur5e(payload_mass=2.0)
    rng = np.random.default_rng(0)
    q, qd, qdd = (jax.device_put(rng.uniform(-2.0, 2.0, (n, 6))) for _ in range(3))
    g = jax.device_put(np.broadcast_to([0.0, 0.0, 9.81], (n, 3)).copy())
    rows, outs = [], {}
    for how, fn in (
        ("jk.inverse_dynamics: struct of arrays, unrolled over the joints", dynamics._rnea),
        ("stacked (n, 3) arrays, prefix sums (the tests' reference)", dynamics._rnea_reference),
    ):
        f = jax.jit(fn)
        outs[how] = np.asarray(f(robot, q, qd, qdd, g))
        t = _common.best_of(lambda f=f: f(robot, q, qd, qdd, g), budget_s=2.0)
        rows.append(dict(library="jaxkin", how=how, n=n, ns_per_config=t.run_s / n * 1e9))
    a, b = outs.values()
    rows[1]["max_abs_diff_nm"] = float(np.max(np.abs(a - b)))
    log(f"  dynamics: {rows}")
    return rows


def sweep_row(log=print) -> dict:
    """The placement sweep of ``jaxkin place`` (default scene and grid), compile apart."""
    import jax

    from jaxkin import _backend
    from jaxkin.painting import optimiser as po
    from jaxkin.painting import placement as pl
    from jaxkin.painting import scene as sc

    scene = sc.manual_scene(sc.default_scene())
    robot = sc.robot_for(scene)
    Z = po.grid(scene, (40, 25, 10, 10))
    evaluator = po.make_evaluator(robot, scene, pl.DEFAULT_BRANCH)
    chunk = _backend.choice("sweep_chunk")
    devices = jax.local_device_count()
    warm = Z[: chunk * devices]
    _, first = _common.call_timed(lambda: po.sweep(evaluator, warm, chunk_size=chunk))
    out, timed = _common.call_timed(lambda: po.sweep(evaluator, Z, chunk_size=chunk))
    row = dict(
        candidates=len(Z),
        via_points=scene.n_samples,
        chunk=chunk,
        devices=devices,
        first_chunk_s=first.wall_s,
        seconds=timed.wall_s,
        cpu_seconds=timed.cpu_s,
        feasible=int(np.sum(out["feasible"])),
    )
    log(f"  sweep: {row}")
    return row


def run_paint(cache: Path, work: Path, extra=(), root: Path = ROOT) -> dict:
    """One ``jaxkin paint`` of the code at ``root`` in a subprocess (default scene, figures and
    animation, writing into ``work``, compilation cache ``cache``): its wall and CPU seconds
    (children included) and its report's ``timing``."""
    out, figs = work / "out", work / "figures"
    argv = [sys.executable, "-m", "jaxkin.cli", "paint", "--cache-dir", str(cache)]
    argv += ["--out", str(out), "--figures", str(figs), "--quiet", *extra]
    env = dict(os.environ, PYTHONPATH=str(root))
    load_before = _common.load_average()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, cwd=root, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"jaxkin paint failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    report = json.loads((out / "paint" / "paint_report.json").read_text())
    return dict(
        wall_s=wall,
        cpu_s=(cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime),
        load_before=load_before,
        load_after=_common.load_average(),
        timing=report["timing"],
        cache_files=sum(1 for p in cache.rglob("*") if p.is_file()),
    )


def paint_row(log=print) -> dict:
    """``jaxkin paint`` with an empty cache, then with the cache it filled."""
    with tempfile.TemporaryDirectory(prefix="jaxkin-cold-") as tmp:
        cache = Path(tmp) / "cache"
        cache.mkdir()
        cold = run_paint(cache, Path(tmp) / "cold")
        warm = run_paint(cache, Path(tmp) / "warm")
    row = dict(cold=cold, warm=warm)
    log(f"  paint: cold {cold['wall_s']:.1f} s, warm {warm['wall_s']:.1f} s")
    return row


def suite_row(log=print) -> dict:
    """``python -m pytest -q`` (the README's test command) in a subprocess: wall time, CPU
    time (every process of the run), and the seconds the test processes spent in JAX's trace,
    lowering and XLA compilation (summed over the processes, from the suite's
    ``JAXKIN_TEST_COMPILE_LOG``; the tests' own child processes are in the CPU time only)."""
    with tempfile.TemporaryDirectory(prefix="jaxkin-suite-compile-") as logs:
        env = dict(os.environ, JAXKIN_TEST_COMPILE_LOG=logs)
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q"], cwd=ROOT, env=env,
                              capture_output=True, text=True)  # fmt: skip
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        parts = [json.loads(p.read_text()) for p in Path(logs).glob("*.json")]
    lines = proc.stdout.strip().splitlines()
    row = dict(
        seconds=wall,
        cpu_s=(cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime),
        processes=len(parts),
        **{k: sum(p.get(k, 0.0) for p in parts) for k in ("trace_s", "lower_s", "xla_compile_s")},
        exit_code=proc.returncode,
        summary=lines[-1] if lines else "",
    )
    log(f"  suite: {row}")
    return row


def targets(data: dict) -> list[dict]:
    """``[{target, measured, met}]`` for the rows that were measured."""
    out = []

    def add(label, value, target, unit):
        out.append(dict(target=f"{label}: ≤ {target:g} {unit}", measured=value, unit=unit,
                        met=bool(value is not None and value <= target)))  # fmt: skip

    if "closed_form" in data:
        add("closed form, 301 poses × 8 branches, one call (median)",
            data["closed_form"][0]["median_us"] / 1e3, TARGETS["closed_form_ms"], "ms")  # fmt: skip
    if "fk" in data:
        add("FK, one call on 301 configurations (median, dispatch included)",
            data["fk"][0]["median_us"], TARGETS["fk_dispatch_us"], "µs")  # fmt: skip
    if "sync" in data:
        sync = data["sync"]
        if "closed_form" in sync:
            ms = sync["closed_form"][0]["median_us"] / 1e3
            add("closed form, one call (median), synchronous CPU dispatch", ms,
                TARGETS["closed_form_ms"], "ms")  # fmt: skip
        if "fk" in sync:
            add("FK, one call on 301 configurations (median), synchronous CPU dispatch",
                sync["fk"][0]["median_us"], TARGETS["fk_dispatch_us"], "µs")  # fmt: skip
    if "sweep" in data:
        add("placement sweep, 10⁵ candidates × 301 via-points", data["sweep"]["seconds"],
            TARGETS["sweep_s"], "s")  # fmt: skip
    if "paint" in data:
        add("jaxkin paint, empty compilation cache, whole command",
            data["paint"]["cold"]["wall_s"], TARGETS["paint_cold_s"], "s")  # fmt: skip
    if "suite" in data:
        add("test suite, python -m pytest -q", data["suite"]["seconds"], TARGETS["suite_s"], "s")
    return out


ROWS = ("closed_form", "fk", "sync", "dynamics", "sweep", "paint")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxkin.studies.bench_speed",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--rows", nargs="+", choices=ROWS, default=list(ROWS))
    parser.add_argument("--suite", action="store_true", help="also time the test suite")
    parser.add_argument("--calls", type=int, default=CALLS, help="calls per single-call row")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the record (default benchmarks/; results/ for a subset "
                        "of --rows, so that a partial run never replaces the record)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.calls < 10:
        parser.error(f"--calls must be at least 10, got {args.calls}")
    _common.enable_x64()
    env = _common.environment()
    clock = _common.Stopwatch()
    data: dict = {}
    if "closed_form" in args.rows:
        data["closed_form"] = closed_form_rows(args.calls)
    if "fk" in args.rows:
        data["fk"] = fk_rows(args.calls)
    if "sync" in args.rows:
        data["sync"] = sync_rows(args.calls)
    if "dynamics" in args.rows:
        data["dynamics"] = dynamics_rows()
    if "sweep" in args.rows:
        data["sweep"] = sweep_row()
    if "paint" in args.rows:
        data["paint"] = paint_row()
    if args.suite:
        data["suite"] = suite_row()
    data["targets"] = targets(data)
    record = dict(
        record=RECORD,
        command="python -m jaxkin.studies.bench_speed " + " ".join(argv or sys.argv[1:]),
        written_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        wall_s=clock.wall_s,
        data=data,
        environment=_common.finish_environment(env),
    )
    out = args.out or (bench.RECORDS if set(args.rows) == set(ROWS) else Path("results"))
    _common.write_json(out / f"{RECORD}.json", record)
    for t in data["targets"]:
        verdict = "met" if t["met"] else "NOT met"
        print(f"{t['target']}: {t['measured']:.4g} {t['unit']} — {verdict}")
    print(f"wrote {out / f'{RECORD}.json'} ({record['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
