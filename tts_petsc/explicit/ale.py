r"""Climbers at the lumped-mass level: the ALE mass flow through a moving node, derived from the
paper's element equations with nodal (trapezoid) quadrature, and its explicit step.

Derivation.  An element k of material length l = p_b - p_a carries, by Eqs. 5-6, the material
velocity dX/dt = N_e X_e' of Eq. 6; at its end nodes (xi = -1, +1) the extended shape function is
N_e = (I, 0, -X', 0) and (0, I, 0, -X'), X' = D / l, D = X_b - X_a, so the material velocity there
is U_a = V_a - w_a D / l and U_b = V_b - w_b D / l (w = dp/dt of the node; 0 at a normal node).
The mass matrix of Eq. 14 integrated by the trapezoid rule at the two nodes (the quadrature that
turns the consistent mass matrix into the lumped one) gives the element's kinetic energy

    T_k = (rho A l / 4) (|U_a|^2 + |U_b|^2),                                            (L1)

and with Eqs. 10-11 evaluated the same way (nodal gravity, the strain energy of Eq. 15 unchanged)
the lumped Lagrangian L = sum_k T_k + sum_i M_i |V_i|^2 / 2 - E_s - sum_i m_i phi(X_i), with the
nodal masses m_i = M_i + rho A (l_{i-1} + l_i) / 2 (M_i the point mass).  Eq. 9 (d'Alembert) is
the Euler-Lagrange equation of L in X_i; the climbers' p follow their paths (C1 of Eq. 20 held
exactly: p, w known, so p is no unknown of the explicit steps), the normal nodes keep p (C2).
From (L1):

    dT/dV_i = m_i V_i + b_i,            b_i = -(rho A w_i / 2) (X_{i+1} - X_{i-1}),       (L2)
    dT/dX_a = +Phi_k,  dT/dX_b = -Phi_k,  Phi_k = (rho A / 2) (w_a U_a + w_b U_b),         (L3)

so the X-equation of node i (Eq. 22's X rows, lumped) is the momentum balance

    d/dt (m_i V_i + b_i) = G_i,   G_i = F_i - m_i grad phi(X_i) + sum_{k at i} (+-) Phi_k,   (L4)

F_i the elastic and damping forces.  (L4) is the mass flow through the climber: behind it (the
element that grows at the rate w) the node gains the mass rho A w / 2 a second and, with Phi,
the momentum that mass has, the material velocity at the climber U; ahead of it the node loses
the same mass with its momentum.  The climber's node keeps m_c = M_c + rho A (l_- + l_+) / 2
(constant while it moves).  The sum of the Phi terms is zero, so the total momentum
P = sum_i (m_i V_i + b_i) (the trapezoid of int rho A U dp plus the point masses) changes only by
the external forces, and the total mass sum m_i is rho A L plus the point masses whatever p is.

The drive force is the p-row of Eq. 22 (lambda in :mod:`tts_petsc.assembly`'s sign: the
generalised force along +p that holds the node on its path),

    lambda_i = d/dt (dT/dw_i) - dT/dp_i + dE_s/dp_i + dD/dp_i + sum_k (dl_k/dp_i) (rho A / 2) (phi_a + phi_b),   (L5)

dT/dw_i = -(rho A / 2) sum_{k at i} U_i^k . D_k,
dT/dl_k = (rho A / 4) (|U_a|^2 + |U_b|^2) + (rho A / (2 l)) (w_a U_a + w_b U_b) . D,

evaluated after the step with the node's acceleration from (L4), dV_i/dt = (G_i - db_i/dt -
dm_i/dt V_i) / m_i, and the path's dw/dt (:func:`tts_petsc.physics.kernels.climbers.path_at`;
the impulse of a constant-speed profile's speed jump is not in it: the step holding a jump shows
the regular force).

The step (one of :func:`advance_ale`) keeps (L4)'s momentum exactly (to round-off): a half kick
u += (h / 2) G / m (P_i += (h / 2) G_i); the drift, during which the momenta P_i of the nodes next
to a climber are constant while their masses and b_i change with the path, their velocity for the
drift P_i - b_i over m_i at the half step (b_i at the predicted half-step positions), at its end
V_i = (R P_i - b_i) / m_i with the new masses and positions (R the frame's rotation over the step:
P is an inertial vector); the forces at the new state, the second half kick.  Normal nodes away
from climbers step exactly as without them (:mod:`.kernels`).  Velocities are inertial ones in
the rotating axes, W = u + omega x (X0 + x).

Arrays (per node, so that a subset of the nodes steps with its ghosts): ``p`` (n,) material
coordinates (m), ``rate`` (n,) their rates w (m/s, 0 at normal nodes), ``point_mass`` (n,) kg;
``cnode`` (q,) the node of each moving node's climber row ``ctable`` (q, ROW); ``near`` the
sorted nodes within one of a climber (the ones whose mass or b moves), ``moving_cells`` the
elements with a moving node.  The chain is a path: element k joins nodes k and k + 1.
"""
from __future__ import annotations

