"""Explicit MPC (``empc``) of LateralTracking-v0: the piecewise-affine form of ``mpc``.

Same QP as :class:`~vehgym.baselines.lateral_mpc.LateralMPCCore` (Problem 1, tube-tightened
rows, terminal set), viewed as a multi-parametric QP in θ = [x (5), u_prev (1), γ_0..γ_N
(N+1)] (27 parameters at N = 20; the terminal centre x̄ γ_N is affine in θ).  Complete
enumeration is out of reach: the QP has 28 variables and ~400 one-sided rows (SURVEY §2:
ppopt already timed out past 30 constraints), so regions come from **partial enumeration**
(:mod:`vehgym.baselines.explicit_mpc`): the active sets met by the exact QP on closed-loop
parameters (linear model on the paper S-curve and on admissible random curvature sequences,
plus perturbed copies).  Inside a stored region the law is exact (tests: equal to the implicit
MPC within 1e-6).  Where the bounded point location (walk from the last region, then at most
:attr:`LateralEMPC.LIST_TESTS` list tests) finds no region, the law's own mpQP is solved at θ
by DAQP hot-started from the region the walk reached (:meth:`ExplicitLaw.solve`, the machinery
the truck ``empc`` uses: exact, and its optimal active set anchors the next walk); that is
counted (``stats()["fallbacks"]``, ``stats()["coverage"]``).  Only if DAQP fails does the
implicit MPC (with its fallback plan) answer.

Build the stored law (keyed by a hash of the QP, so a design change asks for a rebuild)::

    python -m vehgym.baselines.lateral_empc build [--sequences 60]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .explicit_mpc import AffineQP, ExplicitLaw, active_set_of, affine_qp, solve_exact
from .lateral_guarantee import DATA_DIR, GuaranteeDesign, LateralSets, paper_sets
from .lateral_mpc import LateralMPC, LateralMPCCore

__all__ = ["LateralEMPC", "build_law", "parametric_qp", "pack_theta", "make_empc"]

_VERSION = "1"


def pack_theta(args: dict[str, np.ndarray]) -> np.ndarray:
    """θ = [x, u_prev, γ_0..γ_N] from :meth:`LateralMPCCore.qp_arguments`."""
    return np.concatenate([args["x"], args["u_prev"], args["gamma"]])


def _unpack(theta: np.ndarray) -> dict[str, np.ndarray]:
    return {"x": theta[:5], "u_prev": theta[5:6], "gamma": theta[6:]}


def parametric_qp(core: LateralMPCCore) -> AffineQP:
    """The affine mpQP of the implicit MPC's condensed QP."""

    def qp_of_theta(theta):
        q = core.condensed_qp(_unpack(theta))
        return q.H, q.f, q.A, q.l, q.u

    return affine_qp(qp_of_theta, np.zeros(6 + core.N + 1))


def law_path(sets: LateralSets) -> Path:
    return DATA_DIR / f"lateral_empc_{sets.key}.json"


def law_key(qp: AffineQP) -> str:
    return f"{_VERSION}-{qp.fingerprint()}"


def _closed_loop_thetas(core: LateralMPCCore, sequences: int, seed: int = 0) -> np.ndarray:
    """Parameters met by the implicit MPC on the linear model: the paper S-curve and
    ``sequences`` random admissible (rate-bounded) curvature sequences of 12 s."""
    s, N = core.sets, core.N
    rng = np.random.default_rng(seed)
    profiles = []
    t = np.arange(1200 + N + 1) * s.dt
    profiles.append(
        (np.where((t >= 2) & (t < 10), 0.0025, 0.0) + np.where((t >= 10) & (t < 18), -0.0025, 0))
        * (s.gamma_max / 0.0025)
    )
    for _ in range(sequences):
        n = 480 + N + 1
        g = np.empty(n)
        gk = rng.uniform(-s.gamma_max, s.gamma_max)
        target = gk
        for i in range(n):
            if rng.random() < 0.02:
                target = rng.uniform(-1, 1) * s.gamma_max
            gk += np.clip(target - gk, -s.delta_step, s.delta_step)
            g[i] = gk
        profiles.append(g)
    out = []
    for g in profiles:
        x = s.xbar * g[0]
        u = 0.0
        for k in range(g.size - N - 1):
            args = core.qp_arguments(x, g[k : k + N + 1], u)
            out.append(pack_theta(args))
            u = core.solve_args(args)
            x = s.A @ x + s.B[:, 0] * u + s.E[:, 0] * g[k]
    return np.array(out)


