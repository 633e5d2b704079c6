"""Compiled per-step bookkeeping of ``Platoon-v0`` (numba): order along the road, predecessor
signals, the observation, the stage costs, collisions / road departure and the info numbers,
in one call, so that an env step costs one kernel call for the physics and one for this.

The Python reference of every quantity is the env module's documentation; the env tests check
the observation and info entries against independently computed values.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..models._jit import NO_REFCOUNT
from ..models.platoon import N_STATES, _corners, _deriv, _separated
from ..models.platoon_params import PACKED_ORDER

__all__ = ["pre_step", "post_step", "post_step_scratch", "N_AGG", "AGG_NAMES"]

_I = {name: i for i, name in enumerate(PACKED_ORDER)}
_P_G, _P_VMIN = _I["g"], _I["v_min"]

#: Aggregate info entries written by :func:`post_step` after the per-rank and per-vehicle ones.
AGG_NAMES = (
    "min_gap",
    "min_spacing",
    "spacing_error_max",
    "speed_error_max",
    "lateral_error_max",
    "yaw_rate_ratio_max",
    "yaw_rate_violations",
    "accel_window_violations",
    "inverse_ttc_max",
    "collision",
    "road_departure",
)
N_AGG = len(AGG_NAMES)
N_RANK_FIELDS = 3  # spacing_error_k, gap_k, spacing_k
N_VEH_FIELDS = 7  # speed, accel, u, delta, lateral_error, yaw_rate, yaw_rate_limit
N_OBS_FIELDS = 16


@numba.njit(cache=True, **NO_REFCOUNT)
def post_step_scratch(n):
    """Lengths of :func:`post_step`'s float64 and int64 scratch vectors for ``n`` vehicles: a
    derivative (N_STATES, discarded) and the predecessor x, y, v, a and the spacing error per
    vehicle; the road order and the has-a-predecessor flags per vehicle.  Compiled, so the
    kernels that lay the scratch out call this one definition (also callable from Python)."""
    return N_STATES + 5 * n, 2 * n


@numba.njit(cache=True, **NO_REFCOUNT)
def pre_step(a, u, x, ctrl, steer, umin, umax, dmax, ap_old, d_old):
    """Map the normalized action ``a`` onto the controlled rows of ``u`` (module doc of the env)
    and remember each vehicle's powertrain state and steer before the step."""
    n = x.shape[0]
    for i in range(n):
        ap_old[i] = x[i, 6]
        d_old[i] = u[i, 1]
    for c in range(ctrl.shape[0]):
        i = ctrl[c]
        acc = a[2 * c] if steer else a[c]
        u[i, 0] = acc * umax if acc >= 0.0 else acc * -umin
        if steer:
            u[i, 1] = a[2 * c + 1] * dmax


@numba.njit(cache=True)
def _order_along_road(x):
    """Vehicle indices by decreasing x[:, 0], ties in index order: ``np.argsort(-x[:, 0],
    kind="mergesort")`` (stable; NaN last); :func:`_order_along_road_into` into a new array."""
    order = np.empty(x.shape[0], dtype=np.int64)
    _order_along_road_into(x, order)
    return order


@numba.njit(cache=True, **NO_REFCOUNT)
def _order_along_road_into(x, order):
    """:func:`_order_along_road` into ``order`` (len(x) int64), as an insertion sort, which for
    a platoon's few, nearly sorted vehicles skips the negated copy and merge sort's buffers."""
    n = x.shape[0]
    for i in range(n):
        key = -x[i, 0]
        j = i
        while j > 0:
            prev = -x[order[j - 1], 0]
            # key < prev in numpy's order (NaN sorts last)
            if key < prev or (prev != prev and key == key):
                order[j] = order[j - 1]
                j -= 1
            else:
                break
        order[j] = i


