"""Compiled fixed-step integration of the 8-DOF equations of motion (paper eqs. 1-9).

Classical RK4 in numba. The right-hand side is discontinuous where a tooth pair enters
or leaves contact (K_m and the load shares jump) and has a kink at the pitch point
(friction reverses). Stepping across such a point costs RK4 its order (it falls to
1st order). So each step is split at the next mesh event: the substep length is
predicted from the gear speed, then corrected by a secant iteration until the
substep ends on the event; within a substep the contact zone is frozen (decided at
its midpoint), the zone's formulas serve as smooth extensions. That restores 4th
order (measured in tests/physics/test_convergence.py).

State vector (SI). Angles that grow without bound would swamp the tiny mesh
deflections in floating point, so the state holds relative angles only, and theta_g
is kept within one mesh period by counting whole periods apart (in the DAQ memory):

    0 theta_g - n 2 pi / z_g   1 u_d = theta_d - theta_g   2 e = r_bg theta_g - r_bp theta_p
    3 u_L = theta_L - theta_p   4 x_g  5 y_g  6 x_p  7 y_p
    8..11 omega_d, omega_g, omega_p, omega_L      12..15 x_g', y_g', x_p', y_p'
    16 friction energy dissipated over the current sensor period
    17, 18 int (t - s) F_N ds and int F_N ds over the current period (DAQ filter of F_N)
    19, 20 the same for delta (DAQ filter of the transmission error)

(e is a difference of two large rigid rotations only in exact arithmetic: integrated
as a state it stays of the size of the deflections.)

The transmission error is delta = e + y_g - y_p (eq. 9).
"""

from __future__ import annotations

import math

import numpy as np

from gear_whine_ros.core.jit import kernel_inline, kernel_jit
from gear_whine_ros.physics import inverter as inv
from gear_whine_ros.physics.friction import contact_friction
from gear_whine_ros.physics.load_sharing import zone_shares

N_STATE = 21

# Parameter vector layout (see plant.pack_parameters).
J_D, J_G, J_P, J_L, M_G, M_P = 0, 1, 2, 3, 4, 5
K_S, C_S, K_BX, K_BY, C_BX, C_BY = 6, 7, 8, 9, 10, 11
R_BG, R_BP, SIGMA, AB, AE, EPS, MESH_ANGLE, CM_RATIO = 12, 13, 14, 15, 16, 17, 18, 19
FRICTION_ON, FACE_WIDTH, E_STAR, LOG10_NU, MU_BASE, PERIODIC = 20, 21, 22, 23, 24, 25
# 26 is free.
# Reciprocals of the inertias and masses (a multiply is cheaper than a divide), and the
# knot spacing of each zone's table when uniform (0: search the knots).
INV_J_D, INV_J_G, INV_J_P, INV_J_L, INV_M_G, INV_M_P = 27, 28, 29, 30, 31, 32
INV_H_ZONE0, INV_H_ZONE1 = 33, 34
# Derived geometry used at every evaluation: mesh angle where single contact starts,
# 1 / mesh angle, r_bg / sigma (xi per radian) and the slope of the load share.
PHI_SINGLE, INV_MESH_ANGLE, XI_PER_RAD = 35, 36, 37  # 38 is free
PHI_PITCH_EVENT = 39  # mesh angle at which a pair crosses the pitch point
N_PARAMS = 40

# Diagnostics vector layout (instantaneous values at the end of a period).
D_DELTA, D_DELTA_DOT, D_KM, D_FN, D_FN1, D_FN2 = 0, 1, 2, 3, 4, 5
D_FFG, D_FFP, D_MFG, D_MFP, D_PLOSS, D_XI = 6, 7, 8, 9, 10, 11
N_DIAG = 12

EVENT_TOL = 1e-13  # [rad] of gear rotation: how closely a substep must end on an event
MAX_SECANT = 4


@kernel_inline
def _wrap(theta: float, p: np.ndarray) -> float:
    """Mesh angle in [0, mesh angle) of a gear angle theta."""
    return theta - p[MESH_ANGLE] * math.floor(theta * p[INV_MESH_ANGLE])


@kernel_inline
def _zone_of(phi: float, p: np.ndarray) -> int:
    """Contact zone (0 double, 1 single) at mesh angle phi in [0, mesh angle)."""
    return 0 if phi < p[PHI_SINGLE] else 1


