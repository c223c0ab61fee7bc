"""Matplotlib figures of the placement study (``jaxkin place``), drawn from its result dict."""

from __future__ import annotations

import os

import numpy as np

from jaxkin.studies._common import pyplot
from jaxkin.studies._io import save_figure


def placement_figures(res: dict, fig_dir: str) -> list[str]:
    """Draw the placement study's figures into ``fig_dir`` from its result dict
    (:func:`jaxkin.studies.place.compute`): convergence, sweep heatmaps with the optimiser's path
    (when the sweep ran) and the Pareto front (when it ran). Returns the written paths."""
    plt = pyplot()
    os.makedirs(fig_dir, exist_ok=True)
    paths = []
    # convergence
    hist = res["_history"]  # (steps, S)
    fig, ax = plt.subplots(figsize=(5.5, 3.4), dpi=110)
    for s in range(hist.shape[1]):
        ax.plot(hist[:, s], lw=1.2, label="seed start" if s == 0 else None)
    ax.axhline(res["seed"]["objective"], color="k", ls=":", lw=1, label="seed (exact)")
    if "sweep" in res:
        ax.axhline(res["sweep"]["best"]["objective"], color="r", ls="--", lw=1,
                   label="best grid cell (exact)")  # fmt: skip
    ax.set_xlabel("Adam step")
    ax.set_ylabel("smooth objective")
    lo = np.nanmin(hist[np.isfinite(hist)])
    ax.set_ylim(lo - 0.05, max(0.6, res["seed"]["objective"] + 0.1))
    ax.set_title(f"placement optimiser: {hist.shape[1]} starts")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = os.path.join(fig_dir, "placement_convergence.png")
    save_figure(fig, p)
    plt.close(fig)
    paths.append(p)

    if "_sweep" in res:
        sw = res["_sweep"]
        shape = tuple(res["sweep"]["grid_shape"])
        Z = sw["Z"].reshape(shape + (-1,))
        man = sw["manipulability"].reshape(shape)
        vel = sw["peak_velocity"].reshape(shape)
        feas = sw["feasible"].reshape(shape)
        xs, ys = Z[:, 0, 0, 0, 0], Z[0, :, 0, 0, 1]
        zs = Z[0, 0, :, 0, 2]
        best = res["optimiser"]["best"]["z"]
        k_s = int(np.argmin(np.abs(Z[0, 0, 0, :, 5] - best["standoff"])))
        kb = int(np.argmin(np.abs(zs - best["z"])))
        k_z = sorted({max(kb - 2, 0), kb, min(kb + 2, len(zs) - 1)})
        path = res["_path"][:, res["optimiser"]["best_start"], :]  # (steps, 7)
        fig, axes = plt.subplots(2, len(k_z), figsize=(3.6 * len(k_z), 6.4), dpi=110,
                                 squeeze=False)  # fmt: skip
        for col, kz in enumerate(k_z):
            for row, (data, label, cmap) in enumerate(
                [(man, "manipulability margin", "viridis"), (vel, "peak |q̇|/q̇max", "magma_r")]
            ):
                ax = axes[row, col]
                d = np.where(feas[:, :, kz, k_s], data[:, :, kz, k_s], np.nan)
                im = ax.pcolormesh(xs, ys, d.T, cmap=cmap, shading="nearest")
                fig.colorbar(im, ax=ax, shrink=0.8, label=label)
                ax.plot(path[:, 0], path[:, 1], "w-", lw=1.2)
                ax.plot(path[0, 0], path[0, 1], "wo", ms=4)
                ax.plot(best["x"], best["y"], "r*", ms=10)
                ax.plot(res["seed"]["z"]["x"], res["seed"]["z"]["y"], "cs", ms=5)
                ax.set_title(f"base z = {zs[kz]:+.2f} m, stand-off {Z[0, 0, 0, k_s, 5]:.3f} m",
                             fontsize=8)  # fmt: skip
                ax.set_xlabel("base x [m]")
                ax.set_ylabel("base y [m]")
        fig.suptitle(
            "sweep (blank = infeasible); white: optimiser path of the best start, "
            "red star: optimum, cyan: seed",
            fontsize=8,
        )
        fig.tight_layout()
        p = os.path.join(fig_dir, "placement_heatmaps.png")
        save_figure(fig, p)
        plt.close(fig)
        paths.append(p)

    if "pareto" in res:
        fig, ax = plt.subplots(figsize=(5, 3.6), dpi=110)
        if "_sweep" in res:
            sw = res["_sweep"]
            f = sw["feasible"]
            ax.scatter(sw["peak_velocity"][f], sw["manipulability"][f], s=1, c="0.8",
                       label="feasible grid cells", rasterized=True)  # fmt: skip
        fr = [r for r in res["pareto"]["front"] if r["feasible"]]
        ax.plot([r["peak_velocity"] for r in fr], [r["manipulability"] for r in fr], "o-",
                color="C0", label="optimiser, weights swept")  # fmt: skip
        ax.plot(res["seed"]["peak_velocity"], res["seed"]["manipulability"], "ks", label="seed")
        b = res["optimiser"]["best"]
        ax.plot(b["peak_velocity"], b["manipulability"], "r*", ms=10, label="optimum (w=1:1)")
        ax.set_xlabel("peak joint-velocity ratio (lower is better)")
        ax.set_ylabel("manipulability margin (higher is better)")
        ax.legend(fontsize=7)
        ax.set_title("trade-off: singularity margin vs joint speed", fontsize=9)
        fig.tight_layout()
        p = os.path.join(fig_dir, "placement_pareto.png")
        save_figure(fig, p)
        plt.close(fig)
        paths.append(p)
    return paths
