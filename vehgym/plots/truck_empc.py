"""Figures 7 and 8 of the explicit-MPC truck paper (specs/truck-rollover.md §7).

* Fig. 7: a 2-D section of the explicit law's region partition "based on yaw angle's
  feedback": θ fixed at a paper-scenario step, yaw angle ψ and yaw rate ψ̇ varied.
* Fig. 8: the explicit MPC's region index over time and the per-step controller time of the
  implicit and explicit MPC on the paper scenario.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure7_partition(
    law,
    theta: np.ndarray,
    path: Path,
    n: int = 90,
    psi_span: float = 0.4,
    r_span: float = 0.6,
    where: str = "the section's centre θ",
) -> dict:
    """Region index over a (ψ, ψ̇) grid around ``theta`` (state indices 3 and 2); returns stats.

    ``where`` says what the "+" marker (``theta`` itself) is, e.g. the closed-loop state at a
    time of the paper scenario; every other entry of θ is held at its value there."""
    plt = _plt()
    psi = theta[3] + np.linspace(-psi_span, psi_span, n)
    r = theta[2] + np.linspace(-r_span, r_span, n)
    idx = np.empty((n, n), dtype=int)
    for a, rv in enumerate(r):
        for b, pv in enumerate(psi):
            th = theta.copy()
            th[3], th[2] = pv, rv
            idx[a, b] = law.locate(th)
    fig, ax = plt.subplots(figsize=(6, 5))
    shown = np.where(idx < 0, np.nan, idx % 20)
    ax.imshow(
        shown,
        origin="lower",
        extent=[psi[0], psi[-1], r[0], r[-1]],
        aspect="auto",
        cmap="tab20",
        interpolation="nearest",
    )
    if np.any(idx < 0):
        ax.contourf(psi, r, (idx < 0).astype(float), levels=[0.5, 1.5], colors=["0.2"])
    ax.plot(theta[3], theta[2], "k+", ms=12, label=f"+ : {where}")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("yaw angle ψ [rad]")
    ax.set_ylabel("yaw rate ψ̇ [rad/s]")
    n_reg = len(np.unique(idx[idx >= 0]))
    ax.set_title(
        f"explicit MPC: section of the partition over (ψ, ψ̇), other parameters held\n"
        f"({n_reg} regions, colours cycle every 20; dark: not covered, implicit QP fallback)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"regions_in_section": float(n_reg), "section_coverage": float(np.mean(idx >= 0))}


def figure8_regions(
    t: np.ndarray,
    regions: np.ndarray,
    time_explicit_ms: np.ndarray,
    time_implicit_ms: np.ndarray,
    path: Path,
) -> None:
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    axes[0].step(t, np.where(regions < 0, np.nan, regions), where="post", lw=1)
    miss = regions < 0
    if miss.any():
        axes[0].plot(t[miss], np.zeros(miss.sum()), "rx", label="fallback to implicit QP")
        axes[0].legend(fontsize=7)
    axes[0].set_ylabel("region index")
    axes[0].set_title("explicit MPC region over time (paper scenario)", fontsize=9)
    axes[1].semilogy(t, time_implicit_ms, lw=0.8, label="implicit MPC (QP)")
    axes[1].semilogy(t, time_explicit_ms, lw=0.8, label="explicit MPC (point location)")
    axes[1].set_ylabel("time per solve [ms]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def paper_figures(out_dir: Path) -> dict:
    """Run ``mpc`` and ``empc`` on the paper scenario and write fig7_partition.png and
    fig8_regions.png into ``out_dir``; returns the explicit law's statistics."""
    import gymnasium as gym

    from ..baselines import make
    from ..baselines.truck_empc import TruckEMPC, pack_theta
    from ..baselines.truck_mpc import TruckMPC
    from ..evaluation import rollout

    out_dir.mkdir(parents=True, exist_ok=True)
    env = gym.make("TruckRollover-v0")
    empc = make("empc", env)
    assert isinstance(empc, TruckEMPC)
    rollout(env, empc, seed=0, policy_name="empc")
    regions = np.asarray(empc.regions)
    t_e = np.asarray(empc._times[:: empc._every]) * 1e3
    env_i = gym.make("TruckRollover-v0")
    mpc = make("mpc", env_i)
    assert isinstance(mpc, TruckMPC)
    rollout(env_i, mpc, seed=0, policy_name="mpc")
    t_i = np.asarray(mpc._times[:: mpc._every]) * 1e3
    n = min(len(regions), len(t_e), len(t_i))
    t = np.arange(n) * empc.design.Ts
    figure8_regions(t, regions[:n], t_e[:n], t_i[:n], out_dir / "fig8_regions.png")
    # Section at t = 2.5 s: 0.5 s after the driver's 10 deg steer step (at 2 s), near the peak
    # of the truck's response, where the law switches most.
    t_section = 2.5
    obs, _ = env.reset(seed=0)
    empc.reset(env)
    for _ in range(int(round(t_section / empc.env.dt))):
        obs, *_ = env.step(empc.predict(obs)[0])
    assert empc.law is not None
    v_design = empc.design.v_design
    stats = figure7_partition(
        empc.law,
        pack_theta(empc.qp_arguments(obs)),
        out_dir / "fig7_partition.png",
        n=60,
        where=(
            f"closed-loop state of the paper scenario at t = {t_section:g} s (0.5 s after the "
            f"steer step); law designed at v = {v_design:g} m/s"
        ),
    )
    stats.update(
        {
            "regions": float(empc.law.n_regions),
            "paper_coverage": float(np.mean(regions >= 0)),
            "paper_distinct_regions": float(len(np.unique(regions[regions >= 0]))),
        }
    )
    stats.update(
        {k: float(v) for k, v in getattr(empc, "meta", {}).items() if isinstance(v, (int, float))}
    )
    return stats
