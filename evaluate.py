#!/usr/bin/env python
"""Compare reference controllers (and shipped agents) on vehgym's scenarios.

With no arguments: every registered env, every reference controller of that env, the paper
scenario (seed 0) and ``--seeds`` randomized scenarios; prints one table per env and writes
``<out>/<env>/episodes.csv``, ``summary.json`` and ``paper.png`` (time histories like the source
paper's figures).  TruckRollover-v0 also runs the "dbc" scenario (paper manoeuvre at μ = 0.35,
seed 0, ``dbc.png``), where the differential braking engages.

Examples::

    python evaluate.py
    python evaluate.py --env TruckRollover-v0 --policies none,feedback --seeds 20 --out results
    python evaluate.py --env TruckRollover-v0 --param-randomization 0.2 --sensor-noise 1
    python evaluate.py --backend ray --num-cpus 2     # one Ray task per episode, same results

``--backend ray`` (the ray extra; README "Scale-out on Ray") sends every episode to Ray
(vehgym.ray_backend) and writes the same tables and files, plus ``ray_report.json`` (episodes
retried after a lost worker, episodes lost for good: those also make the exit code 1).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

# The named scenarios (paper set at seed 0, then the extras such as TruckRollover-v0's "dbc")
# live in vehgym.named_scenarios: a training sweep scores its trials on the same set.
from vehgym.named_scenarios import PAPER_SCENARIOS, acts_on
from vehgym.named_scenarios import extra_scenarios as _extra_scenarios


def _parse(argv: list[str] | None) -> argparse.Namespace:
    import vehgym

    p = argparse.ArgumentParser(
        prog="evaluate.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit codes: 0 success, 1 episodes lost (--backend ray: failed after their "
        "retries, listed), 2 bad arguments.",
    )
    p.add_argument(
        "--env",
        action="append",
        choices=vehgym.ENV_IDS,
        help="env id (repeatable; default: all registered envs)",
    )
    p.add_argument(
        "--policies",
        default=None,
        help="comma-separated policy names (default: every reference controller and shipped agent)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=20,
        help="number of randomized-scenario seeds (default 20; 0 = the fixed scenarios only: paper, and dbc for TruckRollover-v0)",
    )
    p.add_argument(
        "--seed-offset",
        type=int,
        default=1000,
        help="first randomized seed (default 1000, held out from training seeds)",
    )
    p.add_argument(
        "--out", type=Path, default=Path("results"), help="output folder (default ./results)"
    )
    # TruckRollover-v0 off the paper case (issue 12): an extra randomized scenario set with
    # parameter mismatch and/or sensor noise, reported as its own rows.
    p.add_argument(
        "--param-randomization",
        type=float,
        default=0.0,
        help="TruckRollover-v0: also run the randomized seeds with the true parameters within "
        "±this fraction of nominal (e.g. 0.2)",
    )
    p.add_argument(
        "--sensor-noise",
        type=float,
        default=0.0,
        help="TruckRollover-v0: ... and with this scale of the documented sensor noise (e.g. 1)",
    )
    p.add_argument(
        "--filter",
        default=None,
        help="comma-separated policy names to evaluate also behind the invariant-set safety "
        "filter, as NAME+filter (vehgym.safety; LateralTracking-v0 only; default there: every "
        "shipped agent)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    # Scale-out (issue 14): the same episodes as Ray tasks (vehgym.ray_backend, the ray extra).
    p.add_argument(
        "--backend",
        choices=("serial", "ray"),
        default="serial",
        help="serial (default): episodes one after the other in this process; ray: one Ray "
        "task per episode (same episodes, same tables and files)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="--backend ray: a running Ray cluster ('auto': the one `ray start` set up on this "
        "machine; HOST:PORT: its head node); default: start a local instance",
    )
    p.add_argument(
        "--num-cpus",
        type=int,
        default=None,
        help="--backend ray: CPUs of the local instance (default: all of this machine's)",
    )
    p.add_argument(
        "--max-retries",
        type=int,
        default=3,
        help="--backend ray: resubmissions of an episode whose worker died (default 3)",
    )
    args = p.parse_args(argv)
    # Every argument is checked here, before any episode runs (exit code 2, one line each).
    if args.seeds < 0:
        p.error(f"--seeds must be >= 0, got {args.seeds}")
    if not 0.0 <= args.param_randomization < 0.5:
        p.error(f"--param-randomization must be in [0, 0.5), got {args.param_randomization}")
    if not 0.0 <= args.sensor_noise <= 10.0:
        p.error(f"--sensor-noise must be in [0, 10], got {args.sensor_noise}")
    if args.seed_offset < 0:
        p.error(f"--seed-offset must be >= 0 (a seed for np.random), got {args.seed_offset}")
    _check_backend(p, args)
    args.env_ids = list(dict.fromkeys(args.env)) if args.env else list(vehgym.ENV_IDS)
    if args.policies is not None:
        wanted = [w.strip() for w in args.policies.split(",")]
        if not any(wanted):
            p.error("--policies is empty; omit it to run every policy, or name at least one")
        if "" in wanted:
            p.error(f"--policies has an empty name: {args.policies!r}")
        args.wanted = list(dict.fromkeys(wanted))
        _check_policies(p, args)
    else:
        args.wanted = None
    _check_out(p, args.out)
    return args


def _check_backend(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The Ray options need --backend ray, and Ray installed (the ray extra)."""
    if args.backend != "ray":
        for flag, value in (("--address", args.address), ("--num-cpus", args.num_cpus)):
            if value is not None:
                p.error(f"{flag} needs --backend ray")
        return
    if args.num_cpus is not None and args.num_cpus < 1:
        p.error(f"--num-cpus must be >= 1, got {args.num_cpus}")
    if args.num_cpus is not None and args.address is not None:
        p.error("--num-cpus sizes a local Ray instance; a cluster (--address) has its own CPUs")
    if args.max_retries < 0:
        p.error(f"--max-retries must be >= 0, got {args.max_retries}")
    if args.address is not None and not args.address.strip():
        p.error("--address is empty; use auto or HOST:PORT")
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        p.error('--backend ray needs Ray: pip install -e ".[ray]"')