@kernel_inline
def _unwrapped_phi(theta_g: float, zone: int, p: np.ndarray) -> float:
    """Mesh angle of the newest pair, continued across the period end for the frozen zone."""
    period = p[MESH_ANGLE]
    phi = _wrap(theta_g, p)
    phi_single = p[PHI_SINGLE]
    if zone == 0:
        if phi > 0.5 * (phi_single + period):
            phi -= period
    elif phi < 0.5 * phi_single:
        phi += period
    return phi


@kernel_inline
def mesh_stiffness_at(phi: float, zone: int, p: np.ndarray, kx: np.ndarray, kc: np.ndarray,
                      kz: np.ndarray) -> float:
    """K_m [N/m] from the piecewise cubic table at mesh angle phi in the frozen zone."""
    lo = kz[zone, 0]
    hi = kz[zone, 1]
    if p[PERIODIC] > 0.5:
        # One spline over the whole period from kx[0]: bring phi into [kx[0], kx[0] + period).
        if phi < kx[lo]:
            phi += p[MESH_ANGLE]
        elif phi >= kx[hi + 1]:
            phi -= p[MESH_ANGLE]
    inv_h = p[INV_H_ZONE0 + zone]
    if inv_h > 0.0:
        # Uniform knots within the zone: the segment by arithmetic, clamped to the zone.
        a = lo + math.floor((phi - kx[lo]) * inv_h)
        a = min(max(a, lo), hi)
    else:
        a, b = lo, hi
        while a < b:
            mid = (a + b + 1) // 2
            if kx[mid] <= phi:
                a = mid
            else:
                b = mid - 1
    u = phi - kx[a]
    return kc[a, 0] + u * (kc[a, 1] + u * (kc[a, 2] + u * kc[a, 3]))


@kernel_inline
def mesh_forces(y: np.ndarray, zone: int, p: np.ndarray, kx: np.ndarray, kc: np.ndarray,
                kz: np.ndarray, diag: np.ndarray) -> None:
    """Mesh and friction forces for state y in the frozen zone, written into diag."""
    phi = _unwrapped_phi(y[0], zone, p)
    k_m = mesh_stiffness_at(phi, zone, p, kx, kc, kz)
    delta = y[2] + y[5] - y[7]
    delta_dot = y[9] * p[R_BG] - y[10] * p[R_BP] + y[13] - y[15]
    f_n = p[CM_RATIO] * k_m * delta_dot + k_m * delta  # eq. 9, C_m = (c_m / k_mean) K_m
    xi = p[XI_PER_RAD] * phi
    share_new, share_old = zone_shares(xi, p[EPS], zone)  # Pedrero (eq. 10)
    f_new = share_new * f_n
    f_old = share_old * f_n
    f_fg = 0.0
    m_fg = 0.0
    m_fp = 0.0
    loss = 0.0
    if p[FRICTION_ON] > 0.5:
        # Straight-line code for the two pairs (no loop): their independent chains of
        # exp/log overlap in the CPU, which a loop of variable trip count prevents.
        rho_g = p[AB] + xi * p[SIGMA]  # eq. 14, newest pair
        rho_p = p[AE] - rho_g
        force, _, loss = contact_friction(
            f_new, rho_g, rho_p, y[9], y[10], y[12], y[14], p[FACE_WIDTH], p[E_STAR],
            p[LOG10_NU], p[MU_BASE],
        )
        f_fg = force  # eq. 16
        m_fg = force * rho_g
        m_fp = -force * rho_p  # F_fp = -F_fg (eq. 11)
        if zone == 0:
            rho_g1 = rho_g + p[SIGMA]  # the older pair, one base pitch ahead
            rho_p1 = p[AE] - rho_g1
            force1, _, loss1 = contact_friction(
                f_old, rho_g1, rho_p1, y[9], y[10], y[12], y[14], p[FACE_WIDTH], p[E_STAR],
                p[LOG10_NU], p[MU_BASE],
            )
            f_fg += force1
            m_fg += force1 * rho_g1
            m_fp -= force1 * rho_p1
            loss += loss1
    diag[D_DELTA] = delta
    diag[D_DELTA_DOT] = delta_dot
    diag[D_KM] = k_m
    diag[D_FN] = f_n
    diag[D_FN1] = f_old
    diag[D_FN2] = f_new
    diag[D_FFG] = f_fg
    diag[D_FFP] = -f_fg
    diag[D_MFG] = m_fg
    diag[D_MFP] = m_fp
    diag[D_PLOSS] = loss
    diag[D_XI] = xi


