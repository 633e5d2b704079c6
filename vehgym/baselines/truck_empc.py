"""Explicit MPC (``empc``) for TruckRollover-v0: the piecewise-affine form of ``mpc``.

Same design and QP as :class:`~vehgym.baselines.truck_mpc.TruckMPC` (ARS + DBC, preview), so the
law is *identical to the implicit MPC wherever it answers* (the paper's claim, spec §4.2, A18).
The mpQP parameter is θ = [x (6), u_prev (3), Y_ref preview (H_p), δ_f preview (H_p),
u_min (3), u_max (3), ŵ (4)] (the state-dependent Eq. 25 rear-steer bound enters through
u_min/u_max; ŵ, the estimator's disturbance estimate, only for the offset-free design, whose
laws are ``truck_empc_of_v<speed>.json``; ``empc-paper`` uses the estimator-free laws).
Regions come from partial enumeration (:mod:`vehgym.baselines.explicit_mpc`).  Where the
bounded point location (a walk of at most 16 facets from the last region, then
:attr:`TruckEMPC.LIST_TESTS` list tests: 8 by default) finds no region, the law's own mpQP is
solved at θ by DAQP hot-started from the region the walk reached (exact, ~10-40 µs replayed;
:meth:`ExplicitLaw.solve`) and counted (``stats()["fallbacks"]``; ``stats()["outside"]``: of
those, θ in no stored region); only if DAQP fails does the implicit MPC answer.  Each sample is
one compiled call (:mod:`vehgym.baselines._truck_empc_kernel`: the Kalman update, θ, the point
location, the affine law and the action), a miss returns to Python for DAQP's call only (its
glue before and after is compiled, :mod:`vehgym.baselines._law_miss`).

One stored law needs one prediction model, so the explicit MPC is **speed-scheduled**: a law per
design speed in :data:`SPEED_BANDS` (the randomized family's 12–18 m/s; the paper's 15 m/s is one
of them), and each episode uses the law nearest the scenario's speed.  An explicitly given
design (with ``v_design`` set) uses that one law only.

Build the stored laws (each keyed by a hash of its QP, so a design change asks for a rebuild)::

    python -m vehgym.baselines.truck_empc build [--speeds 12 13.5 15 16.5 18] [--seeds 240] [--paper]

(defaults: 240 randomized closed loops and 1 perturbed copy of each parameter for the
offset-free laws, 40 and 4 for ``--paper``: what the stored files were built with).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import _truck_empc_kernel as _kernel
from ._truck_empc_kernel import FusedBuffers, truck_empc_finish, truck_empc_step
from .explicit_mpc import AffineQP, ExplicitLaw, active_set_of, affine_qp, solve_exact
from .truck_mpc import PAPER_DESIGN, TruckMPC, TruckMPCDesign

__all__ = [
    "TruckEMPC",
    "SpeedBandWarning",
    "build_law",
    "DATA_DIR",
    "EMPC_DESIGN",
    "EMPC_PAPER_DESIGN",
]

DATA_DIR = Path(__file__).resolve().parent / "data"
SPEED_BANDS = (12.0, 13.5, 15.0, 16.5, 18.0)
EMPC_DESIGN = TruckMPCDesign(v_design=15.0)  # the paper's speed, offset-free (estimator)
EMPC_PAPER_DESIGN = replace(PAPER_DESIGN, v_design=15.0)  # no estimator: the printed design


def law_path_for(v_design: float, offset_free: bool = True) -> Path:
    """Stored-law file of the explicit MPC designed at ``v_design`` m/s (``_of``: with the
    estimator's disturbance parameter; without: the paper design)."""
    return DATA_DIR / f"truck_empc{'_of' if offset_free else ''}_v{v_design:.1f}.json"


_VERSION = "1"

# Laws built in this process, keyed by (file, QP hash): the regions are computed once per
# process (and cached on disk across processes, ExplicitLaw.cached); controllers get a
# :meth:`ExplicitLaw.fresh` view.
_LAW_CACHE: dict[tuple[str, str], tuple[ExplicitLaw, dict]] = {}
_QP_CACHE: dict[tuple, tuple[AffineQP, str]] = {}


def pack_theta(args: dict[str, np.ndarray]) -> np.ndarray:
    """θ from :meth:`TruckMPC.qp_arguments`' dict (with ``w``, the disturbance estimate, last)."""
    parts = [
        args["x"],
        args["u_prev"],
        args["y_ref"],
        args["delta_f"],
        args["u_min"],
        args["u_max"],
    ]
    if "w" in args:
        parts.append(args["w"])
    return np.concatenate(parts)


def _unpack(theta: np.ndarray, nu: int, Hp: int, nw: int = 0) -> dict[str, np.ndarray]:
    i = 0
    out = {}
    blocks = [
        ("x", 6),
        ("u_prev", nu),
        ("y_ref", Hp),
        ("delta_f", Hp),
        ("u_min", nu),
        ("u_max", nu),
    ]
    if nw:
        blocks.append(("w", nw))
    for name, n in blocks:
        out[name] = theta[i : i + n]
        i += n
    return out


def parametric_qp(ctrl: TruckMPC) -> AffineQP:
    """The affine mpQP of a bound (reset) TruckMPC (its references and disturbance preview are
    affine in θ, the LTR target of the offset-free design included)."""
    nu, Hp = ctrl._nu, ctrl.design.Hp
    nw = ctrl.kf.nw if ctrl.kf is not None else 0
    dim = 6 + 3 * nu + 2 * Hp + nw

    def qp_of_theta(theta):
        a = _unpack(theta, nu, Hp, nw)
        assert ctrl.mpc is not None, "parametric_qp needs a bound (reset) TruckMPC"
        q = ctrl.mpc.condensed_qp(
            a["x"],
            a["u_prev"],
            ctrl.references(a),
            ctrl.d_preview(a),
            u_bounds=(a["u_min"], a["u_max"]),
        )
        return q.H, q.f, q.A, q.l, q.u

    center = np.zeros(dim)
    center[6 + nu + 2 * Hp : 6 + 2 * nu + 2 * Hp] = -1.0  # u_min
    center[6 + 2 * nu + 2 * Hp :] = 1.0  # u_max
    return affine_qp(qp_of_theta, center)


def law_key(qp: AffineQP) -> str:
    return f"{_VERSION}-{qp.fingerprint()}"


def _collect_thetas(
    design: TruckMPCDesign, seeds: int, env_kwargs: dict, progress: bool = False
) -> list[np.ndarray]:
    """Closed-loop parameters of the implicit MPC, one (solves, dim) array per episode, in
    order: the paper manoeuvre at the design speed and ``seeds`` randomized scenarios with
    speeds within ±0.75 m/s of it.  The scenarios come from their own generator
    (``np.random.default_rng(0)``), not from the env's seeded draw the evaluation uses (seeds
    1000-1019) or the off-paper benchmark (200-249); the env seeds 0..N passed here only drive
    the parameter mismatch and noise: for the offset-free design every second randomized run
    has the env's ``param_randomization=0.2`` and ``sensor_noise=1`` (so ŵ moves)."""
    import gymnasium as gym

    from ..envs.truck_scenarios import TruckScenario
    from ..evaluation import rollout

    thetas: list[np.ndarray] = []

    class Recorder(TruckMPC):
        def solve_qp(self, args):
            thetas.append(pack_theta(args))
            return super().solve_qp(args)

    from tqdm.auto import tqdm

    if design.v_design is None:
        raise ValueError("an explicit law is built for one design speed: set design.v_design")
    v = design.v_design
    rng = np.random.default_rng(0)
    scenarios = [dataclasses.replace(TruckScenario(), v0=v)]
    for _ in range(seeds):
        sc = TruckScenario.sample(rng)
        scenarios.append(dataclasses.replace(sc, v0=float(rng.uniform(v - 0.75, v + 0.75))))
    episodes: list[np.ndarray] = []
    for seed, sc in enumerate(tqdm(scenarios, desc="closed loop", disable=not progress)):
        kw = dict(env_kwargs)
        if design.estimator is not None and seed % 2 == 1:
            kw = {"param_randomization": 0.2, "sensor_noise": 1.0, **kw}
        env = gym.make("TruckRollover-v0", scenario=sc, **kw)
        thetas.clear()
        rollout(env, Recorder(design), seed=seed)
        episodes.append(np.array(thetas))
    return episodes


def build_law(
    design: TruckMPCDesign | None = None,
    seeds: int = 240,
    perturbations: int = 1,
    env_kwargs: dict | None = None,
    path: Path | None = None,
    progress: bool = True,
) -> tuple[ExplicitLaw, dict]:
    """Enumerate active sets on closed-loop and perturbed parameters, build and store the law."""
    import gymnasium as gym
    from tqdm.auto import tqdm

    design = design or EMPC_DESIGN
    if design.v_design is None:
        raise ValueError("an explicit law needs a fixed design speed (TruckMPCDesign.v_design)")
    env_kwargs = env_kwargs or {}
    t0 = time.perf_counter()
    env = gym.make("TruckRollover-v0", **env_kwargs)
    env.reset(seed=0)
    ctrl = TruckMPC(design)
    ctrl.reset(env)
    qp = parametric_qp(ctrl)
    episodes = _collect_thetas(design, seeds, env_kwargs, progress)
    T = np.vstack(episodes)
    rng = np.random.default_rng(12345)
    spread = T.std(axis=0)
    nu = ctrl._nu
    samples = [T]
    for _ in range(perturbations):
        P = T + rng.normal(size=T.shape) * 0.05 * spread
        # keep the bounds consistent (lo <= hi) and the brake bounds as designed
        lo_i = 6 + nu + 2 * design.Hp
        P[:, lo_i : lo_i + nu] = T[:, lo_i : lo_i + nu]
        P[:, lo_i + nu :] = T[:, lo_i + nu :]
        samples.append(P)
    S = np.vstack(samples)
    counts: dict[tuple[int, ...], int] = {}
    failed = 0
    seq: list[tuple[int, ...] | None] = []  # the closed-loop active sets, in order
    for th in tqdm(S, desc="empc active sets", disable=not progress, leave=False):
        z, flag = solve_exact(qp, th)
        if flag <= 0:
            failed += 1
            seq.append(None)
            continue
        a = active_set_of(qp, th, z)
        counts[a] = counts.get(a, 0) + 1
        seq.append(a)
    sets = list(counts)
    index = {a: i for i, a in enumerate(sets)}
    # Region-to-region transitions of consecutive closed-loop solves (the point location's
    # candidate lists when the walk misses): pairs within one episode, counted.
    moves: dict[tuple[int, int], int] = {}
    start = 0
    for ep in episodes:
        for k in range(start + 1, start + len(ep)):
            before, after = seq[k - 1], seq[k]
            if before is not None and after is not None and before != after:
                key = (index[before], index[after])
                moves[key] = moves.get(key, 0) + 1
        start += len(ep)
    transitions = [(i, j, n) for (i, j), n in moves.items()]
    law = ExplicitLaw(qp, sets, [counts[s] for s in sets], n_out=nu, transitions=transitions)
    meta = {
        "design": dataclasses.asdict(design),
        "closed_loop_runs": len(episodes),
        "closed_loop_points": int(T.shape[0]),
        "transitions": len(transitions),
        "sample_points": int(S.shape[0]),
        "active_sets_found": len(sets),
        "regions": law.n_regions,
        "degenerate_sets": law.n_degenerate,
        "qp_failures": failed,
        "theta_dim": int(T.shape[1]),
        "qp_rows": int(qp.G.shape[0]),
        "offline_s": round(time.perf_counter() - t0, 2),
    }
    path = path or law_path_for(design.v_design, design.estimator is not None)
    law.save(path, law_key(qp), meta)
    return law, meta


class SpeedBandWarning(UserWarning):
    """The scenario's speed lies outside every stored explicit law's band (empc falls back)."""


class TruckEMPC(TruckMPC):
    """Explicit MPC: point location + affine map; the law's mpQP (hot-started DAQP) elsewhere.

    With ``design=None`` the law is chosen per episode from :data:`SPEED_BANDS` (nearest to the
    scenario speed); a given design (its ``v_design`` set) uses its one law.

    Speed band: each law was built on closed-loop data within ``BAND_HALF_WIDTH`` (0.75 m/s) of
    its design speed, so it is valid for scenario speeds within that of a stored law.  Outside
    (e.g. a 25 m/s scenario) the scheduled controller (``design=None``, the registered ``empc``)
    **warns** (:class:`SpeedBandWarning`) **and runs the implicit MPC of the scenario's true
    speed** for the whole episode: ``stats()["out_of_band"]`` is 1 and every solve counts as a
    fallback.  A controller given one design keeps its law there (it warns; uncovered steps fall
    back one by one, counted).  A stored law whose QP differs from this design's (other nominal
    parameters, ``dt`` or design) is refused with a ``ValueError`` that says how to build one.
    """

    lazy_qp = True  # the implicit MPC's QP only answers if DAQP fails on the law's mpQP
    #: Scenario speeds within this of a law's design speed use that law, m/s (the build's
    #: closed-loop scenarios span ±0.75 m/s around each design speed, _collect_thetas).
    BAND_HALF_WIDTH = 0.75
    #: Region tests after a failed walk before the hot-started QP answers (0: none).  Inside
    #: the fused kernel a test costs 1-3 µs, while a QP answer (Python, DAQP) costs 0.05-0.3 ms
    #: in the closed loop; over the paper scenario and 20 held-out seeds 8 tests cut the QP
    #: answers from 85 to 40 of 7875 and the CPU p99 by 10-25 % in four interleaved runs
    #: under load (16: 39 answers, the same tail; README "Explicit law tail").  On the
    #: Python path (before the fused kernel) the lists cost more than they saved.
    LIST_TESTS = 8
    #: One compiled call per sample (:mod:`vehgym.baselines._truck_empc_kernel`: observation,
    #: Kalman update, θ, point location, affine map, action); a miss returns to Python for the
    #: law's QP.  False: the Python path (the same answers to rounding; for A/B timings).  An
    #: instance or subclass that overrides ``solve_qp`` (to see every parameter) also runs the
    #: Python path, as does a law with the scan location.
    FUSED = True
    #: On the fused path, a miss's glue around DAQP compiled too
    #: (:meth:`ExplicitLaw.solve_missed_into`: f = Fθ + f0, the working set, the region by
    #: hash lookup, the anchor); False: :meth:`ExplicitLaw.solve_missed` (Python; the same
    #: decisions, tested).
    COMPILED_MISS = True

    def __init__(
        self,
        design: TruckMPCDesign | None = None,
        law_path: Path | None = None,
        name: str = "empc",
        scheduled: bool | None = None,
    ) -> None:
        if design is not None and design.v_design is None:
            raise ValueError("TruckEMPC needs a design with a fixed v_design (one law per speed)")
        super().__init__(design or EMPC_DESIGN, name=name)
        self.scheduled = (design is None and law_path is None) if scheduled is None else scheduled
        self.law_path = law_path
        self._fixed_v = self.design.v_design
        self.law: ExplicitLaw | None = None
        self._laws: dict[float, tuple[ExplicitLaw, dict]] = {}
        self.regions: list[int] = []
        self.sources: list[int] = []
        self.fallbacks = 0  # solves a QP answered (no stored region found by point location)
        self.outside = 0  # ... of them, θ in no stored region (or DAQP failed)
        self.out_of_band = False
        self._fz: FusedBuffers | None = None

    def _law_speed(self, v0: float) -> float | None:
        """Design speed of the law valid at scenario speed ``v0`` (None: outside every band)."""
        speeds = SPEED_BANDS if self.scheduled else (self._fixed_v,)
        v = min(speeds, key=lambda b: abs(b - v0) if b is not None else math.inf)
        assert v is not None
        return v if abs(v - v0) <= self.BAND_HALF_WIDTH + 1e-9 else None

    def reset(self, env) -> None:
        u = env.unwrapped
        if u.scenario is not None:
            v_law = self._law_speed(float(u.scenario.v0))
            outside = v_law is None
            # A scheduled controller (the registered empc) falls back to the implicit MPC of
            # the true speed; an explicitly chosen single law keeps running (its uncovered
            # steps fall back one by one), with the same warning.
            self.out_of_band = outside and self.scheduled
            if outside:
                speeds = SPEED_BANDS if self.scheduled else (self._fixed_v,)
                what = (
                    "running the implicit MPC at the true speed for this episode (counted in "
                    "stats()['out_of_band'] and ['fallbacks'])"
                    if self.scheduled
                    else "the chosen law may not cover it (uncovered steps fall back, counted)"
                )
                warnings.warn(
                    f"{self.name}: scenario speed {u.scenario.v0:g} m/s is outside the explicit "
                    f"laws' speed bands ({', '.join(f'{b:g}' for b in speeds)} m/s "
                    f"± {self.BAND_HALF_WIDTH:g}); {what}",
                    SpeedBandWarning,
                    stacklevel=2,
                )
                if not self.scheduled:
                    v_law = self._fixed_v
            if v_law != self.design.v_design:
                # None: TruckMPC builds its model at the scenario's speed (the implicit MPC).
                self.design = dataclasses.replace(self.design, v_design=v_law)
                self.law = None
        super().reset(env)
        self.regions = []
        self.sources = []  # ExplicitLaw.solve's answer source per solve
        self.fallbacks = 0
        self.outside = 0
        if self.env.scenario is None or self.out_of_band:
            return
        v_design = self.design.v_design
        assert v_design is not None  # in band: the schedule above fixed it
        v = v_design
        if v not in self._laws:
            path = self.law_path or law_path_for(v, self.design.estimator is not None)
            qkey = (self.design, self._p, float(v))
            if qkey not in _QP_CACHE:  # the affine mpQP: ~100 condensed QPs to recover it
                qp_new = parametric_qp(self)
                _QP_CACHE[qkey] = (qp_new, law_key(qp_new))
            qp, lkey = _QP_CACHE[qkey]
            key = (str(path), lkey)
            if key not in _LAW_CACHE:
                stored = ExplicitLaw.load_active_sets(path, key[1], with_transitions=True)
                if stored is None:
                    self._raise_no_law(path, key[1], v)
                assert stored is not None
                sets, counts, meta = stored
                moves = meta.pop("transitions")
                law, source = ExplicitLaw.cached(
                    path.stem, key[1], qp, sets, counts, n_out=self._nu, transitions=moves
                )
                _LAW_CACHE[key] = (law, {**meta, "regions_from": source})
            self._laws[v] = _LAW_CACHE[key]
        if self.law is None or self.law.qp is not self._laws[v][0].qp:
            self.law = self._laws[v][0]
        self.meta = self._laws[v][1]
        self.law = self.law.fresh()  # a new episode: no anchor for the walk
        self.law.max_list_tests = self.LIST_TESTS
        self._fz = None
        hooked = "solve_qp" in self.__dict__ or type(self).solve_qp is not TruckEMPC.solve_qp
        if self.FUSED and not hooked and self.law.n_regions:
            u = self.env
            steps = int(round(u.scenario.duration / u.dt))
            fz = FusedBuffers(self, steps // self._every + 2)
            # the Python-side state attributes are views of the kernel's buffers
            self._fz, self._u_prev, self._w_est = fz, fz.u_prev, fz.w
            if self.kf is not None:
                self.kf._z = fz.z
            if not _WARMED:  # load the compiled kernels now, not inside the first solves
                _warm(fz, self.law)

    def _raise_no_law(self, path: Path, key: str, v: float) -> None:
        paper = " --paper" if self.design.estimator is None else ""
        if not path.exists():
            raise FileNotFoundError(
                f"{self.name}: no stored explicit law at {path}; build it with "
                f"`python -m vehgym.baselines.truck_empc build --speeds {v:g}{paper}`"
            )
        import json

        stored_key = json.loads(path.read_text()).get("key")
        raise ValueError(
            f"{self.name}: the stored law {path.name} was built for another design (QP "
            f"fingerprint {stored_key} != {key}): the env's nominal_params, dt or the MPC design "
            "differ from the defaults it was built with.  Build a law for this design with "
            "vehgym.baselines.truck_empc.build_law(design, env_kwargs={...the env's kwargs...}, "
            "path=...) and use TruckEMPC(design, law_path=path), or use the implicit 'mpc'"
        )

    def solve_qp(self, args: dict[str, np.ndarray]) -> np.ndarray:
        if self.out_of_band:
            self.regions.append(-1)
            self.sources.append(ExplicitLaw.QP_FAILED)  # (the implicit MPC answers)
            self.fallbacks += 1
            return super().solve_qp(args)
        theta = pack_theta(args)
        assert self.law is not None, "reset(env) loads the law"
        # Stored region (walk, then LIST_TESTS list tests), else the law's own mpQP at θ
        # by DAQP hot-started from the region the walk reached (exact; its optimal active set
        # names the stored region, if any, that the next walk starts from).
        du, j, source = self.law.solve(theta)
        self.regions.append(j)
        self.sources.append(source)
        if source != ExplicitLaw.LOCATED:
            self.fallbacks += 1
            self.outside += source != ExplicitLaw.QP_IN_REGION
        if du is not None:
            return args["u_prev"] + du
        return self._implicit_answer(args, theta)

    def _implicit_answer(self, args: dict[str, np.ndarray], theta: np.ndarray) -> np.ndarray:
        """DAQP failed on the law's QP: the implicit MPC (with its fallback plan) answers, and
        the next walk is anchored on its solution's active set (z = [ΔU, slack])."""
        assert self.law is not None
        u0 = TruckMPC.solve_qp(self, args)
        sol = self.last_solution
        assert sol is not None  # solve_qp just set it
        dU = np.diff(sol.U, axis=0, prepend=np.asarray(args["u_prev"], float)[None, :])
        z = np.concatenate([dU.ravel(), sol.slack])
        self.law.anchor(theta, active_set_of(self.law.qp, theta, z))
        return u0

    def _solve(self, obs: np.ndarray) -> np.ndarray:
        """One sample: with the fused kernel, one compiled call (a miss: the law's QP here,
        then the compiled action); otherwise the Python path (TruckMPC._solve)."""
        fz, law = self._fz, self.law
        if fz is None or type(law) is not ExplicitLaw or law.method != "bounded":
            return super()._solve(obs)
        k = self.env._k
        s = k // self._every  # (no divmod: its tuple is a GC-tracked allocation per solve)
        tab = fz.tab
        if (
            k % self._every or s >= tab.shape[0]
        ):  # off the sample grid (a caller that skipped steps)
            tab, s = fz.table_at(np.array([k])), 0
        j = truck_empc_step(
            obs,
            s,
            tab,
            fz.fb,
            fz.ci,
            fz.act,
            law._ist,
            law._lw,
            law._lf,
            law._li,
            law._lay,
            law.max_walk,
            law.tol,
            law.max_list_tests,
        )
        if self._x_est is None:
            self._x_est = fz.x
        if j >= 0:
            self.regions.append(j)
            self.sources.append(ExplicitLaw.LOCATED)
            return fz.act.copy()
        # a miss: θ is in fz.theta, b(θ) in the law's work buffer; the law's QP (DAQP, its
        # glue compiled) writes u = u_prev + Δu into fz.u
        if self.COMPILED_MISS:
            j, source = law.solve_missed_into(fz.theta, fz.u_prev, fz.u)
            u = fz.u
        else:
            du, j, source = law.solve_missed(fz.theta)
            if du is not None:
                u = fz.u_prev + du
        self.regions.append(j)
        self.sources.append(source)
        self.fallbacks += 1
        self.outside += source != ExplicitLaw.QP_IN_REGION
        if source == ExplicitLaw.QP_FAILED:
            theta = fz.theta.copy()
            nw = self.kf.nw if self.kf is not None else 0
            u = self._implicit_answer(_unpack(theta, self._nu, self.design.Hp, nw), theta)
        truck_empc_finish(
            np.ascontiguousarray(u, dtype=np.float64), obs, s, tab, fz.fb, fz.ci, fz.act
        )
        return fz.act.copy()

    def stats(self) -> dict[str, float]:
        s = super().stats()
        n = len(self.regions)
        s["solves"] = float(n)
        s["fallbacks"] = float(self.fallbacks)
        s["outside"] = float(self.outside)
        s["walk_misses"] = float(self.law.walk_misses) if self.law else 0.0
        s["coverage"] = float(1 - self.fallbacks / n) if n else float("nan")
        s["regions"] = float(self.law.n_regions) if self.law and not self.out_of_band else 0.0
        s["out_of_band"] = float(self.out_of_band)
        return s


_WARMED: list[bool] = []


def _warm(fz: FusedBuffers, law: ExplicitLaw) -> None:
    """Run both kernels once on copies of the buffers (numba loads its cache at the first call
    of each signature: ~25 ms that would otherwise land in the first timed solve and miss)."""
    obs = np.zeros(fz.ci.max() + 1)
    obs[fz.ci[_kernel.C_IVX]] = 10.0
    fb, act, tab = fz.fb.copy(), fz.act.copy(), fz.tab.copy()
    args = (law._ist.copy(), law._lw.copy(), law._lf, law._li, law._lay)
    truck_empc_step(obs, 0, tab, fb, fz.ci, act, *args, law.max_walk, law.tol, 0)
    truck_empc_finish(np.zeros(fz.u_prev.size), obs, 0, tab, fb, fz.ci, act)
    law.warm_compiled_miss(fz.u_prev.size)  # law._hot untouched: no DAQP solve
    _WARMED.append(True)


def make_empc() -> TruckEMPC:
    return TruckEMPC()


def make_empc_paper() -> TruckEMPC:
    """``empc`` without the estimator (the printed design; laws ``truck_empc_v<speed>.json``)."""
    return TruckEMPC(EMPC_PAPER_DESIGN, name="empc-paper", scheduled=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m vehgym.baselines.truck_empc",
        description="Build the stored explicit MPC law.",
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser(
        "build", help="enumerate regions and write vehgym/baselines/data/truck_empc_v<speed>.json"
    )
    b.add_argument(
        "--speeds", type=float, nargs="+", default=list(SPEED_BANDS), help="design speeds, m/s"
    )
    b.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="randomized closed-loop scenarios per speed (default 240; 40 with --paper)",
    )
    b.add_argument(
        "--paper",
        action="store_true",
        help="build the laws of the design without the estimator (empc-paper)",
    )
    b.add_argument(
        "--perturbations",
        type=int,
        default=None,
        help="perturbed copies of every closed-loop parameter (default 1; 4 with --paper)",
    )
    args = ap.parse_args(argv)
    for v in args.speeds:
        if v <= 2:
            ap.error(f"design speed must exceed 2 m/s, got {v}")
        _, meta = build_law(
            dataclasses.replace(EMPC_PAPER_DESIGN if args.paper else EMPC_DESIGN, v_design=v),
            seeds=args.seeds if args.seeds is not None else (40 if args.paper else 240),
            perturbations=(
                args.perturbations if args.perturbations is not None else (4 if args.paper else 1)
            ),
        )
        print(
            f"v_design {v:5.1f} m/s: "
            + ", ".join(f"{k} {val}" for k, val in meta.items() if k != "design")
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