@numba.njit(cache=True, **NO_REFCOUNT)
def post_step(
    x,  # (N, 7) states (the prescribed leader already set)
    u,  # (N, 2) applied inputs
    P,  # (1, N_PARAMS) true parameters
    acc,  # (N,) out: longitudinal accelerations
    aux,  # (N, N_AUX) out: auxiliary outputs
    W,  # (post_step_scratch(N)[0],) float64 scratch (contents ignored)
    WI,  # (post_step_scratch(N)[1],) int64 scratch (contents ignored)
    CC,  # (8, 2) float64 scratch: two footprints' corners
    prescribed,  # bool: vehicle 0 is the prescribed leader
    a_lead_prescribed,  # leader acceleration when prescribed
    lead,  # (3,) leader x, v, a
    target_y,
    centre_spacing,
    length,
    width,
    gap0,
    h,
    road_half,
    ctrl,  # (nc,) controlled indices
    u_prev,  # (N,) previous acceleration commands (observation)
    d_prev,  # (N,) previous steer commands (observation)
    ap_old,  # (N,) powertrain states before the step (jerk = Δa_p / dt)
    d_old,  # (N,) steer before the step (steer rate = Δδ / dt)
    dt,  # control period, s (0: no step yet, zero jerk and steer rate)
    w,  # (8,) q_gap q_speed q_lat q_heading r_u r_jerk r_steer_rate cost_cap
    glob,  # (4,) observation globals
    lo,  # (n_obs,) float32 bounds
    hi,
    awin,  # (2,) acceleration window
    obs,  # (n_obs,) float32 out
    info,  # (3 (N-1) + 7 N + N_AGG,) out
):
    """The bookkeeping of one platoon after its state update (module doc); returns (stage
    cost, collision, departure, clipped observation entries).

    Compiled without numba's reference counting (``_nrt=False``), as are the functions it
    calls: it allocates nothing (its scratch is the caller's ``W`` / ``WI`` / ``CC``, each entry
    written before it is read), and the per-vehicle views it makes were otherwise an atomic
    incref / decref each (perf, issue 11 follow-up)."""
    n = x.shape[0]
    nc = ctrl.shape[0]
    nw, nwi = post_step_scratch(n)
    if W.shape[0] < nw or WI.shape[0] < nwi or CC.shape[0] < 8:
        raise ValueError("post_step: scratch too short for the platoon")
    p = P[0]
    dx = W[:N_STATES]  # the derivative is not used: only the accelerations in aux
    for i in range(n):
        _deriv(x[i], u[i], p, dx, aux[i])
        acc[i] = aux[i, 9]
    if prescribed:
        acc[0] = a_lead_prescribed
    lx, lv, la = lead[0], lead[1], lead[2]
    o = N_STATES
    px, py, pv = W[o : o + n], W[o + n : o + 2 * n], W[o + 2 * n : o + 3 * n]
    pa, gerr = W[o + 3 * n : o + 4 * n], W[o + 4 * n : o + 5 * n]
    order, has = WI[:n], WI[n : 2 * n]  # has: 1 where the vehicle has a predecessor
    _order_along_road_into(x, order)
    for r in range(n):
        i = order[r]
        if r == 0:
            px[i], py[i], pv[i], pa[i] = lx, target_y, lv, la
            has[i] = 0
        else:
            j = order[r - 1]
            px[i], py[i], pv[i], pa[i] = x[j, 0], x[j, 1], x[j, 3], acc[j]
            has[i] = 1
    for i in range(n):
        if centre_spacing > 0.0:
            des = centre_spacing
        else:
            des = length + gap0 + h * x[i, 3]
        gerr[i] = (px[i] - x[i, 0]) - des

    # ---- observation
    # globals clipped too: a scenario's L (up to 50 m) or formation spacing exceeds the bound
    clipped = 0
    for k in range(4):
        g32 = np.float32(glob[k])
        if g32 < lo[k]:
            g32 = lo[k]
            clipped += 1
        elif g32 > hi[k]:
            g32 = hi[k]
            clipped += 1
        obs[k] = g32
    for c in range(nc):
        i = ctrl[c]
        psi = (x[i, 2] + math.pi) % (2.0 * math.pi) - math.pi
        vals = (
            gerr[i],
            px[i] - x[i, 0],
            pv[i] - x[i, 3],
            pa[i],
            lx - x[i, 0],
            lv - x[i, 3],
            la,
            x[i, 3],
            acc[i],
            u_prev[i],
            x[i, 1] - target_y,
            psi,
            x[i, 4],
            x[i, 5],
            py[i] - x[i, 1],
            d_prev[i],
        )
        base = 4 + N_OBS_FIELDS * c
        for k in range(N_OBS_FIELDS):
            v32 = np.float32(vals[k])
            if v32 < lo[base + k]:
                v32 = lo[base + k]
                clipped += 1
            elif v32 > hi[base + k]:
                v32 = hi[base + k]
                clipped += 1
            obs[base + k] = v32

    # ---- stage cost (mean over the controlled vehicles, each capped)
    cost = 0.0
    for c in range(nc):
        i = ctrl[c]
        e = gerr[i] if has[i] != 0 else 0.0
        ev = x[i, 3] - lv
        y = x[i, 1] - target_y
        psi = (x[i, 2] + math.pi) % (2.0 * math.pi) - math.pi
        uu = u[i, 0]
        jerk = (x[i, 6] - ap_old[i]) / dt if dt > 0.0 else 0.0
        srate = (u[i, 1] - d_old[i]) / dt if dt > 0.0 else 0.0
        ell = (
            w[0] * e * e
            + w[1] * ev * ev
            + w[2] * y * y
            + w[3] * psi * psi
            + w[4] * uu * uu
            + w[5] * jerk * jerk
            + w[6] * srate * srate
        )
        cost += min(ell, w[7])
    cost /= max(nc, 1)

    # ---- safety: footprint overlaps of any pair, corners beyond the road edges
    ca, cb = CC[:4], CC[4:8]
    reach = math.hypot(length, width)
    collision = False
    for i in range(n):
        for j in range(i + 1, n):
            ddx = x[i, 0] - x[j, 0]
            ddy = x[i, 1] - x[j, 1]
            if ddx * ddx + ddy * ddy > reach * reach:
                continue
            _corners(x[i, 0], x[i, 1], x[i, 2], 0.5 * length, 0.5 * width, ca)
            _corners(x[j, 0], x[j, 1], x[j, 2], 0.5 * length, 0.5 * width, cb)
            if not (_separated(ca, cb, x[i, 2]) or _separated(ca, cb, x[j, 2])):
                collision = True
    departure = False
    for i in range(n):
        half = 0.5 * (length * abs(math.sin(x[i, 2])) + width * abs(math.cos(x[i, 2])))
        if abs(x[i, 1] - target_y) + half > road_half:
            departure = True

    # ---- info numbers
    k = 0
    min_gap = math.inf
    min_sp = math.inf
    emax = 0.0
    ittc = 0.0
    for r in range(1, n):
        i = order[r]
        sp = px[i] - x[i, 0]
        gap = sp - length
        info[k] = gerr[i]
        info[k + 1] = gap
        info[k + 2] = sp
        k += N_RANK_FIELDS
        min_gap = min(min_gap, gap)
        min_sp = min(min_sp, sp)
        emax = max(emax, abs(gerr[i]))
        if gap > 0.0:
            ittc = max(ittc, (x[i, 3] - pv[i]) / max(gap, 1e-6))
    g = p[_P_G]
    vmin = p[_P_VMIN]
    ratio_max = 0.0
    viol = 0
    aviol = 0
    for i in range(n):
        ylim = 0.34 * g / max(abs(x[i, 3]), vmin)
        info[k] = x[i, 3]
        info[k + 1] = acc[i]
        info[k + 2] = u[i, 0]
        info[k + 3] = u[i, 1]
        info[k + 4] = x[i, 1] - target_y
        info[k + 5] = x[i, 5]
        info[k + 6] = ylim
        k += N_VEH_FIELDS
        ratio = abs(x[i, 5]) / ylim
        ratio_max = max(ratio_max, ratio)
        if ratio > 1.0:
            viol += 1
        if acc[i] < awin[0] or acc[i] > awin[1]:
            aviol += 1
    sp_err = 0.0
    lat_err = 0.0
    for c in range(nc):
        i = ctrl[c]
        sp_err = max(sp_err, abs(x[i, 3] - lv))
        lat_err = max(lat_err, abs(x[i, 1] - target_y))
    info[k] = min_gap
    info[k + 1] = min_sp
    info[k + 2] = emax
    info[k + 3] = sp_err
    info[k + 4] = lat_err
    info[k + 5] = ratio_max
    info[k + 6] = viol
    info[k + 7] = aviol
    info[k + 8] = ittc
    info[k + 9] = 1.0 if collision else 0.0
    info[k + 10] = 1.0 if departure else 0.0
    return cost, collision, departure, clipped
