"""Figures 3–6 of the lateral-control paper (specs/lateral-tracking.md §6) from evaluate.py episodes.

* Fig. 3: the road curvature γ(t) of the paper scenario (the paper shows only its caption; this
  is the spec §5 reconstruction).
* Fig. 4: safety constraints e_y, e_ψ, ψ̇ against their bounds, every policy (clipped LQR vs the
  others).
* Fig. 5: comfort: lateral velocity v_y and lateral acceleration a_y (the exact v̇_y + v_x ψ̇)
  against their limits.  Fig. 6: actuator: steering angle δ and rate δ̇ against their limits.
  (The paper cites Figs. 5–6 without surviving captions; spec §6 [GUESS] for their content.)

Each function takes :class:`~vehgym.evaluation.Episode` objects of ``LateralTracking-v0`` and
returns a few numbers the figure shows (peaks relative to the bounds), so tests can check them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["figure_curvature", "figure_signals", "paper_figures"]

_DEG = 180.0 / math.pi


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(episodes: Sequence[Any]) -> dict[str, str]:
    # same colour per policy in every figure (evaluate.py's convention)
    return {ep.policy: f"C{i % 10}" for i, ep in enumerate(episodes)}


def figure_curvature(episodes: Sequence[Any], path: Path) -> dict[str, float]:
    """Fig. 3: γ(t) seen by the vehicle (from the longest episode); returns max |γ| (1/m)."""
    plt = _plt()
    ep = max(episodes, key=lambda e: e.trajectory["t"].size)
    t, g = ep.trajectory["t"], ep.trajectory["gamma"]
    fig, ax = plt.subplots(figsize=(7, 2.6))
    ax.plot(t, g * 1e3, color="k", lw=1.4)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("curvature γ [1/km]")
    ax.set_title(
        f"Fig. 3: road curvature of the '{ep.scenario}' scenario (spec §5 reconstruction)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"gamma_max_abs": float(np.max(np.abs(g)))}


def figure_signals(
    episodes: Sequence[Any],
    path: Path,
    panels: Sequence[tuple[str, str, str, float]],
    title: str,
    ylim_bounds: float = 3.0,
) -> dict[str, float]:
    """One panel per ``(signal, bound key, label, scale)``; the bounds dashed in black.

    The y-axis is limited to ``ylim_bounds`` × the bound so a diverging policy does not flatten
    the others (its curve leaves the frame, the peak is printed in the legend).  Returns
    ``{policy/signal: peak |signal| / bound}``.
    """
    plt = _plt()
    colours = _colours(episodes)
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 2.3 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    out: dict[str, float] = {}
    longest = max(episodes, key=lambda e: e.trajectory["t"].size)  # bounds drawn from it
    for ax, (sig, bound_key, label, scale) in zip(axes, panels, strict=True):
        bmax = 0.0
        for ep in episodes:
            tr = ep.trajectory
            t, v, b = tr["t"], tr[sig], tr[bound_key]
            peak = float(np.max(np.abs(v) / b)) if v.size else math.nan
            out[f"{ep.policy}/{sig}"] = peak
            ax.plot(
                t,
                v * scale,
                color=colours[ep.policy],
                lw=1.2,
                label=f"{ep.policy} (peak {peak:.2f}× bound)",
            )
            bmax = max(bmax, float(np.max(b)))
            if ep is longest:
                ax.plot(t, b * scale, "k--", lw=0.9)
                ax.plot(t, -b * scale, "k--", lw=0.9)
        ax.set_ylim(-ylim_bounds * bmax * scale, ylim_bounds * bmax * scale)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return out


def paper_figures(episodes: Sequence[Any], out: Path) -> dict[str, float]:
    """Figs. 3–6 into ``out`` (fig3_curvature.png, fig4_safety.png, fig5_comfort.png,
    fig6_actuator.png); returns the peaks they show.  The uncontrolled ``none`` run is left out
    of the figures (it leaves the road at 3.4 s; the tables keep it)."""
    out.mkdir(parents=True, exist_ok=True)
    episodes = [e for e in episodes if e.policy != "none"] or list(episodes)
    stats = figure_curvature(episodes, out / "fig3_curvature.png")
    stats |= figure_signals(
        episodes,
        out / "fig4_safety.png",
        [
            ("e_y", "e_y_bound", "e_y [m]", 1.0),
            ("e_psi", "e_psi_bound", "e_ψ [deg]", _DEG),
            ("yaw_rate", "yaw_rate_bound", "yaw rate dψ/dt [rad/s]", 1.0),
        ],
        "Fig. 4: safety constraints (black dashed: bounds of spec §2.6), paper scenario",
    )
    stats |= figure_signals(
        episodes,
        out / "fig5_comfort.png",
        [
            ("v_y", "v_y_bound", "v_y [m/s]", 1.0),
            ("a_y", "a_y_bound", "a_y = dv_y/dt + v_x dψ/dt [m/s²]", 1.0),
        ],
        "Fig. 5: comfort (lateral velocity and acceleration), paper scenario",
    )
    stats |= figure_signals(
        episodes,
        out / "fig6_actuator.png",
        [
            ("delta", "delta_bound", "steering angle δ [deg]", _DEG),
            ("delta_rate", "delta_rate_bound", "steering rate dδ/dt [rad/s]", 1.0),
        ],
        "Fig. 6: actuator (steering angle and rate), paper scenario",
    )
    return stats