def _available(env_id: str) -> dict[str, object]:
    from vehgym import baselines
    from vehgym.agents import shipped_agents

    table: dict[str, object] = {
        name: (lambda n=name: baselines.make(n, env_id)) for name in baselines.available(env_id)
    }
    table.update(shipped_agents(env_id))
    return table


def _check_policies(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Policies named with --env must exist for every named env; without --env, each name must
    exist for at least one env, and only the envs that have some of them run."""
    tables = {e: _available(e) for e in args.env_ids}
    if args.env:
        for env_id, table in tables.items():
            unknown = [w for w in args.wanted if w not in table]
            if unknown:
                p.error(f"unknown policies {unknown} for {env_id}; available: {sorted(table)}")
    else:
        unknown = [w for w in args.wanted if not any(w in t for t in tables.values())]
        if unknown:
            avail = {e: sorted(t) for e, t in tables.items()}
            p.error(f"unknown policies {unknown} for every env; available: {avail}")
        args.env_ids = [e for e, t in tables.items() if any(w in t for w in args.wanted)]


def _check_out(p: argparse.ArgumentParser, out: Path) -> None:
    """Fail before the evaluation if the output folder cannot be created or written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".evaluate_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        p.error(f"--out {out}: cannot write there ({e.strerror or e})")


def _policies_for(env_id: str, wanted: list[str] | None) -> dict[str, object]:
    table = _available(env_id)
    if wanted is None:
        return table
    # Checked in _parse: with several envs a name may belong to one of them only.
    return {w: table[w] for w in wanted if w in table}


def _add_filtered(policies: dict[str, object], env_id: str, args: argparse.Namespace) -> None:
    """Add ``NAME+filter`` (the safety filter of vehgym.safety around policy NAME)."""
    from vehgym import baselines
    from vehgym.agents import shipped_agents
    from vehgym.safety import FilteredPolicy

    if args.filter:
        names = args.filter.split(",")
    else:
        names = [n for n in policies if n.startswith("sb3-")]
    table: dict[str, object] = {
        n: (lambda n=n: baselines.make(n, env_id)) for n in baselines.available(env_id)
    }
    table.update(shipped_agents(env_id))
    unknown = [n for n in names if n not in table]
    if unknown:
        raise SystemExit(
            f"evaluate.py: error: unknown --filter policies {unknown} for {env_id}; "
            f"available: {sorted(table)}"
        )
    for n in names:
        make = table[n]
        policies[f"{n}+filter"] = lambda make=make, n=n: FilteredPolicy(
            make() if callable(make) else make, name=f"{n}+filter"
        )


def _usable_policies(env_id: str, policies: dict, scenario: str, kw: dict) -> dict:
    """The policies that can act on ``scenario``: a controller's ``scenario_kinds`` must hold the
    scenario's kind, a learned policy's observation and action spaces must match the env's
    (Platoon-v0 has one env id for several N and two action layouts; the formation scenario's
    observation happens to have the size of the N = 6 string's, its action does not)."""
    import gymnasium as gym

    from vehgym.episodes import single_threaded

    out = {}
    # The serial backend reuses the policies built here: build them as run_episode builds its
    # own, on one thread (vehgym.episodes.single_threaded).
    with single_threaded():
        env = gym.make(env_id, scenario=scenario, **kw)
        env.reset(seed=0)
        for name, p in policies.items():
            policy = p() if callable(p) and not hasattr(p, "predict") else p
            if acts_on(policy, env):
                out[name] = policy
        env.close()
    return out


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.4g}"