import numpy as np

from ..physics.kernels.climbers import jump_inside, path_at
from ..physics.profiles import JUMP_CLIMBER, JUMP_DV, JUMP_SIDE, JUMP_TIME
from ..physics.kernels.element import (EA, ETA, GRAVITY, GREEN, MU_L, OMEGA, ORIGIN, STRAIN, _damping_engineering,
                                       _damping_green, _elastic)
from ..physics.kernels.gravity import gravity_at
from ..physics.kernels.jit import jit
from .kernels import _drift, _kick, force_pass, green_eps_range


@jit
def set_paths(t, ctable, cnode, p, rate, l0, mass, point_mass, mu_l):
    """Move every climber's node to its path at t (s): p, rate, the lengths of its two elements
    and the masses of its node and neighbours (m_i = M_i + rho A (l_{i-1} + l_i) / 2)."""
    n = p.shape[0]
    for j in range(cnode.shape[0]):
        c = cnode[j]
        p[c], rate[c], _ = path_at(ctable[j], t)
    for j in range(cnode.shape[0]):
        c = cnode[j]
        l0[c - 1] = p[c] - p[c - 1]
        l0[c] = p[c + 1] - p[c]
    for j in range(cnode.shape[0]):
        for i in range(cnode[j] - 1, cnode[j] + 2):
            m = point_mass[i]
            if i > 0:
                m += 0.5 * mu_l * l0[i - 1]
            if i < n - 1:
                m += 0.5 * mu_l * l0[i]
            mass[i] = m


@jit
def _inertial(x, u, i, wz, c0, c1):
    """W = u + omega x (X0 + x) of node i (omega along z), m/s."""
    return u[i, 0] - wz * x[i, 1] + c0, u[i, 1] + wz * x[i, 0] + c1, u[i, 2]


@jit
def _b(x, rate, i, mu_l, out):
    """b_i of (L2) into out (3,), kg m/s."""
    out[0] = out[1] = out[2] = 0.0
    if rate[i] != 0.0:                           # a moving node is never an end node
        k = -0.5 * mu_l * rate[i]
        for d in range(3):
            out[d] = k * (x[i + 1, d] - x[i - 1, d])


