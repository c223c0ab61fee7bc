"""``jaxkin place --speeds`` / ``--times``: is there a feasible placement at each conveyor speed
or painting time? A random search over placements, one compiled function for every speed."""

from __future__ import annotations

import numpy as np

from jaxkin.studies import _common


def speed_study(args) -> dict:
    """For each conveyor speed (or, with ``--times``, each painting time T), the share of
    random placements (base x, y, z, stand-off and the door offset around ``−v·T/2``) that are
    feasible, and the best one's metrics.

    The scene's speed is a pytree leaf, so one compiled function (vmapped over speed and
    candidate) serves every speed. A speed with no feasible sample is *probably* infeasible (a
    random search, not a proof); the largest speed with one is a lower bound of the limit.
    """
    import jax
    import jax.numpy as jnp

    from jaxkin.painting import placement as pl
    from jaxkin.painting import scene as sc
    from jaxkin.studies.place import _z_dict

    scene = sc.load_scene_file(args.config) if args.config else sc.default_scene()
    robot = sc.robot_for(scene)
    branch = pl.DEFAULT_BRANCH if args.branch is None else int(args.branch)
    lo, hi = pl.bounds(scene)
    rng = np.random.default_rng(1)
    n = int(args.candidates)
    u = rng.uniform(size=(n, pl.N_VARS))

    def one(v, u_row):
        sc_v = scene.replace(conveyor_speed=v)
        z = jnp.asarray(lo) + (jnp.asarray(hi) - jnp.asarray(lo)) * u_row
        x0 = -scene.direction * v * scene.T / 2 + (u_row[4] - 0.5) * 0.9
        z = z.at[3].set(0.0).at[4].set(x0).at[6].set(0.0)
        m = pl.metrics(robot, sc_v, z, branch, implicit=False)
        return z, m["feasible"], m["manipulability"], m["peak_velocity"], m["margins"]

    fn = jax.jit(jax.vmap(one, in_axes=(None, 0)))
    if args.times:
        # T fixes the number of via-points (a static shape): one compilation per time
        cfg = sc.default_config() if not args.config else None
        if cfg is None:
            raise ValueError("--times works with the default scene only")
        values = args.times
    else:
        values = args.speeds
    rows = []
    for v in values:
        clock = _common.Stopwatch()
        if args.times:
            cfg["timing"]["T_s"] = float(v)
            scene = sc.scene_from_dict(cfg)
            fn = jax.jit(jax.vmap(one, in_axes=(None, 0)))
            speed = float(scene.conveyor_speed)
        else:
            speed = float(v)
        z, feas, man, vel, mar = (np.asarray(x) for x in fn(jnp.asarray(speed), u))
        key = "T" if args.times else "speed"
        row = {key: float(v), "feasible_share": float(feas.mean()), "seconds": 0.0}
        if feas.any():
            score = np.where(feas, -man + vel, np.inf)
            k = int(np.argmin(score))
            row.update(z=_z_dict(z[k], pl.VARIABLES), manipulability=float(man[k]),
                       peak_velocity=float(vel[k]))  # fmt: skip
        else:
            worst = np.min(mar, axis=0)
            row["best_margins"] = dict(zip(pl.MARGINS, np.max(mar, axis=0).tolist(), strict=True))
            row["limiting"] = pl.MARGINS[int(np.argmax(np.mean(mar < 0, axis=0)))]
            del worst
        row["seconds"] = clock.wall_s
        rows.append(row)
        print(f"{key} {v:.3f}: {100 * row['feasible_share']:.2f} % of {n} feasible")
    ok = [r[key] for r in rows if r["feasible_share"] > 0]
    out = dict(candidates=n, rows=rows, branch=branch)
    if args.times:
        out.update(speed=float(scene.conveyor_speed), shortest_feasible_T=min(ok) if ok else None)
        out["note"] = "random search (an upper bound of the shortest painting time)"
    else:
        out.update(T=scene.T, fastest_feasible_speed=max(ok) if ok else None)
        out["note"] = "random search (a lower bound of the speed limit)"
    return out
