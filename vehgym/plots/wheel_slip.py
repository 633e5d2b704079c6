"""Figures 2.3 and 2.4 of the wheel-slip thesis (specs/wheel-slip.md §2.3–§2.4).

* Fig. 2.3: Burckhardt friction curves μ(λ) per road surface, peaks marked.
* Fig. 2.4: the equilibrium diagram of the quarter car on dry asphalt: the brake torque that
  holds each slip constant, with T_b = 600 N m crossing it at a stable and an unstable
  equilibrium (spec §2.4: λ ≈ 0.109 and 0.238).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..models import burckhardt as bk
from ..models import wheel_slip as wsm


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_friction_curves(path: Path) -> dict[str, float]:
    """μ(λ) for every surface; returns the peak slip per surface."""
    plt = _plt()
    lam = np.linspace(0.0, 1.0, 401)
    fig, ax = plt.subplots(figsize=(6, 4))
    peaks = {}
    for name, p in bk.SURFACES.items():
        (line,) = ax.plot(lam, bk.mu(lam, p), label=name.replace("_", " "))
        ax.plot(p.lambda_star, p.mu_max, "o", color=line.get_color(), ms=4)
        peaks[name] = float(p.lambda_star)
    ax.set_xlabel("slip λ [-]")
    ax.set_ylabel("friction μ [-]")
    ax.set_title("Burckhardt friction curves (thesis Fig. 2.3; dots: peak)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return peaks


def figure_equilibria(path: Path, T_b: float = 600.0) -> dict[str, float]:
    """Equilibrium torque T_eq(λ) on dry asphalt with the T_b line; returns the equilibria."""
    plt = _plt()
    lam = np.linspace(0.0, 1.0, 801)
    T = wsm.equilibrium_torque(lam)
    eq = wsm.slip_equilibria(T_b)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(lam, T, label="torque holding λ constant")
    ax.axhline(T_b, color="k", ls="--", lw=0.8, label=f"T_b = {T_b:.0f} N m")
    out = {}
    for i, l in enumerate(eq):
        stable = float(wsm.slip_pole(l, 20.0)) < 0
        ax.plot(
            l,
            T_b,
            "o" if stable else "x",
            color="g" if stable else "r",
            ms=7,
            label=f"λ = {l:.3f} ({'stable' if stable else 'unstable'})",
        )
        out[f"equilibrium_{i}"] = float(l)
    ax.set_xlabel("slip λ [-]")
    ax.set_ylabel("brake torque [N m]")
    ax.set_title("quarter car, dry asphalt: slip equilibria (thesis Fig. 2.4)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return out