@jit
def ale_flux(x, u, acc, cells, l0, mass, rate, fixed, params, moving_cells):
    """Add (L3)'s Phi_k / m (and the damping of the moving lengths' rate) to acc of the nodes of
    the elements with a moving node, m/s^2."""
    mu_l, EA_, eta, law = params[MU_L], params[EA], params[ETA], params[STRAIN]
    wz = params[OMEGA + 2]
    c0, c1 = -wz * params[ORIGIN + 1], wz * params[ORIGIN]
    f = np.zeros((1, 8))
    dummy = np.zeros((1, 8, 8))
    H4 = np.empty((4, 4))
    for m in range(moving_cells.shape[0]):
        k = moving_cells[m]
        a, b = cells[k, 0], cells[k, 1]
        l = l0[k]
        Wa = _inertial(x, u, a, wz, c0, c1)
        Wb = _inertial(x, u, b, wz, c0, c1)
        wa, wb = rate[a], rate[b]
        phi = np.empty(3)
        for d in range(3):
            D = x[b, d] - x[a, d]
            phi[d] = 0.5 * mu_l * (wa * (Wa[d] - wa * D / l) + wb * (Wb[d] - wb * D / l))
        if eta > 0.0:                            # the strain rate of the moving length (force_pass took ldot = 0)
            qk = (x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2], 0.0, l)
            for sgn, wa_, wb_ in ((1.0, wa, wb), (-1.0, 0.0, 0.0)):
                vk = (u[a, 0], u[a, 1], u[a, 2], u[b, 0], u[b, 1], u[b, 2], wa_, wb_)
                for j in range(8):
                    f[0, j] = 0.0
                if law == GREEN:
                    _damping_green(EA_, eta, qk, vk, f, 0, False, dummy, dummy, H4)
                else:
                    _damping_engineering(EA_, eta, qk, vk, f, 0, False, dummy, dummy, H4)
                for d in range(3):
                    if not fixed[a]:
                        acc[a, d] -= sgn * f[0, d] / mass[a]
                    if not fixed[b]:
                        acc[b, d] -= sgn * f[0, 3 + d] / mass[b]
        for d in range(3):
            if not fixed[a]:
                acc[a, d] += phi[d] / mass[a]
            if not fixed[b]:
                acc[b, d] -= phi[d] / mass[b]


@jit
def advance_ale(x, u, acc, steps, t0, s0, h, cells, l0, mass, point_mass, p, rate, fixed, params, rot, A, B,
                ctable, cnode, near, moving_cells, jumps, drive, work, e_lo, e_hi):
    """``steps`` momentum-conserving kick-drift-kick steps of length h (s), the first at
    t0 + s0 h (s), with the climbers on their paths (module docstring); acc must hold the stored
    accelerations of the state then (:func:`forces`), ``drive`` its drive forces (left at the end
    state's); each climber's drive work of the steps is added to its work[j] (:func:`book_work`).
    Returns the largest max(eps, 0) of the elements [e_lo, e_hi) (all of them: 0, len(cells))."""
    wz = params[OMEGA + 2]
    if params[OMEGA] != 0.0 or params[OMEGA + 1] != 0.0:
        raise ValueError("lumped steps: the frame must rotate about z")
    mu_l = params[MU_L]
    c0, c1 = -wz * params[ORIGIN + 1], wz * params[ORIGIN]
    cs, sn = rot[0], rot[1]
    nn = near.shape[0]
    P = np.empty((nn, 3))
    Wh = np.empty((nn, 3))
    xh = x.copy() if nn > 0 else x
    bb = np.empty(3)
    eps_max = 0.0
    some = (e_lo != 0 or e_hi != cells.shape[0]) and params[STRAIN] == GREEN
    for s in range(steps):
        t = t0 + (s0 + s) * h
        _kick(u, acc, fixed, 0.5 * h)
        for r in range(nn):                       # P = m W + b at t (masses, b of the state at t)
            i = near[r]
            W = _inertial(x, u, i, wz, c0, c1)
            _b(x, rate, i, mu_l, bb)
            for d in range(3):
                P[r, d] = mass[i] * W[d] + bb[d]
                Wh[r, d] = W[d]
        set_paths(t + 0.5 * h, ctable, cnode, p, rate, l0, mass, point_mass, mu_l)
        for r in range(nn):                       # predicted half-step positions (in the axes at t)
            i = near[r]
            for d in range(3):
                xh[i, d] = x[i, d] + 0.5 * h * Wh[r, d]
        for r in range(nn):                       # the drift velocity (P - b) / m at the half step
            i = near[r]
            _b(xh, rate, i, mu_l, bb)
            if fixed[i]:
                continue
            u[i, 0] = (P[r, 0] - bb[0]) / mass[i] + wz * x[i, 1] - c0
            u[i, 1] = (P[r, 1] - bb[1]) / mass[i] - wz * x[i, 0] - c1
            u[i, 2] = (P[r, 2] - bb[2]) / mass[i]
        _drift(x, u, fixed, h, wz, rot, A, B)
        set_paths(t + h, ctable, cnode, p, rate, l0, mass, point_mass, mu_l)
        for r in range(nn):                       # V = (R P - b) / m at t + h
            i = near[r]
            if fixed[i]:
                continue
            _b(x, rate, i, mu_l, bb)
            R0, R1 = cs * P[r, 0] - sn * P[r, 1], sn * P[r, 0] + cs * P[r, 1]
            u[i, 0] = (R0 - bb[0]) / mass[i] + wz * x[i, 1] - c0
            u[i, 1] = (R1 - bb[1]) / mass[i] - wz * x[i, 0] - c1
            u[i, 2] = (P[r, 2] - bb[2]) / mass[i]
        eps = forces(x, u, acc, cells, l0, mass, rate, fixed, params, moving_cells)
        eps_max = max(eps_max, green_eps_range(x, cells, l0, e_lo, e_hi) if some else eps)
        _kick(u, acc, fixed, 0.5 * h)
        book_work(t, h, x, u, acc, cells, l0, mass, rate, params, ctable, cnode, jumps, drive, work)
    return eps_max