def build_law(
    sets: LateralSets | None = None,
    sequences: int = 60,
    perturbations: int = 3,
    path: Path | None = None,
    progress: bool = True,
) -> tuple[ExplicitLaw, dict]:
    """Enumerate active sets on closed-loop and perturbed parameters; build and store the law."""
    from tqdm.auto import tqdm

    sets = sets or paper_sets()
    t0 = time.perf_counter()
    core = LateralMPCCore(sets)
    qp = parametric_qp(core)
    T = _closed_loop_thetas(core, sequences)
    rng = np.random.default_rng(12345)
    spread = T.std(axis=0) + 1e-12
    S = np.vstack(
        [T] + [T + rng.normal(size=T.shape) * 0.05 * spread for _ in range(perturbations)]
    )
    counts: dict[tuple[int, ...], int] = {}
    failed = 0
    for th in tqdm(S, desc="empc active sets", disable=not progress, leave=False):
        z, flag = solve_exact(qp, th)
        if flag <= 0:
            failed += 1
            continue
        a = active_set_of(qp, th, z)
        counts[a] = counts.get(a, 0) + 1
    active = list(counts)
    law = ExplicitLaw(qp, active, [counts[a] for a in active], n_out=1)
    meta = {
        "design_key": sets.key,
        "closed_loop_points": int(T.shape[0]),
        "sample_points": int(S.shape[0]),
        "active_sets_found": len(active),
        "regions": law.n_regions,
        "degenerate_sets": law.n_degenerate,
        "qp_failures": failed,
        "theta_dim": int(T.shape[1]),
        "qp_variables": int(qp.H.shape[0]),
        "qp_rows": int(qp.G.shape[0]),
        "offline_s": round(time.perf_counter() - t0, 2),
    }
    law.save(path or law_path(sets), law_key(qp), meta)
    return law, meta


class LateralEMPC(LateralMPC):
    """Explicit MPC: point location + affine map; the law's hot-started QP where no stored
    region is found; the implicit MPC only if that QP fails."""

    #: Region tests after a failed walk before the QP answers (as ``TruckEMPC.LIST_TESTS``)
    LIST_TESTS = 8

    def __init__(self, design: GuaranteeDesign | None = None, name: str = "empc") -> None:
        super().__init__(design, name=name)
        self.law: ExplicitLaw | None = None
        self._law_for: str | None = None
        self.meta: dict = {}
        self.regions: list[int] = []
        self.fallbacks = 0
        self.outside = 0

    def reset(self, env) -> None:
        super().reset(env)
        assert self.core is not None
        if self._law_for != self.core.sets.key:
            qp = parametric_qp(self.core)
            path = law_path(self.core.sets)
            stored = ExplicitLaw.load_active_sets(path, law_key(qp))
            if stored is None:
                raise FileNotFoundError(
                    f"no explicit law for this design in {path}; build it with "
                    "`python -m vehgym.baselines.lateral_empc build`"
                )
            active, counts, self.meta = stored
            self._law0 = ExplicitLaw(qp, active, counts, n_out=1)
            self._law_for = self.core.sets.key
        # own point-location state and DAQP workspace per episode, the regions shared
        self.law = self._law0.fresh()
        self.law.max_list_tests = self.LIST_TESTS
        self.regions = []
        self.fallbacks = 0
        self.outside = 0

    def solve_qp(self, args: dict[str, np.ndarray]) -> float:
        assert self.law is not None
        du, j, source = self.law.solve(pack_theta(args))
        self.regions.append(j)
        if source != ExplicitLaw.LOCATED:
            self.fallbacks += 1
            self.outside += source != ExplicitLaw.QP_IN_REGION
        if du is None:  # DAQP failed on the law's QP: the implicit MPC and its fallback plan
            return super().solve_qp(args)
        self.n_solves += 1
        return float(args["u_prev"][0] + du[0])

    def stats(self) -> dict[str, float]:
        s = super().stats()
        n = len(self.regions)
        s["solves"] = float(n)
        s["fallbacks"] = float(self.fallbacks)
        s["outside"] = float(self.outside)
        s["coverage"] = float(1 - self.fallbacks / n) if n else float("nan")
        s["regions"] = float(self.law.n_regions) if self.law else 0.0
        return s


def make_empc() -> LateralEMPC:
    return LateralEMPC()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m vehgym.baselines.lateral_empc",
        description="Build the stored explicit MPC law of LateralTracking-v0 (paper point).",
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="write vehgym/baselines/data/lateral_empc_<key>.json")
    b.add_argument("--sequences", type=int, default=60, help="random admissible sequences")
    b.add_argument("--perturbations", type=int, default=3, help="perturbed copies per point")
    args = ap.parse_args(argv)
    _, meta = build_law(sequences=args.sequences, perturbations=args.perturbations)
    print(", ".join(f"{k} {v}" for k, v in meta.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
