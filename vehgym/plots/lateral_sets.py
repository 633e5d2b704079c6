"""Set figures of LateralTracking-v0 (specs/lateral-tracking.md §6).

* Fig. 2 of the paper, "calculation of the maximal robust (control) invariant set": (a) volume
  of the iterate O_k (as a fraction of the volume of the box X) and (b) its Chebyshev radius
  and the distance between consecutive Chebyshev centres, per iteration of the Gilbert–Tan
  recursion (:mod:`vehgym.control.invariant_sets`), for the guarantee's terminal set.
* A 2-D projection of the terminal set O and of the safety-filter set (deviation coordinates
  x̃ = x − x̄ γ) on (e_y, e_ψ) and (ψ̇, δ), with closed-loop trajectories (in the same
  coordinates) of the MPC on the linear model, and of a random policy with the safety filter.

``python -m vehgym.plots.lateral_sets OUTDIR`` writes both figures for the paper design.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..baselines.lateral_guarantee import GuaranteeDesign, LateralSets, get_sets, paper_sets

__all__ = ["figure2_set_computation", "figure_terminal_projection", "paper_trajectories"]

_NAMES = ("e_y [m]", "v_y [m/s]", "e_ψ [rad]", "ψ̇ [rad/s]", "δ [rad]")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _with_volumes(sets: LateralSets) -> LateralSets:
    """The stored records carry volumes; recompute with volumes if these do not."""
    if sets.records and np.isfinite(sets.records[-1].get("volume", np.nan)):
        return sets
    from ..baselines.lateral_guarantee import design_sets
    from ..models.lateral_params import LateralConstraints, LateralParams

    p = LateralParams()
    return design_sets(
        p, LateralConstraints.from_params(p, sets.v_x), sets.v_x, sets.dt, sets.design
    )


def figure2_set_computation(sets: LateralSets, path: Path) -> dict[str, float]:
    """Volume and Chebyshev radius per iteration; returns the final numbers."""
    plt = _plt()
    sets = _with_volumes(sets)
    rec = sets.records
    k = np.array([r["k"] for r in rec])
    vol = np.array([r["volume_fraction_of_X"] for r in rec])
    rad = np.array([r["chebyshev_radius"] for r in rec])
    shift = np.array([r["center_shift"] for r in rec], dtype=float)
    fac = np.array([r["n_facets"] for r in rec])
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    ax[0].semilogy(k, vol, "o-", ms=3)
    ax[0].set_xlabel("iteration k")
    ax[0].set_ylabel("vol(O_k) / vol(X)")
    ax[0].set_title(f"(a) volume; {fac[-1]} facets at k* = {sets.k_star}", fontsize=9)
    ax[1].plot(k, rad, "o-", ms=3, label="Chebyshev radius")
    ax[1].plot(k, shift, "s--", ms=3, label="|c_k − c_{k−1}|")
    ax[1].set_xlabel("iteration k")
    ax[1].set_ylabel("[state units]")
    ax[1].set_yscale("symlog", linthresh=1e-6)
    ax[1].legend(fontsize=8)
    ax[1].set_title("(b) Chebyshev ball (centre shift: the paper's stopping quantity)", fontsize=9)
    tube = "tube (nonlinear plant)" if sets.design.tube else "linear model"
    fig.suptitle(
        f"Robust invariant terminal set O ({tube}): Gilbert–Tan recursion, "
        f"Δγ ≤ {sets.delta_step:.2e} 1/m per step, |γ| ≤ {sets.gamma_max} 1/m",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {
        "k_star": float(sets.k_star),
        "facets": float(fac[-1]),
        "volume_fraction": float(vol[-1]),
        "chebyshev_radius": float(rad[-1]),
    }


def paper_trajectories(sets: LateralSets, steps: int = 1200, seed: int = 0) -> dict:
    """Closed loops on the linear model, in deviation coordinates x̃ = x − x̄ γ(t):
    the MPC on the paper S-curve and a random policy behind the safety filter on an admissible
    (rate-bounded) curvature sequence."""
    from ..baselines.lateral_mpc import LateralMPCCore
    from ..safety import SafetyFilter

    core = LateralMPCCore(sets)
    N, dt = core.N, sets.dt
    t = np.arange(steps + N + 1) * dt
    gam = np.where((t >= 2) & (t < 10), 0.0025, 0.0) + np.where((t >= 10) & (t < 18), -0.0025, 0)
    x, u = np.zeros(5), 0.0
    mpc = []
    for k in range(steps):
        u = core.solve(x, gam[k : k + N + 1], u)
        x = sets.A @ x + sets.B[:, 0] * u + sets.E[:, 0] * gam[k]
        mpc.append(x - sets.xbar * gam[k + 1])
    S = sets.filter_set
    margin = np.abs(S.A * sets.eps[None, :]).sum(axis=1)
    f = SafetyFilter(sets.A, sets.B, S.A, S.b, [-sets.u_max], [sets.u_max], E=sets.E, margin=margin)
    rng = np.random.default_rng(seed)
    g = np.empty(steps + 1)
    gk, target = 0.0, 0.0
    for i in range(g.size):
        if rng.random() < 0.02:
            target = rng.uniform(-1, 1) * sets.gamma_max
        gk += np.clip(target - gk, -sets.delta_step, sets.delta_step)
        g[i] = gk
    x = np.zeros(5)
    filt = []
    for k in range(steps):
        ud = rng.uniform(-1, 1) * sets.u_max
        r = f.filter(x, [ud], d=[g[k]], center=sets.xbar * g[k], center_next=sets.xbar * g[k + 1])
        x = sets.A @ x + sets.B[:, 0] * r.u[0] + sets.E[:, 0] * g[k]
        filt.append(x - sets.xbar * g[k + 1])
    return {
        "mpc (paper S-curve)": np.array(mpc),
        "random policy + filter": np.array(filt),
        "filter_stats": f.stats(),
    }


def figure_terminal_projection(
    sets: LateralSets, trajectories: dict, path: Path, planes=((0, 2), (3, 4))
) -> dict[str, float]:
    """Projections of O and the filter set with closed-loop trajectories (deviation coords)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(planes), figsize=(5.5 * len(planes), 4.4))
    for ax, (i, j) in zip(np.atleast_1d(axes), planes, strict=True):
        for poly, label, style in (
            (sets.filter_set, "safety-filter set", dict(color="tab:red", lw=1.2, ls="--")),
            (sets.terminal, "terminal set O", dict(color="k", lw=1.6)),
        ):
            P = poly.polygon((i, j))
            ax.plot(P[:, 0], P[:, 1], label=label, **style)
        lim = sets.y_max
        ax.add_patch(
            plt.Rectangle(
                (-lim[i], -lim[j]), 2 * lim[i], 2 * lim[j], fill=False, ec="0.6", ls=":", lw=1
            )
        )
        for name, X in trajectories.items():
            if isinstance(X, np.ndarray):
                ax.plot(X[:, i], X[:, j], lw=0.8, alpha=0.8, label=name)
        ax.set_xlabel(_NAMES[i] + "  (x − x̄γ)")
        ax.set_ylabel(_NAMES[j] + "  (x − x̄γ)")
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle("2-D projections of the robust invariant sets (dotted: the box X)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    out = {}
    st = trajectories.get("filter_stats")
    if isinstance(st, dict):
        out["filter_intervention_rate"] = float(st["filter_intervention_rate"])
    return out


def paper_figures(out: Path, sets: LateralSets | None = None) -> dict[str, float]:
    """Both figures for the paper design (or ``sets``) into ``out``; returns headline numbers."""
    out.mkdir(parents=True, exist_ok=True)
    sets = sets or paper_sets()
    stats = figure2_set_computation(sets, out / "fig2_set_computation.png")
    traj = paper_trajectories(sets)
    stats.update(figure_terminal_projection(sets, traj, out / "terminal_set_projection.png"))
    return stats


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0] if args else "results/LateralTracking-v0")
    print(paper_figures(out))
    return 0


__all__ += ["paper_figures", "get_sets", "GuaranteeDesign"]

if __name__ == "__main__":
    raise SystemExit(main())