@kernel_inline
def derivatives(y: np.ndarray, zone: int, m_d: float, m_l: float, p: np.ndarray,
                kx: np.ndarray, kc: np.ndarray, kz: np.ndarray, diag: np.ndarray,
                dy: np.ndarray) -> None:
    """dy/dt of the state (eqs. 1-8) in the frozen contact zone."""
    mesh_forces(y, zone, p, kx, kc, kz, diag)
    f_n = diag[D_FN]
    f_fg = diag[D_FFG]
    w_d, w_g, w_p, w_l = y[8], y[9], y[10], y[11]
    t_in = p[K_S] * y[1] + p[C_S] * (w_d - w_g)  # drive shaft torque, theta_d - theta_g = u_d
    t_out = -p[K_S] * y[3] + p[C_S] * (w_p - w_l)  # load shaft torque, theta_p - theta_L = -u_L
    dy[0] = w_g
    dy[1] = w_d - w_g
    dy[2] = w_g * p[R_BG] - w_p * p[R_BP]
    dy[3] = w_l - w_p
    dy[4] = y[12]
    dy[5] = y[13]
    dy[6] = y[14]
    dy[7] = y[15]
    dy[8] = (m_d - t_in) * p[INV_J_D]  # eq. 1
    dy[9] = (t_in - p[R_BG] * f_n - diag[D_MFG]) * p[INV_J_G]  # eq. 2
    dy[10] = (-t_out + p[R_BP] * f_n - diag[D_MFP]) * p[INV_J_P]  # eq. 3
    dy[11] = (t_out - m_l) * p[INV_J_L]  # eq. 4
    dy[12] = (-p[C_BX] * y[12] - p[K_BX] * y[4] + f_fg) * p[INV_M_G]  # eq. 5
    dy[13] = (-p[C_BY] * y[13] - p[K_BY] * y[5] - f_n) * p[INV_M_G]  # eq. 6
    dy[14] = (-p[C_BX] * y[14] - p[K_BX] * y[6] - f_fg) * p[INV_M_P]  # eq. 7, F_fp = -F_fg
    dy[15] = (-p[C_BY] * y[15] - p[K_BY] * y[7] + f_n) * p[INV_M_P]  # eq. 8
    dy[16] = diag[D_PLOSS]
    dy[17] = y[18]
    dy[18] = f_n
    dy[19] = y[20]
    dy[20] = diag[D_DELTA]


@kernel_jit
def _rk4(y0: np.ndarray, h: float, zone: int, m_d: float, m_l: float, p: np.ndarray,
         kx: np.ndarray, kc: np.ndarray, kz: np.ndarray, work: np.ndarray,
         y: np.ndarray) -> None:
    """One RK4 step of length h from y0 into y (work: (6, N_STATE) scratch)."""
    k1, k2, k3, k4, tmp, diag = work[0], work[1], work[2], work[3], work[4], work[5]
    n = y0.shape[0]
    derivatives(y0, zone, m_d, m_l, p, kx, kc, kz, diag, k1)
    for i in range(n):
        tmp[i] = y0[i] + 0.5 * h * k1[i]
    derivatives(tmp, zone, m_d, m_l, p, kx, kc, kz, diag, k2)
    for i in range(n):
        tmp[i] = y0[i] + 0.5 * h * k2[i]
    derivatives(tmp, zone, m_d, m_l, p, kx, kc, kz, diag, k3)
    for i in range(n):
        tmp[i] = y0[i] + h * k3[i]
    derivatives(tmp, zone, m_d, m_l, p, kx, kc, kz, diag, k4)
    for i in range(n):
        y[i] = y0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@kernel_jit
def _distance_to_event(phi: float, forward: bool, p: np.ndarray) -> float:
    """Gear rotation [rad] from mesh angle phi to the next mesh event in the direction of motion.

    Events: a pair enters contact (phi = 0), the oldest pair leaves (start of single
    contact), and the pitch point (sliding reverses). Events closer than EVENT_TOL
    are the one just reached and are skipped.
    """
    period = p[MESH_ANGLE]
    best = 2.0 * period
    for k in range(3):
        if k == 0:
            ev = 0.0
        elif k == 1:
            ev = p[PHI_SINGLE]
        else:
            ev = p[PHI_PITCH_EVENT]
        d = ev - phi if forward else phi - ev
        if d < EVENT_TOL:
            d += period
        if d < EVENT_TOL:
            d += period
        best = min(best, d)
    return best