def _cell(r: dict, c: str) -> str:
    """A table cell: the value, with ``±half-width`` over several episodes when both exist."""
    v = _fmt(r.get(c))
    if c in ("policy", "scenario") or r.get("episodes", 1) <= 1 or v == "-":
        return v
    ci = _fmt(r.get(c + "_ci95"))
    return v if ci == "-" else f"{v} ±{ci}"


def print_table(env_id: str, rows: list[dict], columns: list[str]) -> None:
    head = ["policy", "scenario", *columns]
    cells = [[_cell(r, c) for c in head] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    print(f"\n== {env_id} ==")
    print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    for c in cells:
        print("  ".join(x.ljust(w) for x, w in zip(c, widths, strict=True)))


#: Readable names of trajectory keys in panel titles and legends (fallback: the key with spaces).
_SIGNAL_LABELS = {
    "y": "Y",
    "y_ref": "Y_ref",
    "brake_torque_rl": "rear left",
    "brake_torque_rr": "rear right",
    "speed": "vehicle u",
    "wheel_speed_linear": "wheel R_e ω",
    "brake_torque": "applied",
    "driver_torque": "driver demand",
    "slip_ref": "target λ_d",
}
#: One line style per policy (with the colour), widest first, so coinciding curves stay visible.
_POLICY_STYLES = ["-", (0, (6, 2)), (0, (1, 1.5)), (0, (8, 2, 1, 2)), (0, (3, 1, 1, 1, 1, 1))]


def _label(key: str) -> str:
    return _SIGNAL_LABELS.get(key, key.replace("_", " "))


def _identical_to(episodes) -> dict[str, str]:
    """policy -> an earlier policy whose plotted paper trajectory it reproduces exactly."""
    same: dict[str, str] = {}
    for i, ep in enumerate(episodes):
        for prev in episodes[:i]:
            if prev.policy in same:
                continue
            a, b = ep.trajectory, prev.trajectory
            keys = [k for k in a if k in b and k.startswith(("action_", "y", "ltr", "slip"))]
            if (
                keys
                and a["t"].shape == b["t"].shape
                and all(np.allclose(a[k], b[k], rtol=1e-9, atol=1e-9) for k in keys)
            ):
                same[ep.policy] = prev.policy
                break
    return same


def plot_paper(env_id: str, episodes, path: Path, title: str = "paper scenario") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vehgym.evaluation import METRIC_SPECS

    spec = METRIC_SPECS[env_id]
    n = len(spec.plots)
    fig, axes = plt.subplots((n + 1) // 2, 2, figsize=(12, 2.6 * ((n + 1) // 2)), sharex=True)
    axes = np.ravel(axes)
    longest = max(episodes, key=lambda e: e.trajectory["t"].size)  # references and limits from it
    # One colour and one line style per policy in every panel (coinciding curves stay visible:
    # earlier policies are drawn wider); a panel's second signal is drawn faint (named in its
    # title); a policy that reproduces another exactly says so in the legend.
    colours = {ep.policy: f"C{i % 10}" for i, ep in enumerate(episodes)}
    styles = {ep.policy: _POLICY_STYLES[i % len(_POLICY_STYLES)] for i, ep in enumerate(episodes)}
    widths = {ep.policy: max(2.6 - 0.45 * i, 1.0) for i, ep in enumerate(episodes)}
    same = _identical_to(episodes)
    for ep in episodes:
        t = ep.trajectory["t"]
        label = ep.policy + (f" (identical to {same[ep.policy]})" if ep.policy in same else "")
        for ax, (title, keys, _unit, scale) in zip(axes, spec.plots, strict=True):
            signals = [k for k in keys if not k.endswith("_ref")]
            refs = [k for k in keys if k.endswith("_ref")]
            for k in keys:
                if k.endswith("_ref"):
                    if ep is longest:
                        ax.plot(t, ep.trajectory[k] * scale, "k--", label=_label(k), lw=1.0)
                    continue
                first = k == signals[0]
                ax.plot(
                    t,
                    ep.trajectory[k] * scale,
                    linestyle=styles[ep.policy],
                    color=colours[ep.policy],
                    alpha=1.0 if first else 0.45,
                    label=label if first else None,
                    lw=widths[ep.policy],
                )
            notes = []
            if len(signals) > 1:
                notes.append(f"opaque: {_label(signals[0])}, faint: {_label(signals[1])}")
            if refs:
                notes.append(f"black dashed: {_label(refs[0])}")
            ax.set_title(f"{title}  ({'; '.join(notes)})" if notes else title, fontsize=9)
    for sig, lim in spec.limits:
        for ax, (_title, keys, _u, scale) in zip(axes, spec.plots, strict=True):
            if sig in keys:
                ep = longest
                ax.plot(ep.trajectory["t"], ep.trajectory[lim] * scale, "k:", lw=0.8)
                ax.plot(ep.trajectory["t"], -ep.trajectory[lim] * scale, "k:", lw=0.8)
    for ax, (_title, keys, _u, _s) in zip(axes, spec.plots, strict=True):
        if spec.safety in keys:
            # Grey dash-dot: never confused with a policy's colour.
            kw = {"color": "0.35", "ls": "-.", "lw": 0.9}
            two_sided = any(np.min(ep.trajectory[spec.safety]) < 0 for ep in episodes)
            line = ax.axhline(
                spec.safety_limit,
                label=f"limit {'±' if two_sided else ''}{spec.safety_limit:g}",
                **kw,
            )
            if two_sided:
                ax.axhline(-spec.safety_limit, **kw)
            ax.legend(fontsize=7, handles=[line], loc="lower right")
    for ax in axes[-2:]:
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{env_id}: {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _episode_tasks(
    env_id: str, args: argparse.Namespace, cache
) -> tuple[dict[str, object], list[tuple[str, list]]]:
    """The policies, and every episode of ``env_id``'s sweep as (group, tasks): ``paper`` (seed 0 per paper
    scenario), ``rand`` (the randomized seeds), ``off`` (TruckRollover-v0 off the paper case),
    ``extra:<scenario>`` (extra deterministic scenarios).  Policies built here to check what
    can act on a scenario go into ``cache``, for the serial backend to reuse."""
    from vehgym.episodes import tasks_for

    policies = _policies_for(env_id, args.wanted)
    if env_id == "LateralTracking-v0":
        _add_filtered(policies, env_id, args)
    groups: list[tuple[str, list]] = []

    def usable(scen: str, kw: dict, label: str | None = None) -> list:
        found = _usable_policies(env_id, policies, scen, kw)
        tasks = tasks_for(env_id, found, [0], scen, kw, label)
        for t in tasks:
            cache.put_policy(t, found[t.policy])
        return list(found)

    for label, scen, kw in PAPER_SCENARIOS.get(env_id, (("paper", "paper", {}),)):
        groups.append(("paper", tasks_for(env_id, usable(scen, kw, label), [0], scen, kw, label)))
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    if args.seeds:
        groups.append(("rand", tasks_for(env_id, usable("random", {}), seeds, "random")))
    if (
        env_id == "TruckRollover-v0"
        and args.seeds
        and (args.param_randomization or args.sensor_noise)
    ):
        kw = {"param_randomization": args.param_randomization, "sensor_noise": args.sensor_noise}
        label = "random " + ",".join(f"{k}={v:g}" for k, v in kw.items() if v)
        groups.append(("off", tasks_for(env_id, policies, seeds, "random", kw, label)))
    if env_id == "LateralTracking-v0" and args.seeds:
        # roads inside the MPC guarantee's curvature-rate bound (vehgym.baselines.lateral_guarantee)
        groups.append(("rand", tasks_for(env_id, policies, seeds, "random-clothoid")))
    for scen, (kwargs, skip) in _extra_scenarios(env_id).items():
        run = [k for k in policies if k not in skip]
        for k in set(policies) & set(skip):
            print(f"{env_id} [{scen}]: {k} left out ({skip[k]})")
        groups.append((f"extra:{scen}", tasks_for(env_id, run, [0], scen, kwargs)))
    return policies, groups


def _run_tasks(env_id: str, tasks: list, args: argparse.Namespace, cache) -> list:
    """The episodes of ``tasks`` (in order; ``None`` for one the Ray backend lost for good)."""
    if args.backend == "serial":
        from vehgym.episodes import run_serial

        return run_serial(tasks, progress=not args.quiet, desc=env_id, cache=cache)
    from vehgym import ray_backend

    run = ray_backend.run_tasks(
        tasks, max_retries=args.max_retries, progress=not args.quiet, desc=f"{env_id} (ray)"
    )
    for line in run.report():
        print(f"{env_id}: {line}")
    args.ray_reports[env_id] = run
    return run.episodes


def run_env(env_id: str, args: argparse.Namespace) -> list[dict]:
    from vehgym.episodes import EpisodeCache
    from vehgym.evaluation import summarize

    cache = EpisodeCache()
    try:
        policies, groups = _episode_tasks(env_id, args, cache)
        tasks = [t for _, ts in groups for t in ts]
        done = iter(_run_tasks(env_id, tasks, args, cache))
    finally:
        cache.close()
    by_group: dict[str, list] = {}
    for name, ts in groups:
        # lost episodes (Ray backend, reported above and in ray_report.json) are left out
        eps = [ep for ep in (next(done) for _ in ts) if ep is not None]
        by_group.setdefault(name, []).extend(eps)
    paper, rand, off = (by_group.get(g, []) for g in ("paper", "rand", "off"))
    extra = [(g.split(":", 1)[1], by_group.get(g, [])) for g, _ in groups if g.startswith("extra:")]
    fixed = [e for _, eps in extra for e in eps]
    everything = paper + fixed + rand + off
    if not everything:
        print(f"{env_id}: no episode completed")
        return []
    rows = summarize(paper) + summarize(fixed) + summarize(rand) + summarize(off)
    cols = [
        c
        for c in rows[0]
        if not c.endswith("_ci95") and c not in ("policy", "scenario", "episodes")
    ]
    show = [
        c
        for c in cols
        if c
        in (
            "return",
            "failure",
            "ltr_peak",
            "ltr_violation_s",
            "tracking_rmse_m",
            "final_max_error_m",
            "yaw_rate_over_limit_s",
            "tracking_rmse_slip",
            "slip_peak",
            "stopping_distance",
            "distance_ratio",
            "max_constraint_ratio_peak",
            "max_constraint_ratio_violation_s",
            "tracking_max_m",
            "collision",
            "min_gap_episode",
            "controller_ms_p50",
            "controller_ms_p99",
        )
    ] or cols[:8]
    print_table(env_id, rows, show)
    out = args.out / env_id
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "episodes.csv", "w", newline="") as f:
        keys = ["policy", "scenario", "seed", *everything[0].metrics]
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for ep in everything:
            w.writerow(
                {"policy": ep.policy, "scenario": ep.scenario, "seed": ep.seed, **ep.metrics}
            )
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    if not args.no_plots:
        # the generic panels are laid out for the string scenarios (N = 6); the formation
        # scenario has its own figures (below)
        first = next((ep.scenario for ep in paper if ep.scenario != "formation"), None)
        if first is not None:
            plot_paper(env_id, [ep for ep in paper if ep.scenario == first], out / "paper.png")
        for scen, eps in extra:
            if eps:
                plot_paper(env_id, eps, out / f"{scen}.png", title=f"{scen} scenario")
        if env_id == "TruckRollover-v0" and {"mpc", "empc"} <= set(policies):
            from vehgym.plots.truck_empc import paper_figures

            stats = paper_figures(out)
            (out / "empc.json").write_text(json.dumps(stats, indent=2))
            print(_empc_summary(stats))
        if env_id == "LateralTracking-v0":
            from vehgym.plots.lateral_sets import paper_figures as lateral_set_figures

            stats = lateral_set_figures(out)
            (out / "sets.json").write_text(json.dumps(stats, indent=2))
            print("invariant sets: " + ", ".join(f"{k} {v:g}" for k, v in stats.items()))
        if env_id == "WheelSlip-v0":
            from vehgym.plots.wheel_slip import figure_equilibria, figure_friction_curves

            figure_friction_curves(out / "fig2_3_friction.png")
            eq = figure_equilibria(out / "fig2_4_equilibria.png")
            print("slip equilibria at 600 N m: " + ", ".join(f"{v:.3f}" for v in eq.values()))
            abs_names = [p for p in ("abs", *policies) if p.startswith("abs") and p in policies]
            if abs_names:  # surface-adaptive ABS: estimated vs true peak slip per road
                from vehgym.plots.wheel_slip import figure_peak_estimates

                pk = figure_peak_estimates(out / "peak_estimates.png", abs_names[0])
                (out / "peak_estimates.json").write_text(json.dumps(pk, indent=2))
        if env_id == "LateralTracking-v0":
            from vehgym.plots.lateral import paper_figures as lateral_figures

            peaks = lateral_figures(paper, out)
            (out / "figures.json").write_text(json.dumps(peaks, indent=2))

        if env_id == "Platoon-v0":
            from vehgym.plots.platoon import string_figures

            for name in string_figures(out):
                print(f"Platoon-v0 figure: {out / name}")
        if env_id == "Platoon-v0" and {"flocking", "flocking-stable"} <= set(policies):
            # formation paper Figs. 6-9 and Table 2 (vehgym/plots/platoon_formation.py)
            from vehgym.plots.platoon_formation import paper_figures as formation_figures

            table = formation_figures(out / "formation")
            (out / "formation_table2.json").write_text(json.dumps(table, indent=2))
            for name, row in table.items():
                paper_row = row["paper"]
                print(
                    f"formation {name}: CT {row['CT_s']:.2f} s (paper {paper_row['CT']:g}), "
                    f"AMSTE {row['AMSTE_mps']:.2f} m/s (paper {paper_row['AMSTE']:g}), "
                    f"MVS {row['MVS_m']:.2f} m (paper {paper_row['MVS']:g}), {row['DS']} "
                    f"(paper {paper_row['DS']})"
                )
    return rows


def _empc_summary(stats: dict) -> str:
    """One readable line about the explicit law (the full numbers are in empc.json)."""

    def g(k: str) -> str:
        v = stats.get(k)
        return "?" if v is None else f"{v:g}"

    cov = stats.get("paper_coverage")
    cov_s = "?" if cov is None else f"{100 * cov:.1f} %"
    return (
        f"explicit MPC: {g('regions')} stored regions; paper scenario: {cov_s} of the solves "
        f"answered by the law ({g('paper_distinct_regions')} distinct regions); fig7 section: "
        f"{g('regions_in_section')} regions (details: empc.json)"
    )


def _write_ray_report(out: Path, run) -> None:
    """``ray_report.json``: episodes retried after a lost worker, episodes lost, where they ran."""
    out.mkdir(parents=True, exist_ok=True)
    report = {
        "episodes": len(run.tasks),
        "wall_s": round(run.wall_s, 2),
        "retried": [{**_task_row(t), "attempts": n} for t, n in run.retried],
        "failed": [{**_task_row(t), "error": why} for t, why in run.failed],
        "workers": run.where,
    }
    (out / "ray_report.json").write_text(json.dumps(report, indent=2))


def _task_row(t) -> dict:
    return {"policy": t.policy, "scenario": t.label or t.scenario, "seed": t.seed}


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    args.ray_reports = {}
    if args.backend == "ray":
        import time

        from vehgym import ray_backend

        t0 = time.perf_counter()
        try:
            ray_backend.init(args.address, args.num_cpus)
        except ConnectionError as e:  # no cluster at --address
            print(f"evaluate.py: error: --address {args.address}: {e}", file=sys.stderr)
            return 2
        import ray

        cpus = ray.cluster_resources().get("CPU", 0)
        print(
            f"ray: {cpus:g} CPUs on {len(ray.nodes())} node(s), ready in "
            f"{time.perf_counter() - t0:.1f} s"
        )
    written = []
    for env_id in args.env_ids:
        run_env(env_id, args)
        written.append(args.out / env_id)
        if env_id in args.ray_reports:
            _write_ray_report(args.out / env_id, args.ray_reports[env_id])
    what = "episodes.csv, summary.json" + ("" if args.no_plots else ", paper.png and figures")
    if args.ray_reports:
        what += ", ray_report.json"
    print("\nwrote " + what + " to: " + ", ".join(str(w) for w in written))
    lost = [t for run in args.ray_reports.values() for t, _ in run.failed]
    if lost:
        print(
            f"evaluate.py: {len(lost)} episode(s) lost after their retries (not in the tables):",
            file=sys.stderr,
        )
        for t in lost:
            print(f"  {t.describe()}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
