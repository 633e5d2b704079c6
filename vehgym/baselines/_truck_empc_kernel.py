"""One compiled call per sample of the truck explicit MPC (``empc``, ``empc-paper``).

:meth:`TruckEMPC._solve <vehgym.baselines.truck_empc.TruckEMPC._solve>` on the Python path is
a chain of small numpy calls (observation → state, Kalman update, previews, θ assembly, point
location, affine map, brake gating, the applied input for the next Kalman step): ~30 calls,
each allocating, and after the env step their code and data are cold, so in the closed loop a
solve cost 2-3x the same work replayed back to back.  :func:`truck_empc_step` does all of it in
one numba call on preallocated buffers; only a point-location miss returns to Python (the
law's hot-started QP, :meth:`~vehgym.baselines.explicit_mpc.ExplicitLaw.solve_missed`), which
then finishes with :func:`truck_empc_finish`.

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

from ._point_location import I_QPLAST, law_za, locate_step

__all__ = ["FusedBuffers", "truck_empc_step", "truck_empc_finish", "signal_table"]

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
        offs, o = {}, 0
        for name, a in blocks:
            offs[name] = o
            o += -(-max(a.size, 1) // 8) * 8
        fb = np.zeros(o)
        for name, a in blocks:
            fb[offs[name] : offs[name] + a.size] = a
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
def truck_empc_step(
    obs, row, tab, fb, ci, act, ist, lw, lf, li, lay, max_walk, tol, max_tests
):  # pragma: no cover - compiled (covered through TruckEMPC)
    """One sample: observation → state (→ Kalman update) → θ → point location → u → action.

    Returns the region (≥ 0: ``act`` holds the action, the state is advanced) or -1: no stored
    region found by the bounded location; θ is in ``fb`` (``FusedBuffers.theta``), b(θ) in the
    law's work buffer, and the caller answers (the law's QP) and calls
    :func:`truck_empc_finish`."""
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
