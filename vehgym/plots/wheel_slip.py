"""Figures 2.3 and 2.4 of the wheel-slip thesis (specs/wheel-slip.md §2.3–§2.4), and the
online peak-slip estimate of the surface-adaptive ABS (issue 13).

* Fig. 2.3: Burckhardt friction curves μ(λ) per road surface, peaks marked.
* Fig. 2.4: the equilibrium diagram of the quarter car on dry asphalt: the brake torque that
  holds each slip constant, with T_b = 600 N m crossing it at a stable and an unstable
  equilibrium (spec §2.4: λ ≈ 0.109 and 0.238).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def figure_peak_estimates(path: Path, controller: str = "abs", seed: int = 0) -> dict[str, float]:
    """Estimated peak slip λ̂*(t) of a surface-adaptive ABS against the true λ*(t) (issue 13).

    One panel per road: the four Table 2.1 surfaces (emergency stop from 20 m/s), the
    ``mu-jump`` scenario and a snow → dry-asphalt jump at 30 m.  The estimate is the
    controller's own trace (``ctrl.trace``, see :mod:`vehgym.baselines.wheel_slip_abs`); the
    true peak comes from the scenario's surface under the vehicle (plots only; the controller
    never sees it).  Returns the final estimate and the distance ratio per road.
    """
    import gymnasium as gym

    from .. import baselines
    from ..baselines.wheel_slip_abs import PeakSeekingABSMixin
    from ..envs.wheel_slip_scenarios import WheelSlipScenario, surface_params

    plt = _plt()
    cases: list[tuple[str, dict]] = [
        (s, {"surface": s}) for s in ("dry-asphalt", "wet-asphalt", "cobblestone", "snow")
    ]
    cases += [
        ("mu-jump", {"scenario": "mu-jump"}),
        (
            "snow-dry",
            {
                "scenario": WheelSlipScenario(
                    name="snow-dry", surfaces=("snow", "dry-asphalt"), switch_distances=(30.0,)
                )
            },
        ),
    ]
    fig, axes = plt.subplots(3, 2, figsize=(11, 8))
    out: dict[str, float] = {}
    for ax, (name, kw) in zip(np.ravel(axes), cases, strict=True):
        env = gym.make("WheelSlip-v0", **kw)
        ctrl = baselines.make(controller, env)
        obs, info = env.reset(seed=seed)
        ctrl.reset(env)
        unwrapped: Any = env.unwrapped
        sc = unwrapped.scenario
        true = [surface_params(sc.surfaces[0]).lambda_star]
        done = False
        while not done:
            a, _ = ctrl.predict(obs)
            obs, _, te, tr, info = env.step(a)
            true.append(surface_params(sc.surfaces[int(info["surface_index"])]).lambda_star)
            done = te or tr
        env.close()
        if not isinstance(ctrl, PeakSeekingABSMixin):
            raise ValueError(f"{controller!r} is not a surface-adaptive ABS controller (abs-*)")
        tr_ = ctrl.trace
        t = np.asarray(tr_["t"])
        est = np.asarray(tr_["peak_slip"])[:, 0]
        tgt = np.asarray(tr_["target"])[:, 0]
        conf = np.asarray(tr_["confident"])[:, 0]
        ax.plot(t, np.asarray(true[: t.size]), "k--", lw=1.2, label="true peak λ*")
        ax.plot(t, est, color="C0", lw=1.2, label="estimated peak λ̂*")
        ax.plot(t, tgt, color="C1", lw=0.9, alpha=0.8, label="slip target")
        ax.fill_between(
            t,
            0,
            1,
            where=~conf,
            color="0.85",
            transform=ax.get_xaxis_transform(),
            label="not confident",
        )
        ax.set_ylim(0.0, 0.65)
        ratio = float(info.get("distance_ratio", np.nan))
        ax.set_title(f"{name}: stop {ratio:.3f}× ideal", fontsize=9)
        ax.grid(alpha=0.3)
        out[f"{name}_final_peak_est"] = float(est[-1])
        out[f"{name}_distance_ratio"] = ratio
    for ax in np.ravel(axes)[-2:]:
        ax.set_xlabel("t [s]")
    np.ravel(axes)[0].legend(fontsize=7)
    fig.suptitle(
        f"WheelSlip-v0: online peak-slip estimate of '{controller}' vs the true road", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return out