@jit
def book_work(t, h, x, u, acc, cells, l0, mass, rate, params, ctable, cnode, jumps, drive, work):
    """work[j] += climber j's drive work int lambda_j w_j dt of the step from t to t + h (J): the
    trapezoid of lambda w with ``drive`` (the forces at t) and the forces at t + h, which it
    leaves in ``drive``; a speed jump Dw inside the step (its impulse, not in the regular force)
    adds J (w- + w+) / 2, J = Delta dT/dw = (rho A / 2) (Dw sum_k |D_k|^2 / l_k - DW . (D_- + D_+)),
    DW = (rho A Dw / 2) (D_- + D_+) / m the node's velocity jump that keeps (L2)'s momentum."""
    q = cnode.shape[0]
    if q == 0:
        return
    before = np.empty(q)
    w0 = np.empty(q)
    for j in range(q):
        before[j] = drive[j]
        w0[j] = path_at(ctable[j], t)[1]
    drive_forces(t + h, x, u, acc, cells, l0, mass, rate, params, ctable, cnode, drive)
    mu_l = params[MU_L]
    for j in range(q):
        w1 = path_at(ctable[j], t + h)[1]
        work[j] += 0.5 * h * (before[j] * w0[j] + drive[j] * w1)
    for i in range(jumps.shape[0]):
        if jump_inside(jumps[i, JUMP_TIME], jumps[i, JUMP_SIDE] == 1.0, t, t + h):
            j = int(jumps[i, JUMP_CLIMBER])
            c = cnode[j]
            dw = jumps[i, JUMP_DV]
            J, S = 0.0, 0.0
            for d in range(3):
                Dm, Dp = x[c, d] - x[c - 1, d], x[c + 1, d] - x[c, d]
                J += dw * (Dm * Dm / l0[c - 1] + Dp * Dp / l0[c])
                S += (Dm + Dp) * (Dm + Dp)
            J = 0.5 * mu_l * (J - 0.5 * mu_l * dw * S / mass[c])
            work[j] += J * (2.0 * w0[j] + dw) / 2.0          # w- = w(t): the path's rate before the jump


@jit
def forces(x, u, acc, cells, l0, mass, rate, fixed, params, moving_cells):
    """acc = G / m of (L4) at the current state (:func:`.kernels.force_pass` and :func:`ale_flux`);
    returns max(eps, 0)."""
    eps = force_pass(x, u, cells, l0, mass, fixed, params, acc)
    if moving_cells.shape[0] > 0:
        ale_flux(x, u, acc, cells, l0, mass, rate, fixed, params, moving_cells)
    return eps


