"""One compiled call per sample of the truck explicit MPC (``empc``, ``empc-paper``).

:meth:`TruckEMPC._solve <vehgym.baselines.truck_empc.TruckEMPC._solve>` on the Python path is
a chain of small numpy calls (observation → state, Kalman update, previews, θ assembly, point
location, affine map, brake gating, the applied input for the next Kalman step): ~30 calls,
each allocating, and after the env step their code and data are cold, so in the closed loop a
solve cost 2-3x the same work replayed back to back.  :func:`truck_empc_step` does all of it in
one numba call on preallocated buffers; only a point-location miss returns to Python (the
law's hot-started QP, :meth:`~vehgym.baselines.explicit_mpc.ExplicitLaw.solve_missed_into`:
DAQP's call between two compiled ones, :mod:`vehgym.baselines._law_miss`), which then
finishes with :func:`truck_empc_finish`.

The implicit MPC (``mpc``, ``ars-mpc``, ``mpc-paper``: ``TruckMPC.FUSED``) uses the same first
half: :func:`truck_mpc_vectors` builds θ the same way and from it the condensed QP's vectors
f, l, u (``LinearMPC._qp_vectors`` for the truck's references and disturbance preview, on the
LinearMPC's own matrices copied once per episode into :class:`QPBuffers`); DAQP solves in
Python on its persistent hot-started model; :func:`truck_mpc_finish` forms the plan, checks
it against the hard bounds (LinearMPC's projection runs in Python only if it fails) and
writes the action.  Python path: TruckMPC.estimate → qp_arguments → LinearMPC.solve →
to_action, ~430 Python and numpy calls (0.3-0.4 ms against ~0.07 ms; README "Speed").

The arithmetic is the Python path's, operation for operation (the same left-to-right products,
``np.clip`` as max-then-min, the float32 action stores), except the Kalman filter's matrix-vector
products, which numpy hands to BLAS (another summation order): the two paths agree to rounding
(tests: closed-loop inputs within 1e-12 over the paper scenario and held-out seeds).  The
scenario signals come from the scenario object itself: :func:`signal_table` evaluates them at
reset on every sample time with the Python path's exact time formula (``k · dt + Ts · i``).

Buffers (built by :class:`FusedBuffers`):

* ``fb`` float64: the constants (Kalman matrices Aa, Ba, Bma, L, Ca; the reference governor's
  reach; scalars) then the state (filter state z, u_prev, the applied input, the applied δ_f, θ,
  scratch); offsets in ``ci``;
* ``ci`` int64: sizes, observation indices, offsets (``C_*``);
* ``tab`` float64 (samples, 2 + 2 H_p): per sample Y_ref(t), δ_f(t), the Y_ref preview, the
  δ_f preview;
* ``act`` float32 (3): the env action.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._point_location import I_QPLAST, law_za, locate_step, pack_blocks

__all__ = [
    "FusedBuffers",
    "QPBuffers",
    "truck_empc_step",
    "truck_empc_finish",
    "truck_mpc_vectors",
    "truck_mpc_finish",
    "signal_table",
]

# ci entries
(
    C_NX,
    C_NW,
    C_NY,
    C_NU,
    C_NM,
    C_HP,
    C_DIM,
    C_KF,
    C_GOV,
    C_IVY,
    C_ILAT,
    C_IR,
    C_IPSI,
    C_IP,
    C_IPHI,
    C_IVX,
    C_ILTR,
    C_AA,
    C_BA,
    C_BMA,
    C_L,
    C_CA,
    C_REACH,
    C_SCAL,
    C_Z,
    C_UPREV,
    C_UAPP,
    C_DFAPP,
    C_THETA,
    C_Y,
    C_ZT,
    C_STARTED,
    C_U,
    C_SIZE,
) = range(34)
# scalars at fb[ci[C_SCAL] + ...]
S_LR, S_AMAX, S_DRMAX, S_RHOMAX, S_DRENV, S_GMU, S_TW, S_RW, S_BTM = range(9)


def signal_table(
    scenario, dt: float, Ts: float, Hp: int, steps: np.ndarray, preview: bool
) -> np.ndarray:
    """(len(steps), 2 + 2 Hp) table of the scenario signals the MPC reads at env step k (time
    k · dt, the env's ``time``), one row per entry of ``steps``: Y_ref(t), δ_f(t), Y_ref at
    t + Ts · (1..Hp), δ_f at t + Ts · (0..Hp-1) (``preview`` False: all at t), the same
    expressions as :meth:`TruckMPC.qp_arguments` (vectorized: equal bit for bit, tested)."""
    t = np.asarray(steps, dtype=np.int64) * dt
    samples = t.size
    if preview:
        t_r = t[:, None] + Ts * np.arange(1, Hp + 1)[None, :]
        t_d = t[:, None] + Ts * np.arange(Hp)[None, :]
    else:
        t_r = t_d = np.repeat(t[:, None], Hp, axis=1)
    out = np.empty((samples, 2 + 2 * Hp))
    out[:, 0] = scenario.y_ref(t)
    out[:, 1] = scenario.delta_f(t)
    out[:, 2 : 2 + Hp] = scenario.y_ref(t_r)
    out[:, 2 + Hp :] = scenario.delta_f(t_d)
    return out


class FusedBuffers:
    """The preallocated buffers of one :class:`TruckEMPC` episode (module docstring).

    Args:
        ctrl: a reset :class:`~vehgym.baselines.truck_empc.TruckEMPC` (design, filter, env).
        samples: rows of the signal table (the episode's samples).
    """

    def __init__(self, ctrl, samples: int) -> None:
        d, env, p, kf = ctrl.design, ctrl.env, ctrl._p, ctrl.kf
        nu, Hp, i = ctrl._nu, d.Hp, ctrl._i
        nx = 6
        if kf is not None:
            Aa, Ba, Bma, L, Ca = kf.Aa, kf.Ba, kf.Bma, kf.L, kf.Ca
            nw, ny, nm = kf.nw, kf.ny, kf.nm
        else:
            nw, ny, nm = 0, 6, 0
            Aa = Ba = Bma = L = Ca = np.zeros((0, 0))
        na = nx + nw
        dim = nx + 3 * nu + 2 * Hp + nw
        reach = (
            d.y_ref_speed * d.Ts * np.arange(1, Hp + 1)
            if d.y_ref_speed is not None
            else np.zeros(Hp)
        )
        scal = np.zeros(9)
        scal[S_LR] = p.l_r
        scal[S_AMAX] = ctrl._alpha_max
        scal[S_DRMAX] = math.radians(d.delta_r_max_deg)
        scal[S_RHOMAX] = d.rho_max_kN
        scal[S_DRENV] = env.delta_r_max
        scal[S_GMU] = d.brake_gate * p.mu * p.g  # TruckMPC.brake_command's product order
        scal[S_TW] = p.t_w
        scal[S_RW] = p.r_w
        scal[S_BTM] = env.brake_torque_max
        blocks = [
            ("Aa", np.ravel(Aa)),
            ("Ba", np.ravel(Ba)),
            ("Bma", np.ravel(Bma)),
            ("L", np.ravel(L)),
            ("Ca", np.ravel(Ca)),
            ("reach", reach),
            ("scal", scal),
            ("z", np.zeros(na)),
            ("u_prev", np.zeros(nu)),
            ("u_app", np.zeros(nu)),
            ("df_app", np.zeros(1)),
            ("theta", np.zeros(dim)),
            ("y", np.zeros(ny)),
            ("zt", np.zeros(na)),
            ("started", np.zeros(1)),
            ("u", np.zeros(nu)),
        ]
        fb, offs = pack_blocks(blocks)
        ci = np.zeros(C_SIZE, dtype=np.int64)
        ci[[C_NX, C_NW, C_NY, C_NU, C_NM, C_HP, C_DIM]] = [nx, nw, ny, nu, nm, Hp, dim]
        ci[C_KF] = kf is not None
        ci[C_GOV] = d.y_ref_speed is not None
        names = ("v_y", "lateral_error", "yaw_rate", "psi", "roll_rate", "phi", "v_x", "ltr")
        for c, name in zip(range(C_IVY, C_ILTR + 1), names, strict=True):
            ci[c] = i[name]
        for c, name in zip(
            range(C_AA, C_U + 1),
            ("Aa", "Ba", "Bma", "L", "Ca", "reach", "scal", "z", "u_prev", "u_app", "df_app")
            + ("theta", "y", "zt", "started", "u"),
            strict=True,
        ):
            ci[c] = offs[name]
        self.fb, self.ci = fb, ci
        self.act = np.zeros(3, dtype=np.float32)
        self._table_args = (env.scenario, env.dt, d.Ts, Hp)
        self._preview = d.preview
        self.tab = self.table_at(np.arange(samples) * ctrl._every)
        # views the Python side reads (the controller's attributes point at them)
        self.z = fb[offs["z"] : offs["z"] + na]
        self.x = self.z[:nx] if kf is not None else None
        self.w = self.z[nx:]
        self.u_prev = fb[offs["u_prev"] : offs["u_prev"] + nu]
        self.u_app = fb[offs["u_app"] : offs["u_app"] + nu]
        self.df_app = fb[offs["df_app"] : offs["df_app"] + 1]
        self.theta = fb[offs["theta"] : offs["theta"] + dim]
        self.u = fb[offs["u"] : offs["u"] + nu]

    def table_at(self, steps: np.ndarray) -> np.ndarray:
        """Signal-table rows at env steps ``steps`` (:func:`signal_table`)."""
        return signal_table(*self._table_args, steps, self._preview)


@numba.njit(cache=True)
def _mv_add(M, off, rows, cols, v, out):
    """out += M v with M (rows, cols) row-major at fb[off:] (here M is the buffer)."""
    for r in range(rows):
        acc = 0.0
        base = off + r * cols
        for c in range(cols):
            acc += M[base + c] * v[c]
        out[r] += acc


@numba.njit(cache=True)
def _clip(v, lo, hi):
    """np.clip's value for finite scalars: min(max(v, lo), hi)."""
    if v < lo:
        v = lo
    if v > hi:
        v = hi
    return v


@numba.njit(cache=True)
def _to_action(u, obs, row, tab, fb, ci, act):
    """TruckMPC.to_action + _record_applied: the action from u, u_prev = u, the applied input
    (what the next Kalman time update uses) and the applied δ_f."""
    nu = ci[C_NU]
    s0 = ci[C_SCAL]
    up = ci[C_UPREV]
    ua = ci[C_UAPP]
    for q in range(nu):
        fb[up + q] = u[q]
    drenv = fb[s0 + S_DRENV]
    act[0] = _clip(u[0] / drenv, -1.0, 1.0)
    act[1] = 0.0
    act[2] = 0.0
    if nu == 3:
        vx = max(obs[ci[C_IVX]], 1.0)
        yaw = obs[ci[C_IR]]
        btm = fb[s0 + S_BTM]
        if not (abs(yaw) < fb[s0 + S_GMU] / vx or btm <= 0.0):
            tw, rw = fb[s0 + S_TW], fb[s0 + S_RW]
            Mz = 0.5 * tw * (u[1] * 1e3 - u[2] * 1e3)
            T = 2.0 * abs(Mz) * rw / tw
            out0 = np.float32(0.0)
            out1 = np.float32(0.0)
            if yaw > 0 and Mz < 0:  # brake right rear to yaw right
                out1 = np.float32(T / btm)
            elif yaw < 0 and Mz > 0:  # brake left rear to yaw left
                out0 = np.float32(T / btm)
            act[1] = _clip(out0, np.float32(0.0), np.float32(1.0))
            act[2] = _clip(out1, np.float32(0.0), np.float32(1.0))
    fb[ua] = np.float64(act[0]) * drenv
    if nu == 3:
        btm = fb[s0 + S_BTM]
        rw = fb[s0 + S_RW]
        for q in range(1, 3):
            fb[ua + q] = max(np.float64(act[q]), 0.0) * btm / rw / 1e3
    fb[ci[C_DFAPP]] = tab[row, 1]


@numba.njit(cache=True)
def _theta_of(obs, row, tab, fb, ci):  # pragma: no cover - compiled
    """The sample's first half: observation → state (→ Kalman update) → θ in ``fb``'s θ block
    (TruckMPC.estimate + qp_arguments + pack_theta)."""
    nx, nw, ny, nu = ci[C_NX], ci[C_NW], ci[C_NY], ci[C_NU]
    Hp = ci[C_HP]
    s0 = ci[C_SCAL]
    th = fb[ci[C_THETA] : ci[C_THETA] + ci[C_DIM]]
    # the measured state [v_y, Y, ψ̇, ψ, φ̇, φ] (TruckMPC.state_from_obs), into θ's x block
    th[0] = obs[ci[C_IVY]]
    th[1] = obs[ci[C_ILAT]] + tab[row, 0]
    th[2] = obs[ci[C_IR]]
    th[3] = obs[ci[C_IPSI]]
    th[4] = obs[ci[C_IP]]
    th[5] = obs[ci[C_IPHI]]
    if ci[C_KF]:
        na = nx + nw
        z = fb[ci[C_Z] : ci[C_Z] + na]
        y = fb[ci[C_Y] : ci[C_Y] + ny]
        for q in range(6):
            y[q] = th[q]
        if ny == 7:
            y[6] = obs[ci[C_ILTR]]
        if fb[ci[C_STARTED]] != 0.0:
            # time update z = Aa z + Ba u_applied (+ Bma δ_f applied), SteadyStateKalman.predict
            zt = fb[ci[C_ZT] : ci[C_ZT] + na]
            zt[:] = 0.0
            _mv_add(fb, ci[C_AA], na, na, z, zt)
            for r in range(na):
                acc = 0.0
                for c in range(nu):
                    acc += fb[ci[C_BA] + r * nu + c] * fb[ci[C_UAPP] + c]
                zt[r] += acc
            if ci[C_NM]:
                nm = ci[C_NM]
                for r in range(na):
                    acc = 0.0
                    for c in range(nm):
                        acc += fb[ci[C_BMA] + r * nm + c] * fb[ci[C_DFAPP] + c]
                    zt[r] += acc
            z[:] = zt
        else:  # SteadyStateKalman.reset(x0=x)
            z[:] = 0.0
            for q in range(nx):
                z[q] = th[q]
            fb[ci[C_STARTED]] = 1.0
        # measurement update z += L (y - Ca z)
        zt = fb[ci[C_ZT] : ci[C_ZT] + na]
        for r in range(ny):
            acc = 0.0
            for c in range(na):
                acc += fb[ci[C_CA] + r * na + c] * z[c]
            y[r] = y[r] - acc  # y now holds the innovation
        for r in range(na):
            acc = 0.0
            for c in range(ny):
                acc += fb[ci[C_L] + r * ny + c] * y[c]
            zt[r] = z[r] + acc
        z[:] = zt
        for q in range(nx):
            th[q] = z[q]
    # previous input, previews, input bounds, ŵ (TruckMPC.qp_arguments, pack_theta's order)
    up = ci[C_UPREV]
    o = nx
    for q in range(nu):
        th[o + q] = fb[up + q]
    o += nu
    x1 = th[1]
    if ci[C_GOV]:
        rc = ci[C_REACH]
        for q in range(Hp):
            r = fb[rc + q]
            th[o + q] = x1 + _clip(tab[row, 2 + q] - x1, -r, r)
    else:
        for q in range(Hp):
            th[o + q] = tab[row, 2 + q]
    o += Hp
    for q in range(Hp):
        th[o + q] = tab[row, 2 + Hp + q]
    o += Hp
    vx = max(obs[ci[C_IVX]], 1.0)
    beta_r = (th[0] - fb[s0 + S_LR] * th[2]) / vx
    drmax, amax = fb[s0 + S_DRMAX], fb[s0 + S_AMAX]
    a, b = -drmax, -amax + beta_r
    lo = b if b > a else a  # Python's max(a, b)
    a, b = drmax, amax + beta_r
    hi = b if b < a else a  # Python's min(a, b)
    lo, hi = (hi if hi < lo else lo), (hi if hi > lo else lo)
    th[o] = lo
    th[o + nu] = hi
    for q in range(1, nu):
        th[o + q] = 0.0
        th[o + nu + q] = fb[s0 + S_RHOMAX]
    o += 2 * nu
    for q in range(nw):
        th[o + q] = fb[ci[C_Z] + nx + q]


@numba.njit(cache=True)
def truck_empc_step(
    obs, row, tab, fb, ci, act, ist, lw, lf, li, lay, max_walk, tol, max_tests
):  # pragma: no cover - compiled (covered through TruckEMPC)
    """One sample: observation → state (→ Kalman update) → θ → point location → u → action.

    Returns the region (≥ 0: ``act`` holds the action, the state is advanced) or -1: no stored
    region found by the bounded location; θ is in ``fb`` (``FusedBuffers.theta``), b(θ) in the
    law's work buffer, and the caller answers (the law's QP) and calls
    :func:`truck_empc_finish`."""
    _theta_of(obs, row, tab, fb, ci)
    nu = ci[C_NU]
    up = ci[C_UPREV]
    th = fb[ci[C_THETA] : ci[C_THETA] + ci[C_DIM]]
    j = locate_step(th, ist, lw, lf, li, lay, max_walk, tol, max_tests)
    if j < 0:
        return j
    ist[I_QPLAST] = 0
    # the membership test that found j left z(θ) = Z_j θ + z0_j in the law's za
    za = law_za(lw, th.shape[0], lay)
    u = fb[ci[C_U] : ci[C_U] + nu]
    for q in range(nu):
        u[q] = fb[up + q] + za[q]
    _to_action(u, obs, row, tab, fb, ci, act)
    return j


@numba.njit(cache=True)
def truck_empc_finish(u, obs, row, tab, fb, ci, act):  # pragma: no cover - compiled
    """The action from the input ``u`` the caller found after a miss (as the step's end)."""
    _to_action(u, obs, row, tab, fb, ci, act)


# ---------------------------------------------------------------- the implicit MPC's sample
# ``mpc`` / ``ars-mpc`` / ``mpc-paper`` (DAQP): the same θ as above (Kalman update, previews,
# bounds), then the condensed QP's vectors f, l, u (LinearMPC._qp_vectors for the truck's
# references and disturbance preview) in one compiled call; DAQP solves in Python (its
# persistent, hot-started model); a second call turns the solution into the action.

# qi entries (sizes, flags, offsets into qf)
(
    Q_NDU,
    Q_N,
    Q_HC,
    Q_NYP,
    Q_NTH,
    Q_ND,
    Q_NLO,
    Q_NHI,
    Q_SLU,
    Q_SLLO,
    Q_SLHI,
    Q_KU,
    Q_W,
    Q_GE,
    Q_KQ,
    Q_KUM,
    Q_UREF,
    Q_GLTR,
    Q_YLO,
    Q_YHI,
    Q_DMIN,
    Q_DMAX,
    Q_F,
    Q_L,
    Q_U,
    Q_YFREE,
    Q_E,
    Q_THL,
    Q_UPL,
    Q_WV,
    Q_BIG,
    Q_LOIDX,
    Q_HIIDX,
    Q_SIZE,
) = range(34)


class QPBuffers:
    """The condensed QP's constant data and per-sample vectors for :func:`truck_mpc_vectors`.

    Args:
        ctrl: a reset :class:`~vehgym.baselines.truck_mpc.TruckMPC` whose ``mpc`` is a
            :class:`~vehgym.baselines.linear_mpc.LinearMPC` with the DAQP backend, no terminal
            set, outputs [Y, LTR, ψ̇] (the truck design).

    ``f``, ``l``, ``u`` are views (contiguous) handed to DAQP; ``plan`` the (Hc, nu) plan.
    The matrices are LinearMPC's own (``_W``, ``_ge``, ``_Kq``, ``_Ku``; copied once per
    episode into one buffer), so the vectors are its ``_qp_vectors``' to rounding.
    """

    def __init__(self, ctrl) -> None:
        from .linear_mpc import BIG_BOUND

        m = ctrl.mpc
        assert m is not None and m._F_T is None
        nu, Hp, Hc, ny, nd = m._nu, m._Hp, m._Hc, m._ny, m._nd
        n, n_du = m._n, m._n_du
        ltr = np.asarray(ctrl._ltr_target, float) if ctrl.kf is not None else np.zeros(0)
        ku = m._Ku is not None
        uref = np.tile(m._u_ref_default, Hp) if m._Rubar is not None else np.zeros(Hp * nu)
        blocks = [
            ("W", np.ravel(m._W)),
            ("ge", m._ge),
            ("Kq", np.ravel(m._Kq)),
            ("Ku", np.ravel(m._Ku) if ku else np.zeros(0)),
            ("uref", uref),
            ("gltr", ltr),
            ("ylo", m._ylo_default),
            ("yhi", m._yhi_default),
            ("dmin", np.ravel(m._dmin_tol)),
            ("dmax", np.ravel(m._dmax_tol)),
            ("f", m._f_tmpl),
            ("l", m._l_tmpl),
            ("u", m._u_tmpl),
            ("yfree", np.zeros(Hp * ny)),
            ("e", np.zeros(Hp * ny)),
            ("thl", np.zeros(m._W.shape[1])),
            ("plan", np.zeros(Hc * nu)),
            ("wv", np.zeros(Hp * nu)),
        ]
        qf, offs = pack_blocks(blocks)
        lo, hi = np.asarray(m._lo_idx, np.int64), np.asarray(m._hi_idx, np.int64)
        qi = np.zeros(Q_SIZE + lo.size + hi.size, dtype=np.int64)
        qi[[Q_NDU, Q_N, Q_HC, Q_NYP, Q_NTH, Q_ND, Q_NLO, Q_NHI]] = [
            n_du,
            n,
            Hc,
            Hp * ny,
            m._W.shape[1],
            nd,
            lo.size,
            hi.size,
        ]
        qi[Q_SLU], qi[Q_SLLO], qi[Q_SLHI] = m._sl_u.start, m._sl_lo.start, m._sl_hi.start
        qi[Q_KU] = ku
        for c, name in zip(
            range(Q_W, Q_WV + 1),
            ("W", "ge", "Kq", "Ku", "uref", "gltr", "ylo", "yhi", "dmin", "dmax", "f", "l", "u")
            + ("yfree", "e", "thl", "plan", "wv"),
            strict=True,
        ):
            qi[c] = offs[name]
        assert ny == 3 and BIG_BOUND > 0  # outputs [Y, LTR, ψ̇] (TruckMPC._design_model)
        qi[Q_BIG] = int(BIG_BOUND)
        qi[Q_LOIDX] = Q_SIZE
        qi[Q_HIIDX] = Q_SIZE + lo.size
        qi[Q_SIZE : Q_SIZE + lo.size] = lo
        qi[Q_SIZE + lo.size :] = hi
        self.qf, self.qi = qf, qi
        self.f = qf[offs["f"] : offs["f"] + n]
        self.l = qf[offs["l"] : offs["l"] + m._l_tmpl.size]
        self.u = qf[offs["u"] : offs["u"] + m._u_tmpl.size]
        self.yfree = qf[offs["yfree"] : offs["yfree"] + Hp * ny]
        self.e = qf[offs["e"] : offs["e"] + Hp * ny]
        self.plan = qf[offs["plan"] : offs["plan"] + Hc * nu].reshape(Hc, nu)


@numba.njit(cache=True)
def truck_mpc_vectors(obs, row, tab, fb, ci, qf, qi):  # pragma: no cover - compiled
    """One sample's QP: θ (:func:`_theta_of`), then f, l, u of the condensed QP into ``qf``
    (LinearMPC._parameters + _input_bounds + _qp_vectors with TruckMPC.references and
    d_preview, operation for operation but the dot products' summation order).  Returns 1, or
    0 if θ is not finite (the caller takes the Python path, which raises on it)."""
    _theta_of(obs, row, tab, fb, ci)
    nx, nw, nu = ci[C_NX], ci[C_NW], ci[C_NU]
    Hp = ci[C_HP]
    th = fb[ci[C_THETA] : ci[C_THETA] + ci[C_DIM]]
    for q in range(th.shape[0]):
        if not math.isfinite(th[q]):
            return 0
    o_up = nx
    o_yr = nx + nu
    o_df = o_yr + Hp
    o_lo = o_df + Hp
    o_hi = o_lo + nu
    o_w = o_hi + nu
    n_du, nyp, nth, nd = qi[Q_NDU], qi[Q_NYP], qi[Q_NTH], qi[Q_ND]
    big = float(qi[Q_BIG])
    # θ_lin = [x0, u_prev, d[0..Hp]] with d[k] = [δ_f[k], ŵ] and d[Hp] = d[Hp-1]
    thl = qf[qi[Q_THL] : qi[Q_THL] + nth]
    for q in range(nx + nu):
        thl[q] = th[q]
    for k in range(Hp + 1):
        kk = k if k < Hp else Hp - 1
        b = nx + nu + k * nd
        thl[b] = th[o_df + kk]
        for q in range(nw):
            thl[b + 1 + q] = th[o_w + q]
    # Yfree = W θ_lin + ge; E = Yfree - r with r[k] = [Y_ref[k], LTR target[k], 0]
    yf = qf[qi[Q_YFREE] : qi[Q_YFREE] + nyp]
    e = qf[qi[Q_E] : qi[Q_E] + nyp]
    W0, ge = qi[Q_W], qi[Q_GE]
    for r in range(nyp):
        acc = 0.0
        base = W0 + r * nth
        for c in range(nth):
            acc += qf[base + c] * thl[c]
        yf[r] = acc + qf[ge + r]
    wdot = 0.0
    g = qi[Q_GLTR]
    if nw:
        for q in range(nw):
            wdot += qf[g + 1 + q] * th[o_w + q]
    for k in range(Hp):
        e[3 * k] = yf[3 * k] - th[o_yr + k]
        if nw:
            dfn = th[o_df + k + 1] if k < Hp - 1 else th[o_df + Hp - 1]
            e[3 * k + 1] = yf[3 * k + 1] - (qf[g] * dfn + wdot)
        else:
            e[3 * k + 1] = yf[3 * k + 1] - 0.0
        e[3 * k + 2] = yf[3 * k + 2] - 0.0
    # f[:n_du] = Kq E (+ Ku (1 ⊗ u_prev - U_ref))
    f = qf[qi[Q_F] : qi[Q_F] + qi[Q_N]]
    Kq = qi[Q_KQ]
    wv = qf[qi[Q_WV] : qi[Q_WV] + Hp * nu]
    if qi[Q_KU]:
        ur = qi[Q_UREF]
        for k in range(Hp):
            for q in range(nu):
                wv[k * nu + q] = th[o_up + q] - qf[ur + k * nu + q]
    Ku = qi[Q_KUM]
    for i in range(n_du):
        acc = 0.0
        base = Kq + i * nyp
        for r in range(nyp):
            acc += qf[base + r] * e[r]
        if qi[Q_KU]:
            acc2 = 0.0
            base = Ku + i * Hp * nu
            for r in range(Hp * nu):
                acc2 += qf[base + r] * wv[r]
            acc = acc + acc2
        f[i] = acc
    # l, u: input rows (ulo - u_prev per step of Hc), output rows (bounds - Yfree, clipped)
    lv = qf[qi[Q_L] :]
    uv = qf[qi[Q_U] :]
    su = qi[Q_SLU]
    for k in range(qi[Q_HC]):
        for q in range(nu):
            lo = min(max(th[o_lo + q], -big), big)
            hi = min(max(th[o_hi + q], -big), big)
            lv[su + k * nu + q] = lo - th[o_up + q]
            uv[su + k * nu + q] = hi - th[o_up + q]
    lo_i, hi_i = qi[Q_LOIDX], qi[Q_HIIDX]
    slo, shi = qi[Q_SLLO], qi[Q_SLHI]
    ylo, yhi = qi[Q_YLO], qi[Q_YHI]
    for t in range(qi[Q_NLO]):
        lv[slo + t] = max(min(qf[ylo + t] - yf[qi[lo_i + t]], big), -big)
    for t in range(qi[Q_NHI]):
        uv[shi + t] = max(min(qf[yhi + t] - yf[qi[hi_i + t]], big), -big)
    return 1


@numba.njit(cache=True)
def truck_mpc_finish(x, obs, row, tab, fb, ci, act, qf, qi):  # pragma: no cover - compiled
    """The plan U = u_prev + cumsum(ΔU) of the QP solution ``x`` into ``qf``'s plan; if it
    keeps the amplitude and rate bounds (LinearMPC._project_plan's test) the action from
    u0 = U[0] (:func:`_to_action`) and 1, else 0 (the caller projects, Python)."""
    nx, nu = ci[C_NX], ci[C_NU]
    Hp = ci[C_HP]
    th = fb[ci[C_THETA] : ci[C_THETA] + ci[C_DIM]]
    o_up = nx
    o_lo = nx + nu + 2 * Hp
    o_hi = o_lo + nu
    big = float(qi[Q_BIG])
    Hc = qi[Q_HC]
    plan = qf[qi[Q_UPL] : qi[Q_UPL] + Hc * nu]
    dmin, dmax = qi[Q_DMIN], qi[Q_DMAX]
    ok = True
    for q in range(nu):
        cs = 0.0
        lo = min(max(th[o_lo + q], -big), big)
        hi = min(max(th[o_hi + q], -big), big)
        for k in range(Hc):
            d = x[k * nu + q]
            cs += d
            v = th[o_up + q] + cs
            plan[k * nu + q] = v
            if v < lo or v > hi or d < qf[dmin + k * nu + q] or d > qf[dmax + k * nu + q]:
                ok = False
    if not ok:
        return 0
    u = fb[ci[C_U] : ci[C_U] + nu]
    for q in range(nu):
        u[q] = plan[q]
    _to_action(u, obs, row, tab, fb, ci, act)
    return 1