@kernel_jit
def advance(y: np.ndarray, steps: int, h: float, m_d: float, m_l: float, p: np.ndarray,
            kx: np.ndarray, kc: np.ndarray, kz: np.ndarray, work: np.ndarray) -> int:
    """Advance the state by `steps` RK4 steps of length h (split at mesh events).

    Returns the number of substeps taken (>= steps), for diagnostics.
    """
    y0 = work[6]
    taken = 0
    for _ in range(steps):
        left = h
        while left > 0.0:
            theta = y[0]
            w = y[9]
            phi = _wrap(theta, p)
            forward = w >= 0.0
            dist = _distance_to_event(phi, forward, p)
            t_event = dist / abs(w) if w != 0.0 else 1e300
            if t_event >= left * (1.0 - 1e-9):
                hs = left
                mid = theta + 0.5 * hs * w
                zone = _zone_of(_wrap(mid, p), p)
                for i in range(N_STATE):
                    y0[i] = y[i]
                _rk4(y0, hs, zone, m_d, m_l, p, kx, kc, kz, work, y)
                left = 0.0
            else:
                mid = theta + 0.5 * t_event * w
                zone = _zone_of(_wrap(mid, p), p)
                target = theta + dist if forward else theta - dist
                for i in range(N_STATE):
                    y0[i] = y[i]
                hs = t_event
                for it in range(MAX_SECANT):
                    _rk4(y0, hs, zone, m_d, m_l, p, kx, kc, kz, work, y)
                    miss = target - y[0]  # rotation still to go (signed)
                    if abs(miss) < EVENT_TOL or it == MAX_SECANT - 1:
                        break
                    moved = y[0] - theta
                    if moved == 0.0:
                        break
                    hs_new = hs * (target - theta) / moved  # secant on theta(hs)
                    if hs_new <= 0.0 or hs_new > left:
                        break
                    hs = hs_new
                left -= hs
            taken += 1
    return taken


@kernel_jit
def diagnostics(y: np.ndarray, p: np.ndarray, kx: np.ndarray, kc: np.ndarray, kz: np.ndarray,
                diag: np.ndarray) -> None:
    """Instantaneous mesh diagnostics at state y (zone from the actual position)."""
    mesh_forces(y, _zone_of(_wrap(y[0], p), p), p, kx, kc, kz, diag)


# Sensor output layout of sample_period (one row per sensor tick).
O_POS, O_VEL, O_ALPHA = 0, 4, 8  # 4 each: drive, gear, pinion, load
O_ACC = 12  # x_g'', y_g'', x_p'', y_p''
O_MESH = 16  # N_DIAG - 1 diagnostics, the period-mean friction loss, xi, F_N and TE filtered
N_OUT = O_MESH + N_DIAG + 3
# DAQ memory: whole mesh periods turned, then per channel (4 angles, 4 displacements)
# the value at the last sample and its increment over the last period, then the last
# period's two integrals of F_N and of delta (states 17-20).
DAQ_PERIODS, DAQ_VALUE, DAQ_INCREMENT, DAQ_INTEGRALS = 0, 1, 9, 17
N_DAQ = 21


@kernel_jit
def _channels(y: np.ndarray, p: np.ndarray, ch: np.ndarray) -> None:
    """The 8 sampled displacements: angles (relative to the period count) and x_g..y_p."""
    theta_g = y[0]
    theta_p = (p[R_BG] * theta_g - y[2]) / p[R_BP]
    ch[0] = theta_g + y[1]
    ch[1] = theta_g
    ch[2] = theta_p
    ch[3] = theta_p + y[3]
    for j in range(4):
        ch[4 + j] = y[4 + j]


@kernel_jit
def rebase(y: np.ndarray, daq: np.ndarray, p: np.ndarray) -> None:
    """Move whole mesh periods of theta_g from the state into the period count."""
    n = math.floor(y[0] * p[INV_MESH_ANGLE])
    if n != 0:
        shift = n * p[MESH_ANGLE]
        y[0] -= shift
        daq[DAQ_PERIODS] += n
        # The remembered angles are relative to the count too.
        g = p[R_BG] / p[R_BP]
        daq[DAQ_VALUE + 0] -= shift
        daq[DAQ_VALUE + 1] -= shift
        daq[DAQ_VALUE + 2] -= shift * g
        daq[DAQ_VALUE + 3] -= shift * g