@jit
def drive_forces(t, x, u, acc, cells, l0, mass, rate, params, ctable, cnode, out):
    """lambda of (L5) of each climber at time t (s) into out (q,), N, from the state after a step
    (acc = G / m of that state)."""
    mu_l, EA_, eta, law = params[MU_L], params[EA], params[ETA], params[STRAIN]
    wz = params[OMEGA + 2]
    o0, o1, o2 = params[ORIGIN], params[ORIGIN + 1], params[ORIGIN + 2]
    c0, c1 = -wz * o1, wz * o0
    f = np.zeros((1, 8))
    dummy = np.zeros((1, 8, 8))
    H4 = np.empty((4, 4))
    for j in range(cnode.shape[0]):
        c = cnode[j]
        _, w, wdot = path_at(ctable[j], t)
        Wc = _inertial(x, u, c, wz, c0, c1)
        Wm = _inertial(x, u, c - 1, wz, c0, c1)
        Wp = _inertial(x, u, c + 1, wz, c0, c1)
        mdot = 0.5 * mu_l * (rate[c + 1] - rate[c - 1])
        ac = np.empty(3)
        for d in range(3):                         # dV_c/dt = (G - db/dt - dm/dt V) / m of (L4)
            bdot = -0.5 * mu_l * (wdot * (x[c + 1, d] - x[c - 1, d]) + w * (Wp[d] - Wm[d]))
            ac[d] = acc[c, d] - (bdot + mdot * Wc[d]) / mass[c]
        lam = 0.0
        for side in range(2):                      # element behind (c-1, c) and ahead (c, c+1) in +p
            k = c - 1 + side
            a, b = cells[k, 0], cells[k, 1]
            l = l0[k]
            dl_dp = 1.0 if side == 0 else -1.0     # l = p_b - p_a: the node is b behind, a ahead
            Wa = Wm if side == 0 else Wc
            Wb = Wc if side == 0 else Wp
            wa, wb = rate[a], rate[b]
            ldot = wb - wa
            Ua, Ub, D, Dd, Uc = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
            for d in range(3):
                D[d] = x[b, d] - x[a, d]
                Dd[d] = Wb[d] - Wa[d]
                Ua[d] = Wa[d] - wa * D[d] / l
                Ub[d] = Wb[d] - wb * D[d] / l
                Uc[d] = Ub[d] if side == 0 else Ua[d]
            # d/dt (dT/dw_c) = -(rho A / 2) (dU/dt . D + U . dD/dt)
            S = 0.0
            for d in range(3):
                Udot = ac[d] - wdot * D[d] / l - w * (Dd[d] / l - D[d] * ldot / (l * l))
                S += Udot * D[d] + Uc[d] * Dd[d]
            lam -= 0.5 * mu_l * S
            # - dT/dl dl/dp
            UU = Ua[0] * Ua[0] + Ua[1] * Ua[1] + Ua[2] * Ua[2] + Ub[0] * Ub[0] + Ub[1] * Ub[1] + Ub[2] * Ub[2]
            flux = 0.0
            for d in range(3):
                flux += (wa * Ua[d] + wb * Ub[d]) * D[d]
            lam -= dl_dp * (0.25 * mu_l * UU + 0.5 * mu_l * flux / l)
            # dE_s/dp + dD/dp (the kernels' gradient slots 6, 7: p_a, p_b)
            qk = (x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2], 0.0, l)
            for jj in range(8):
                f[0, jj] = 0.0
            _elastic(EA_, law, qk, f, 0, False, dummy, H4)
            if eta > 0.0:
                vk = (u[a, 0], u[a, 1], u[a, 2], u[b, 0], u[b, 1], u[b, 2], wa, wb)
                if law == GREEN:
                    _damping_green(EA_, eta, qk, vk, f, 0, False, dummy, dummy, H4)
                else:
                    _damping_engineering(EA_, eta, qk, vk, f, 0, False, dummy, dummy, H4)
            lam += f[0, 7] if side == 0 else f[0, 6]
            # nodal gravity: d(m phi)/dl
            pa = gravity_at(params, GRAVITY, o0 + x[a, 0], o1 + x[a, 1], o2 + x[a, 2], False)[0]
            pb = gravity_at(params, GRAVITY, o0 + x[b, 0], o1 + x[b, 1], o2 + x[b, 2], False)[0]
            lam += dl_dp * 0.5 * mu_l * (pa + pb)
        out[j] = lam


