"""Figures 6–9 of the formation paper (specs/platoon-formation.md §7) for Platoon-v0's
``"formation"`` scenario, one column per controller:

* Fig. 6: motion trails X–Y (ISO frame, Y left; lanes dotted);
* Fig. 7: spacings between contiguous vehicles (sorted by X) with the 10 m target and the
  paper's collision threshold L_c = 2 m;
* Fig. 8: longitudinal speeds with the 23 m/s target;
* Fig. 9: yaw rate against longitudinal speed for the lane-changing vehicles, with the
  stability boundary ±0.34 g / v_x.

Input: :class:`FormationTrace` per controller (arrays on the env's time grid), e.g. from
:func:`vehgym.baselines.platoon_formation.rollout_formation`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..baselines.flocking import FlockingParams, yaw_rate_bound

__all__ = [
    "FormationTrace",
    "formation_figures",
    "contiguous_spacings",
    "paper_figures",
    "PAPER_TABLE2",
]


@dataclass
class FormationTrace:
    """One formation run: t (T,) s; X, Y (m), v (m/s), yaw (rad/s) of shape (T, n)."""

    t: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    v: np.ndarray
    yaw: np.ndarray
    names: tuple[str, ...]
    lane_changers: tuple[int, ...]
    lanes: tuple[float, ...] = ()
    v_ref: np.ndarray | None = None


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def contiguous_spacings(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """(T, n−1) centre distances between contiguous vehicles, sorted by X at each instant."""
    order = np.argsort(-X, axis=1)
    Xs = np.take_along_axis(X, order, axis=1)
    Ys = np.take_along_axis(Y, order, axis=1)
    return np.hypot(Xs[:, :-1] - Xs[:, 1:], Ys[:, :-1] - Ys[:, 1:])


def formation_figures(
    traces: dict[str, FormationTrace],
    out_dir: Path,
    params: FlockingParams | None = None,
    L_c: float = 2.0,
) -> dict[str, Path]:
    """Write fig6_trails.png … fig9_yaw_boundary.png into ``out_dir``; returns the paths."""
    plt = _plt()
    p = params or FlockingParams()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(traces)
    ncol = len(names)
    paths: dict[str, Path] = {}

    # Fig. 6: motion trails
    fig, axes = plt.subplots(ncol, 1, figsize=(10, 2.4 * ncol), squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        tr = traces[name]
        for lane in tr.lanes:
            ax.axhline(lane, color="0.7", ls=":", lw=0.8)
        for i, vn in enumerate(tr.names):
            (ln,) = ax.plot(tr.X[:, i], tr.Y[:, i], lw=1.2, label=vn)
            ax.plot(tr.X[0, i], tr.Y[0, i], "o", color=ln.get_color(), ms=4)
            ax.plot(tr.X[-1, i], tr.Y[-1, i], ">", color=ln.get_color(), ms=5)
        ax.set_ylabel("Y [m] (left +)")
        ax.set_title(f"{name}: motion trails (paper Fig. 6; o start, > end)", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("X [m]")
    axes[0, 0].legend(fontsize=7, ncol=len(traces[names[0]].names))
    fig.tight_layout()
    paths["fig6"] = out_dir / "fig6_trails.png"
    fig.savefig(paths["fig6"], dpi=110)
    plt.close(fig)

    # Fig. 7: spacings
    fig, axes = plt.subplots(1, ncol, figsize=(5.5 * ncol, 3.6), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names, strict=True):
        tr = traces[name]
        sp = contiguous_spacings(tr.X, tr.Y)
        for j in range(sp.shape[1]):
            ax.plot(tr.t, sp[:, j], lw=1.1, label=f"pair {j + 1}–{j + 2} (by X)")
        ax.axhline(p.d, color="k", ls="--", lw=0.8, label=f"target {p.d:g} m")
        ax.axhline(L_c, color="r", lw=0.8, label=f"L_c = {L_c:g} m")
        ax.set_title(f"{name}: spacings (Fig. 7), min {sp.min():.2f} m", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("centre distance [m]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    paths["fig7"] = out_dir / "fig7_spacing.png"
    fig.savefig(paths["fig7"], dpi=110)
    plt.close(fig)

    # Fig. 8: speeds
    fig, axes = plt.subplots(1, ncol, figsize=(5.5 * ncol, 3.6), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names, strict=True):
        tr = traces[name]
        for i, vn in enumerate(tr.names):
            (ln,) = ax.plot(tr.t, tr.v[:, i], lw=1.1, label=vn)
            if tr.v_ref is not None:
                ax.plot(tr.t, tr.v_ref[:, i], ":", color=ln.get_color(), lw=0.8)
        ax.axhline(p.v_d, color="k", ls="--", lw=0.8)
        ax.set_title(f"{name}: speeds v_x (Fig. 8; dotted: v_x*)", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("v_x [m/s]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    paths["fig8"] = out_dir / "fig8_speeds.png"
    fig.savefig(paths["fig8"], dpi=110)
    plt.close(fig)

    # Fig. 9: yaw rate vs speed with the stability boundary, lane changers only
    first = traces[names[0]]
    nveh = len(first.lane_changers)
    fig, axes = plt.subplots(
        ncol, nveh, figsize=(3.6 * nveh, 3.0 * ncol), squeeze=False, sharey=True
    )
    vgrid = np.linspace(15.0, 30.0, 200)
    for r, name in enumerate(names):
        tr = traces[name]
        for c, i in enumerate(tr.lane_changers):
            ax = axes[r, c]
            gb = yaw_rate_bound(vgrid, p)
            ax.plot(vgrid, gb, "k--", lw=0.8)
            ax.plot(vgrid, -gb, "k--", lw=0.8)
            ax.plot(tr.v[:, i], tr.yaw[:, i], lw=1.1, color=f"C{i}")
            ax.plot(tr.v[0, i], tr.yaw[0, i], "o", color=f"C{i}", ms=4)
            ratio = float(np.max(np.abs(tr.yaw[:, i]) / yaw_rate_bound(tr.v[:, i], p)))
            ax.set_title(f"{name}: {tr.names[i]}  max |γ|/γ_max = {ratio:.2f}", fontsize=8)
            ax.set_xlabel("v_x [m/s]")
            ax.set_xlim(15.0, 30.0)
            ax.set_xticks([16, 20, 24, 28])
            ax.grid(alpha=0.3)
        axes[r, 0].set_ylabel("γ [rad/s]")
    fig.suptitle("yaw rate vs the stability boundary ±0.34 g/v_x (paper Fig. 9)", fontsize=10)
    fig.tight_layout()
    paths["fig9"] = out_dir / "fig9_yaw_boundary.png"
    fig.savefig(paths["fig9"], dpi=110)
    plt.close(fig)
    return paths


#: Table 2 of the paper (spec §7): CT s, AMSTE m/s, MVS m, DS
PAPER_TABLE2: dict[str, dict[str, float | str]] = {
    "flocking-stable": {"CT": 14.0, "AMSTE": 0.4, "MVS": 6.0, "DS": "stable"},
    "flocking": {"CT": 12.0, "AMSTE": 2.0, "MVS": 5.5, "DS": "unstable"},
}


def paper_figures(out_dir: Path, seed: int = 0, scenario: str = "formation") -> dict[str, dict]:
    """Run ``flocking-stable`` and ``flocking`` on Platoon-v0's formation scenario, write Figs.
    6–9 into ``out_dir`` and return Table 2 (measured next to the paper's) per controller."""
    import gymnasium as gym

    import vehgym  # noqa: F401  (registers the env ids)

    from ..baselines import make
    from ..baselines.flocking import formation_metrics
    from ..baselines.platoon_formation import rollout_formation

    traces: dict[str, FormationTrace] = {}
    table: dict[str, dict] = {}
    labels = {
        "flocking-stable": "Controller I (flocking-stable)",
        "flocking": "Controller II (flocking)",
    }
    for name in ("flocking-stable", "flocking"):
        env = gym.make("Platoon-v0", scenario=scenario)
        env.reset(seed=seed)
        ctrl = make(name, env)
        r = rollout_formation(env, ctrl, seed=seed)
        base: Any = env.unwrapped  # the Platoon-v0 env (its scenario is not typed on gym.Env)
        sc = base.scenario
        lanes = tuple(float(y) - float(sc.target_lane_y) for y in sc.lane_centres)
        env.close()
        m = formation_metrics(r.t, r.X, r.Y, r.v, r.yaw, r.v_ref)
        ratio = (np.abs(r.yaw) / yaw_rate_bound(r.v)).max(axis=0)
        changers = tuple(int(i) for i in np.flatnonzero(np.abs(r.Y[0]) > 1.0))
        traces[labels[name]] = FormationTrace(
            r.t, r.X, r.Y, r.v, r.yaw, tuple("ABCDE"[: r.X.shape[1]]), changers, lanes, r.v_ref
        )
        st = r.controller_stats
        table[name] = {
            "CT_s": m["CT"],
            "AMSTE_mps": m["AMSTE"],
            "MVS_m": m["MVS"],
            "DS": "stable" if m["yaw_ratio_max"] <= 1.0 else "unstable",
            "yaw_ratio_max_per_vehicle": [float(x) for x in ratio],
            "collision": bool(r.collided),
            "controller_ms_p50": st.get("time_ms_p50", float("nan")),
            "controller_ms_p99": st.get("time_ms_p99", float("nan")),
            "paper": PAPER_TABLE2[name],
        }
    formation_figures(traces, out_dir)
    return table