@kernel_inline
def _start_period(y: np.ndarray, daq: np.ndarray, p: np.ndarray) -> None:
    """Begin a sensor period: whole mesh periods into the count, period integrals to zero."""
    rebase(y, daq, p)
    for i in range(16, N_STATE):
        y[i] = 0.0


@kernel_inline
def _sample(y: np.ndarray, daq: np.ndarray, period: float, p: np.ndarray, kx: np.ndarray,
            kc: np.ndarray, kz: np.ndarray, work: np.ndarray, out: np.ndarray) -> None:
    """End a sensor period: the sampled sensors and diagnostics into out (see sample_period)."""
    inv_t2 = 1.0 / (period * period)
    ch = work[4]
    _channels(y, p, ch)
    offset = daq[DAQ_PERIODS] * p[MESH_ANGLE]
    g = p[R_BG] / p[R_BP]
    for j in range(4):
        out[O_POS + j] = ch[j] + (offset if j < 2 else offset * g)
    for j in range(8):
        inc = ch[j] - daq[DAQ_VALUE + j]
        acc = (inc - daq[DAQ_INCREMENT + j]) * inv_t2
        if j < 4:
            out[O_VEL + j] = inc / period
            out[O_ALPHA + j] = acc
        else:
            out[O_ACC + j - 4] = acc
        daq[DAQ_VALUE + j] = ch[j]
        daq[DAQ_INCREMENT + j] = inc
    diag = work[5]
    diagnostics(y, p, kx, kc, kz, diag)
    for j in range(N_DIAG - 1):
        out[O_MESH + j] = diag[j]
    out[O_MESH + N_DIAG - 1] = y[16] / period
    out[O_MESH + N_DIAG] = diag[D_XI]
    # Triangle of width 2T centred one period back: this period's int (t_k - s) x ds plus
    # the last period's int (s - t_(k-2)) x ds = T * (its int x ds) - its int (t - s) x ds.
    for j in range(2):
        a, b = y[17 + 2 * j], y[18 + 2 * j]
        a_prev, b_prev = daq[DAQ_INTEGRALS + 2 * j], daq[DAQ_INTEGRALS + 2 * j + 1]
        out[O_MESH + N_DIAG + 1 + j] = (a + period * b_prev - a_prev) * inv_t2
        daq[DAQ_INTEGRALS + 2 * j] = a
        daq[DAQ_INTEGRALS + 2 * j + 1] = b


@kernel_inline
def motor_torque(mc: np.ndarray, ms: np.ndarray, command: float, commit: bool) -> float:
    """The torque [N m] the inverter applies over the next physics step for a command
    (physics.inverter: reference, delay line, current loop); with `commit` the step is
    taken (the state advances), else only looked at."""
    r = command
    quantum = mc[inv.M_QUANTUM]
    if quantum > 0.0:
        r = math.floor(r / quantum + 0.5) * quantum
    limit = mc[inv.M_LIMIT]
    if limit > 0.0:  # after the rounding: never beyond the limit
        r = min(max(r, -limit), limit)
    if ms[inv.S_STARTED] < 0.5:  # as if this reference had held for ever
        if not commit:
            return r
        for i in range(inv.S_LINE, ms.shape[0]):
            ms[i] = r
        ms[inv.S_LAG] = r
        ms[inv.S_STARTED] = 1.0
    n = ms.shape[0] - inv.S_LINE  # delay + 1
    index = int(ms[inv.S_INDEX])
    # The line's oldest entry, written `delay` steps ago (this reference without delay).
    delayed = r if n == 1 else ms[inv.S_LINE + (index + 1) % n]
    lag = ms[inv.S_LAG]
    applied = delayed + (lag - delayed) * mc[inv.M_MEAN]
    if commit:
        ms[inv.S_LINE + index] = r
        ms[inv.S_INDEX] = (index + 1) % n
        ms[inv.S_LAG] = delayed + (lag - delayed) * mc[inv.M_DECAY]
    return applied


@kernel_jit
def motor_torque_now(mc: np.ndarray, ms: np.ndarray, command: float) -> float:
    """What the inverter would apply over the next physics step (nothing advances)."""
    if mc[inv.M_ON] < 0.5:
        return command
    return motor_torque(mc, ms, command, False)


