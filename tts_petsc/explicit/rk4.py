r"""The classical fourth-order Runge-Kutta method on the lumped-mass chain, for comparison with
the symplectic steps (``-ts_type rk`` with ``tether.mass = "lumped"``): not symplectic, so its
energy error drifts over long runs (by the step's h^5 error a step, tiny at the stable step),
where kick-drift-kick keeps it bounded.

State per node: the position x in the rotating frame and the momentum Q_i = m_i W_i + b_i of
:mod:`.ale` (L2) (W the inertial velocity in the rotating axes; b = 0 and Q = m W away from the
climbers), so that the mass flow through a climber keeps the total momentum exactly at every
stage.  The equations, in the axes turning at omega about z,

    dx_i/dt = W_i - omega x (X0 + x_i),    dQ_i/dt = G_i(x, W, t) - omega x Q_i,
    W_i = (Q_i - b_i(x, t)) / m_i(t),

G of (L4); fixed nodes do not move.  The step length is the symplectic one's (the stable step of
:mod:`.chain`: RK4's stability interval on the imaginary axis, 2 sqrt 2, is wider than velocity
Verlet's 2, so it is stable there too).
"""
from __future__ import annotations

import numpy as np

from ..physics.kernels.element import MU_L, OMEGA, ORIGIN
from ..physics.kernels.jit import jit
from .ale import _b, book_work, forces, set_paths


@jit
def _to_momentum(x, u, mass, rate, params, Q):
    """Q = m W + b of every node from the velocities u relative to the frame."""
    mu_l, wz = params[MU_L], params[OMEGA + 2]
    c0, c1 = -wz * params[ORIGIN + 1], wz * params[ORIGIN]
    bb = np.empty(3)
    for i in range(x.shape[0]):
        _b(x, rate, i, mu_l, bb)
        Q[i, 0] = mass[i] * (u[i, 0] - wz * x[i, 1] + c0) + bb[0]
        Q[i, 1] = mass[i] * (u[i, 1] + wz * x[i, 0] + c1) + bb[1]
        Q[i, 2] = mass[i] * u[i, 2] + bb[2]


@jit
def _to_velocity(x, Q, mass, rate, fixed, params, u):
    """u = (Q - b) / m - omega x (X0 + x) of every free node (0 on a fixed one)."""
    mu_l, wz = params[MU_L], params[OMEGA + 2]
    c0, c1 = -wz * params[ORIGIN + 1], wz * params[ORIGIN]
    bb = np.empty(3)
    for i in range(x.shape[0]):
        if fixed[i]:
            u[i, 0] = u[i, 1] = u[i, 2] = 0.0
            continue
        _b(x, rate, i, mu_l, bb)
        u[i, 0] = (Q[i, 0] - bb[0]) / mass[i] + wz * x[i, 1] - c0
        u[i, 1] = (Q[i, 1] - bb[1]) / mass[i] - wz * x[i, 0] - c1
        u[i, 2] = (Q[i, 2] - bb[2]) / mass[i]


@jit
def _rates(t, x, Q, u, acc, cells, l0, mass, point_mass, p, rate, fixed, params, ctable, cnode, moving_cells,
           dx, dQ):
    """(dx/dt, dQ/dt) of the module docstring at (t, x, Q) into dx, dQ; u, acc scratch (left
    holding the stage's velocities and G / m).  Returns max(eps, 0)."""
    wz = params[OMEGA + 2]
    set_paths(t, ctable, cnode, p, rate, l0, mass, point_mass, params[MU_L])
    _to_velocity(x, Q, mass, rate, fixed, params, u)
    eps = forces(x, u, acc, cells, l0, mass, rate, fixed, params, moving_cells)
    for i in range(x.shape[0]):
        if fixed[i]:
            for d in range(3):
                dx[i, d] = dQ[i, d] = 0.0
            continue
        for d in range(3):
            dx[i, d] = u[i, d]
        dQ[i, 0] = mass[i] * acc[i, 0] + wz * Q[i, 1]
        dQ[i, 1] = mass[i] * acc[i, 1] - wz * Q[i, 0]
        dQ[i, 2] = mass[i] * acc[i, 2]
    return eps


@jit
def advance_rk4(x, u, acc, steps, t0, h, cells, l0, mass, point_mass, p, rate, fixed, params, ctable, cnode,
                moving_cells, jumps, drive, work):
    """``steps`` classical RK4 steps of length h (s) from t0 (s) in place on x, u (and acc, p,
    rate, l0, mass left at the end state); ``drive`` the drive forces at t0 (left at the end
    state's), each climber's drive work of the steps added to its work[j] (:func:`.ale.book_work`,
    with the forces of each step's first stage).  Returns the largest max(eps, 0) met."""
    if params[OMEGA] != 0.0 or params[OMEGA + 1] != 0.0:
        raise ValueError("lumped steps: the frame must rotate about z")
    n = x.shape[0]
    Q = np.empty((n, 3))
    xs, Qs = np.empty((n, 3)), np.empty((n, 3))
    kx = np.empty((4, n, 3))
    kQ = np.empty((4, n, 3))
    set_paths(t0, ctable, cnode, p, rate, l0, mass, point_mass, params[MU_L])
    _to_momentum(x, u, mass, rate, params, Q)
    eps_max = 0.0
    for s in range(steps):
        t = t0 + s * h
        for stage in range(4):
            f = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
            for i in range(n):
                for d in range(3):
                    xs[i, d] = x[i, d] + f * kx[stage - 1, i, d] if stage else x[i, d]
                    Qs[i, d] = Q[i, d] + f * kQ[stage - 1, i, d] if stage else Q[i, d]
            eps_max = max(eps_max, _rates(t + f, xs, Qs, u, acc, cells, l0, mass, point_mass, p, rate, fixed,
                                          params, ctable, cnode, moving_cells, kx[stage], kQ[stage]))
            if stage == 0 and s > 0:             # the state at t: the previous step's drive work
                book_work(t - h, h, x, u, acc, cells, l0, mass, rate, params, ctable, cnode, jumps, drive, work)
        for i in range(n):
            for d in range(3):
                x[i, d] += h / 6.0 * (kx[0, i, d] + 2.0 * kx[1, i, d] + 2.0 * kx[2, i, d] + kx[3, i, d])
                Q[i, d] += h / 6.0 * (kQ[0, i, d] + 2.0 * kQ[1, i, d] + 2.0 * kQ[2, i, d] + kQ[3, i, d])
    t1 = t0 + steps * h
    set_paths(t1, ctable, cnode, p, rate, l0, mass, point_mass, params[MU_L])
    _to_velocity(x, Q, mass, rate, fixed, params, u)
    eps_max = max(eps_max, forces(x, u, acc, cells, l0, mass, rate, fixed, params, moving_cells))
    if steps > 0:
        book_work(t1 - h, h, x, u, acc, cells, l0, mass, rate, params, ctable, cnode, jumps, drive, work)
    return eps_max