@jit
def momentum(x, u, mass, rate, params):
    """The total momentum sum_i (m_i W_i + b_i) of (L2) (inertial, in the rotating axes), kg m/s."""
    mu_l = params[MU_L]
    wz = params[OMEGA + 2]
    c0, c1 = -wz * params[ORIGIN + 1], wz * params[ORIGIN]
    out = np.zeros(3)
    bb = np.empty(3)
    n = x.shape[0]
    for i in range(n):
        W = _inertial(x, u, i, wz, c0, c1)
        for d in range(3):
            out[d] += mass[i] * W[d]
        _b(x, rate, i, mu_l, bb)
        for d in range(3):
            out[d] += bb[d]
    return out


@jit
def kinetic_correction(x, u, cells, l0, rate, params, moving_cells):
    """(L1) minus sum_i m_i |u_i|^2 / 2 over the elements with a moving node (velocities relative
    to the frame), J: the lumped kinetic energy's share of the mass flow."""
    mu_l = params[MU_L]
    out = 0.0
    for m in range(moving_cells.shape[0]):
        k = moving_cells[m]
        a, b = cells[k, 0], cells[k, 1]
        l = l0[k]
        for i, w in ((a, rate[a]), (b, rate[b])):
            if w == 0.0:
                continue
            for d in range(3):
                D = x[b, d] - x[a, d]
                U = u[i, d] - w * D / l
                out += 0.25 * mu_l * l * (U * U - u[i, d] * u[i, d])
    return out


@jit
def inertial_energies(x, u, cells, l0, mass, rate, params, moving_cells):
    """(kinetic (L1) with the inertial velocities, strain, gravity sum m_i phi(X_i)) of every node
    and element, J: the lumped model's energies in an orbiting frame, whose balance with the drive
    work sum lambda w is the model's own."""
    mu_l, EA_, law = params[MU_L], params[EA], params[STRAIN]
    wz = params[OMEGA + 2]
    o0, o1, o2 = params[ORIGIN], params[ORIGIN + 1], params[ORIGIN + 2]
    c0, c1 = -wz * o1, wz * o0
    kin = strain = grav = 0.0
    for i in range(x.shape[0]):
        W = _inertial(x, u, i, wz, c0, c1)
        kin += 0.5 * mass[i] * (W[0] * W[0] + W[1] * W[1] + W[2] * W[2])
        grav += mass[i] * gravity_at(params, GRAVITY, o0 + x[i, 0], o1 + x[i, 1], o2 + x[i, 2], False)[0]
    for k in range(cells.shape[0]):
        a, b = cells[k, 0], cells[k, 1]
        d0, d1, d2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        l = l0[k]
        eps = (dd - l * l) / (2.0 * l * l) if law == GREEN else (dd - l * l) / (l * (np.sqrt(dd) + l))
        if eps > 0.0:
            strain += 0.5 * EA_ * l * eps * eps
    for m in range(moving_cells.shape[0]):
        k = moving_cells[m]
        a, b = cells[k, 0], cells[k, 1]
        l = l0[k]
        for i in (a, b):
            w = rate[i]
            if w == 0.0:
                continue
            W = _inertial(x, u, i, wz, c0, c1)
            for d in range(3):
                U = W[d] - w * (x[b, d] - x[a, d]) / l
                kin += 0.25 * mu_l * l * (U * U - W[d] * W[d])
    return kin, strain, grav