@kernel_inline
def _drive(y: np.ndarray, steps: int, h: float, m_d: float, m_l: float, p: np.ndarray,
           kx: np.ndarray, kc: np.ndarray, kz: np.ndarray, work: np.ndarray,
           mc: np.ndarray, ms: np.ndarray) -> int:
    """advance() under the command m_d, through the inverter when it is not ideal."""
    if mc[inv.M_ON] < 0.5:
        return advance(y, steps, h, m_d, m_l, p, kx, kc, kz, work)
    taken = 0
    for _ in range(steps):
        taken += advance(y, 1, h, motor_torque(mc, ms, m_d, True), m_l, p, kx, kc, kz, work)
    return taken


@kernel_jit
def sample_period(y: np.ndarray, daq: np.ndarray, steps: int, h: float, m_d: float,
                  m_l: float, p: np.ndarray, kx: np.ndarray, kc: np.ndarray, kz: np.ndarray,
                  work: np.ndarray, out: np.ndarray, mc: np.ndarray, ms: np.ndarray) -> int:
    """Advance one sensor period under the command m_d (through the inverter mc, ms) and
    write the sampled sensors and diagnostics into out.

    Anti-aliasing as a DAQ would do it, exactly rather than by sampling the fine steps:

    * velocities are period means, Delta theta / T (a boxcar of width T: the usual
      encoder velocity), centred T/2 before the sample instant;
    * accelerations are second differences of displacement over two periods,
      (Delta_k - Delta_(k-1)) / T^2, i.e. the true acceleration filtered by a
      triangular window of width 2T: a sinc^2(f T) filter with zeros at every
      multiple of the sample rate, -48 dB to -68 dB at the mesh harmonics 47-49 that
      would fold onto orders 3-1 at 10 kHz, with a pure delay of T;
    * angles and the mesh diagnostics are instantaneous values at the sample instant;
      F_N and delta are given a second time through the same triangular window as the
      accelerations (exact, from their integrals), for alias-free order analysis.
    """
    _start_period(y, daq, p)
    taken = _drive(y, steps, h, m_d, m_l, p, kx, kc, kz, work, mc, ms)
    _sample(y, daq, steps * h, p, kx, kc, kz, work, out)
    return taken


# How the motor forms its torque ripple within a block (run_block's `mode`).
RIPPLE_NONE, RIPPLE_HARMONIC, RIPPLE_HELD = 0, 1, 2


@kernel_inline
def joint_angle(y: np.ndarray, daq: np.ndarray, p: np.ndarray, joint: int) -> float:
    """Absolute angle [rad] of joint 0 drive, 1 gear, 2 pinion, 3 load at state y.

    The same arithmetic as the sampled encoder angles (`_sample`), so at a sample
    instant it equals what the encoder reports.
    """
    offset = daq[DAQ_PERIODS] * p[MESH_ANGLE]
    theta_g = y[0]
    if joint == 0:
        return theta_g + y[1] + offset
    if joint == 1:
        return theta_g + offset
    g = p[R_BG] / p[R_BP]
    theta_p = (p[R_BG] * theta_g - y[2]) / p[R_BP] + offset * g
    return theta_p if joint == 2 else theta_p + y[3]


@kernel_inline
def harmonic_sum(orders: np.ndarray, w: np.ndarray, phase: float) -> float:
    """sum_h w_c,h cos(h phase) + w_s,h sin(h phase), w = (w_c,1, w_s,1, w_c,2, ...)."""
    y = 0.0
    for i in range(orders.shape[0]):
        h = orders[i]
        y += w[2 * i] * math.cos(h * phase) + w[2 * i + 1] * math.sin(h * phase)
    return y


@kernel_inline
def _harmonic(y: np.ndarray, daq: np.ndarray, p: np.ndarray, orders: np.ndarray,
              w: np.ndarray, w_from: np.ndarray, r: float, joint: int, teeth: float,
              gain: float, limit: float) -> float:
    """The synthesised ripple at state y: clip(gain * harmonic_sum, +-limit), with the
    coefficients r of the way from w_from to w (the sum is linear in them)."""
    phase = teeth * joint_angle(y, daq, p, joint)
    total = harmonic_sum(orders, w, phase)
    if r < 1.0:
        total = r * total + (1.0 - r) * harmonic_sum(orders, w_from, phase)
    u = gain * total
    return min(max(u, -limit), limit)


