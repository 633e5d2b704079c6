"""Figures 19.9 and 19.10 of the textbook's Example 19.2 (specs/platoon-string.md §2.3.6) and
the same five panels for the other string controllers, from ``Platoon-v0`` rollouts.

Each figure has the textbook's five panels, one curve per follower 1..5: (a) velocity change
v_i − v_0(0), (b) jerk, (c) acceleration, (d) velocity difference to the predecessor, (e) spacing
error (gap deviation).  Jerk is the finite difference of the measured acceleration.

* ``fig19_9_shladover_tau0.1.png``: Table 19.2 base gains, τ = 0.1 s (text: spacing errors
  below 0.3 m, shrinking along the string);
* ``fig19_10_shladover_tau0.5.png``: the alternative gains with acceleration feedback, τ = 0.5 s;
* ``string_base_gains_tau0.5.png``: base gains with τ = 0.5 s (the "not acceptable" case, not
  plotted in the book: the errors grow along the string);
* ``string_pd_spacing.png``, ``string_mpc.png``: constant-spacing PD without communication and
  the centralized MPC on the same manoeuvre; ``string_timegap.png``: the time-gap law on
  ``"string-timegap"``; ``brake_*.png``: hard braking to standstill with N = 10.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["string_rollout", "string_figure", "string_figures", "STRING_CASES"]

#: (file name, controller, controller kwargs, scenario, env kwargs, title)
STRING_CASES: tuple[tuple[str, str, dict, str, dict, str], ...] = (
    (
        "fig19_9_shladover_tau0.1.png",
        "shladover",
        {"gains": "base"},
        "string",
        {"tau": 0.1},
        "Fig. 19.9: Table 19.2 base gains, τ = 0.1 s",
    ),
    (
        "fig19_10_shladover_tau0.5.png",
        "shladover",
        {"gains": "alt"},
        "string",
        {"tau": 0.5},
        "Fig. 19.10: alternative gains (acceleration feedback), τ = 0.5 s",
    ),
    (
        "string_base_gains_tau0.5.png",
        "shladover",
        {"gains": "base"},
        "string",
        {"tau": 0.5},
        "base gains with τ = 0.5 s: string unstable (‖G‖∞ = 1.83)",
    ),
    ("string_pd_spacing.png", "pd-spacing", {}, "string", {}, "constant-spacing PD, τ = 0.1 s"),
    ("string_mpc.png", "mpc", {}, "string", {}, "centralized platoon MPC, τ = 0.1 s"),
    ("string_timegap.png", "time-gap", {}, "string-timegap", {}, "time-gap law, h = 1 s"),
    ("brake_mpc.png", "mpc", {}, "brake", {}, "hard braking, N = 10: MPC, 2 m gaps"),
    (
        "brake_timegap.png",
        "time-gap",
        {},
        "brake-timegap",
        {},
        "hard braking, N = 10: time gap h = 1 s",
    ),
    ("brake_pd_spacing.png", "pd-spacing", {}, "brake", {}, "hard braking, N = 10: PD, 2 m gaps"),
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def string_rollout(controller: Any, scenario: str = "string", **env_kwargs: Any) -> dict:
    """Roll ``controller`` (name or Controller) out on a string scenario; per-vehicle histories.

    Returns ``t`` (steps,), and (steps, N) arrays ``speed``, ``accel``, ``spacing_error`` (N − 1
    columns), ``dv`` (predecessor − own speed), plus ``collision`` (bool) and ``dt``.
    """
    import gymnasium as gym

    from .. import baselines

    env = gym.make("Platoon-v0", scenario=scenario, **env_kwargs)
    obs, info = env.reset(seed=0)
    ctrl = baselines.make(controller, env) if isinstance(controller, str) else controller
    if not isinstance(controller, str):
        ctrl.reset(env)
    u: Any = env.unwrapped
    n = u.n_vehicles
    rows: dict[str, list] = {"t": [], "speed": [], "accel": [], "spacing_error": []}

    def record(info: dict) -> None:
        rows["t"].append(info["t"])
        rows["speed"].append([info[f"speed_{i}"] for i in range(n)])
        rows["accel"].append([info[f"accel_{i}"] for i in range(n)])
        rows["spacing_error"].append([info[f"spacing_error_{k}"] for k in range(1, n)])

    record(info)
    term = trunc = False
    while not (term or trunc):
        a, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        record(info)
    out: dict[str, Any] = {k: np.asarray(v, float) for k, v in rows.items()}
    out["dv"] = out["speed"][:, :-1] - out["speed"][:, 1:]
    out["collision"] = bool(info["collision"])
    out["dt"] = u.dt
    env.close()
    return out


def string_figure(run: dict, path: Path, title: str, followers: int = 5) -> dict[str, list]:
    """The textbook's five panels for followers 1..``followers``; returns their peaks."""
    plt = _plt()
    t = run["t"]
    m = min(followers, run["spacing_error"].shape[1])
    jerk = np.gradient(run["accel"], run["dt"], axis=0)
    panels = (
        ("(a) velocity change v_i − v(0) [m/s]", run["speed"] - run["speed"][0]),
        ("(b) jerk [m/s³]", jerk),
        ("(c) acceleration [m/s²]", run["accel"]),
        ("(d) velocity difference v_{i−1} − v_i [m/s]", run["dv"]),
        ("(e) spacing error e_i [m]", run["spacing_error"]),
    )
    fig, axes = plt.subplots(5, 1, figsize=(7, 11), sharex=True)
    for ax, (label, data) in zip(axes, panels, strict=True):
        # (a)-(c) are per vehicle (column i = vehicle i), (d)-(e) per follower (column i-1)
        per_vehicle = data.shape[1] == run["speed"].shape[1]
        for i in range(1, m + 1):
            col = i if per_vehicle else i - 1
            ax.plot(t, data[:, col], lw=1.1, label=f"{i}")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(title="vehicle", fontsize=7, ncol=5, loc="lower right")
    axes[-1].set_xlabel("t [s]")
    peaks = np.abs(run["spacing_error"][:, :m]).max(axis=0)
    fig.suptitle(
        f"{title}\npeak |e_i|: "
        + " / ".join(f"{p:.3f}" for p in peaks)
        + " m"
        + ("   COLLISION" if run["collision"] else ""),
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return {"spacing_peak": peaks.tolist(), "dv_peak": np.abs(run["dv"][:, :m]).max(0).tolist()}


def string_figures(out: Path, cases=STRING_CASES) -> dict[str, dict]:
    """Write every figure of :data:`STRING_CASES` into ``out``; returns the peaks per file."""
    from ..baselines.platoon_string import PDSpacingController, ShladoverController

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for fname, ctrl, ckw, scen, ekw, title in cases:
        controller: Any = ctrl
        if ctrl == "shladover" and ckw:
            controller = ShladoverController(**ckw)
        elif ctrl == "pd-spacing" and ckw:
            controller = PDSpacingController(**ckw)
        run = string_rollout(controller, scen, **ekw)
        results[fname] = string_figure(
            run, out / fname, title, followers=9 if "brake" in scen else 5
        )
    return results