@kernel_jit
def harmonic_ripple(y: np.ndarray, daq: np.ndarray, p: np.ndarray, orders: np.ndarray,
                    w: np.ndarray, w_from: np.ndarray, r: float, joint: int, teeth: float,
                    gain: float, limit: float) -> float:
    """The ripple run_block synthesises at state y (before the fade)."""
    return _harmonic(y, daq, p, orders, w, w_from, r, joint, teeth, gain, limit)


@kernel_jit
def run_block(y: np.ndarray, daq: np.ndarray, steps: int, h: float, m_l: float,
              p: np.ndarray, kx: np.ndarray, kc: np.ndarray, kz: np.ndarray, work: np.ndarray,
              steady: float, fade0: float, fade_step: float, mode: int, orders: np.ndarray,
              w: np.ndarray, w_from: np.ndarray, joint: int, teeth: float, gain: float,
              limit: float,
              held_at: np.ndarray, held_value: np.ndarray, held_before: float,
              extra: np.ndarray, rows: np.ndarray, applied: np.ndarray, mc: np.ndarray,
              ms: np.ndarray) -> int:
    """len(rows) sensor periods with the motor forming its torque at every physics step.

    M_d = T_s + u at each of the `steps` RK4 steps of a period, held over the step
    (the inverter's own update rate), with the ripple u by `mode`:

    * RIPPLE_HARMONIC: u = clip(gain * harmonic_sum(orders, w_s, teeth theta_joint),
      +-limit), synthesised from the motor's own angle (joint_angle) at the step, with
      the coefficients w_s = w_from + (w - w_from) (s + 1) / S ramped from the set in
      force before the call to the new one across its S physics steps (s = 0 .. S - 1):
      an inverter ramping its set-points, so a new set makes no step in the torque;
    * RIPPLE_HELD: u = the latest held_value whose held_at (physics-step index within
      this call, increasing) has been reached, held_before until the first;
    * RIPPLE_NONE: u = 0;

    times the fade fade0 - fade_step * i of period i (clipped to [0, 1]), plus extra[s]
    at physics step s when extra is not empty (an injected test torque). The command
    T_s + u goes through the inverter (mc, ms) to the torque M_d the rig gets. rows[i]
    is sampled at the end of period i; applied[i] = (T_s, u, M_d) at its first step,
    i.e. what was commanded and applied from the period's start on.
    """
    taken = 0
    held = held_before
    next_held = 0
    ramp = 1.0 / (rows.shape[0] * steps)
    for i in range(rows.shape[0]):
        _start_period(y, daq, p)
        fade = min(max(fade0 - fade_step * i, 0.0), 1.0)
        for j in range(steps):
            s = i * steps + j
            u = 0.0
            if mode == RIPPLE_HARMONIC:
                u = _harmonic(y, daq, p, orders, w, w_from, (s + 1) * ramp, joint, teeth,
                              gain, limit) * fade
            elif mode == RIPPLE_HELD:
                while next_held < held_at.shape[0] and held_at[next_held] <= s:
                    held = held_value[next_held]
                    next_held += 1
                u = held * fade
            if extra.shape[0] > 0:
                u += extra[s]
            m_d = steady + u
            if mc[inv.M_ON] > 0.5:
                m_d = motor_torque(mc, ms, m_d, True)
            if j == 0:
                applied[i, 0] = steady
                applied[i, 1] = u
                applied[i, 2] = m_d
            taken += advance(y, 1, h, m_d, m_l, p, kx, kc, kz, work)
        _sample(y, daq, steps * h, p, kx, kc, kz, work, rows[i])
    return taken


@kernel_jit
def run_open_loop(y: np.ndarray, daq: np.ndarray, steps: int, h: float, m_d: np.ndarray,
                  m_l: float, p: np.ndarray, kx: np.ndarray, kc: np.ndarray, kz: np.ndarray,
                  work: np.ndarray, out: np.ndarray, mc: np.ndarray, ms: np.ndarray) -> int:
    """sample_period for every drive torque command in m_d (one per tick), rows into out."""
    taken = 0
    for k in range(m_d.shape[0]):
        taken += sample_period(y, daq, steps, h, m_d[k], m_l, p, kx, kc, kz, work, out[k],
                               mc, ms)
    return taken
