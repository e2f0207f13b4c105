r"""Two-piece rigid dumbbell with a massive tether: an independent reference for Case 1.

Derived from scratch (Lagrange's equations); it shares no code with the finite-element solver.

Model
-----
The main satellite is prescribed on a circular Kepler orbit of radius ``r0`` (rate
``omega = sqrt(mu / r0**3)``) and is not affected by the tether (its mass dominates, so it is also
the CM). Orbital frame: origin at the main satellite, ``Z_o`` toward the Earth's centre, ``X_o``
along the orbital motion, ``Y_o = Z_o x X_o`` (right-handed, i.e. MINUS the orbit normal). The frame
rotates with ``Omega = -omega Y_o``; the main satellite is at ``R0 = -r0 Z_o`` from the Earth's
centre and moves with ``V0 = Omega x R0 = omega r0 X_o``.

Generalised coordinates ``q = (alpha1, beta1, alpha2, beta2)``; unit vector of piece i (from its upper
to its lower end)::

    e_i = (sin a_i cos b_i, -sin b_i, cos a_i cos b_i)

which inverts exactly to the paper's Eq. 25 (``alpha = atan(R_X/R_Z)``,
``beta = atan(-R_Y/(R_Z cos alpha + R_X sin alpha))``). Prescribed: ``l1(t) = l1_0 + speed_signed t``
(unstretched material length main -> climber, i.e. the climber's material coordinate p; "up",
toward the main satellite, is ``speed_signed < 0``), ``l2 = L - l1``.

Positions in the orbital frame (material coordinate s measured from the main satellite)::

    rod 1 material, 0 < s < l1 :  r = s e1
    climber                    :  r = l1 e1
    rod 2 material, l1 < s < L :  r = l1 e1 + (s - l1) e2
    sub satellite              :  r = l1 e1 + l2 e2

Every point is ``r = a1 e1 + a2 e2`` with coefficients a1, a2 that depend on s and t only; at fixed
material s the rod-2 coefficient ``a2 = s - l1`` changes at ``-dl1/dt`` (material slides past the
climber), while the climber's own ``a2 = 0`` does not.

Lagrangian (inertial kinetic energy, exact central gravity)::

    T = 1/2 int |W|^2 dm,  W = dr/dt|_s + V0 + Omega x r        (rotating-frame components)
    V = - int mu / |R0 + r| dm

over the point masses and ``int_0^L mu_l ds`` (Hamilton's principle on the fixed material domain).
Lagrange's equations of T - V, worked out, are (``B = dr/dq``, ``A`` the inertial acceleration of
a material point, ``dg(r) = g(R0 + r) - g(R0)`` the exact tidal acceleration)::

    int B^T (A - g) dm  =  mu_l (dl1/dt)^2 B_c^T (e1 - e2)

    A - g = d2r/dt2|_s + 2 Omega x dr/dt|_s + Omega x (Omega x r) - dg(r)

(``Omega x (Omega x R0) = g(R0)`` cancels because the main satellite is on a Kepler orbit.)
The right-hand side is the mass-flow term: T contains integrals over [0, l1(t)] and [l1(t), L]
whose limits move, and the material velocity jumps at the climber by ``-dl1/dt (e1 - e2)`` (rod-1
material at rest in the piece, rod-2 material sliding along e2 and carried along e1); the
Leibniz-rule boundary terms of d/dt(dT/dqdot) leave ``mu_l l1dot^2 (e1 - e2)`` acting on the climber
(B_c = dr_climber/dq = [l1 J1, 0]). It vanishes for a straight tether; in Case 1 it is
mu_l v^2 |e1 - e2| < 0.1 N and moves alpha by at most 0.06 deg over the transfer, but it is kept
because it is what the Lagrangian (and the ALE finite elements, which use the same kinetic energy)
implies. (A pointwise momentum balance that ignored it would differ by exactly this term.) ``test_lagrange_equations_by_finite_differences`` checks the
whole set, this term included, against finite differences of T - V written directly from the
positions above.

Since ``r`` is linear in ``a1, a2`` and ``d2e/dt2 = J qddot + c(q, qdot)`` (``J = [de/da, de/db]``),
the inertia terms reduce to moments ``S_ij = int a_i a_j dm``, ``Sd_ij = int a_i da_j/dt dm``,
``Sdd_ij = int a_i d2a_j/dt2 dm`` (closed form in l1, l2); gravity is integrated over each rod by
Gauss-Legendre quadrature (8 points by default). Mass matrix ``M = [[S11 J1'J1, S12 J1'J2],
[S12 J2'J1, S22 J2'J2]]``.

Jacobi integral (speed 0, no explicit time dependence): ``h = 1/2 qdot' M qdot + int U(r) dm`` with
``U = phi(r) - omega^2 (x^2 + z^2)/2`` and ``phi = -mu/|R0+r| + mu/r0 - omega^2 R0.r`` (the constants
``-mu/r0`` and ``|V0|^2/2`` and the terms linear in r, which cancel, are removed so that h measures
the libration energy; ``U ~ -3/2 omega^2 z^2`` near the local vertical).

Integrator: classical fixed-step RK4, steps shortened to land on every output time (Case 1,
dt = 1 s vs 0.5 s: alpha changes by < 3e-11 rad). The climber keeps its speed for all t (Case 1 ends
at 5336 s, 13.4 m before 0.1 L / 0.9 L, so no stop is modelled).

Sensitivity on Case 1 (max |alpha| over 0..5336 s, from this model): dropping the tether mass raises
it by ~10 % (up: 7.74 vs 7.01 deg on piece 1), linearising gravity changes it by 1-13 % (up
7.32/3.31 vs 7.01/3.26 deg, down 5.50/3.18 vs 5.43/3.65 deg; up to 0.9 deg at individual times); the small-amplitude libration period at L = 100 km is 1.3 % shorter
than 2 pi/(sqrt(3) omega) because of exact gravity.
"""
from __future__ import annotations

from math import cos, sin

import numpy as np

MU_EARTH = 3.986004418e14


def _unit(a, b):
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    e = np.array([sa * cb, -sb, ca * cb])
    ea = np.array([ca * cb, 0.0, -sa * cb])          # de/dalpha
    eb = np.array([-sa * sb, -cb, -ca * sb])         # de/dbeta
    eaa = np.array([-sa * cb, 0.0, -ca * cb])
    eab = np.array([-ca * sb, 0.0, sa * sb])
    ebb = np.array([-sa * cb, sb, -ca * cb])
    return e, ea, eb, eaa, eab, ebb


def libration_angles(R):
    """Paper's Eq. 25 for line vectors R (..., 3) in the orbital frame -> (alpha, beta)."""
    R = np.asarray(R, dtype=float)
    alpha = np.arctan2(R[..., 0], R[..., 2])          # = atan(R_X/R_Z) for R_Z > 0
    den = R[..., 2] * np.cos(alpha) + R[..., 0] * np.sin(alpha)
    beta = np.arctan(-R[..., 1] / den)
    return alpha, beta


class DumbbellModel:
    """Equations of motion of the two-piece massive-tether dumbbell (see module docstring)."""

    def __init__(self, *, L=1e5, l1_0, speed_signed, m_climber=1000.0, m_sub=1000.0,
                 mu_l=2.88e-3, r0=6.6e6, mu=MU_EARTH, n_gauss=8, flow_term=True):
        self.L, self.l1_0, self.v = float(L), float(l1_0), float(speed_signed)
        self.mc, self.ms, self.mu_l = float(m_climber), float(m_sub), float(mu_l)
        self.r0, self.mu = float(r0), float(mu)
        self.omega = np.sqrt(self.mu / self.r0 ** 3)
        self.flow_term = flow_term
        xi, w = np.polynomial.legendre.leggauss(n_gauss)
        self._xi01 = 0.5 * (1.0 + xi)   # Gauss points on [0, 1]
        self._w01 = 0.5 * w
        n, z, o = n_gauss, np.zeros(n_gauss), np.ones(n_gauss)
        self._p1 = np.concatenate([o, o, [1.0, 1.0]])                  # a1 / l1 (rod 1: times xi)
        self._p2 = np.concatenate([z, self._xi01, [0.0, 1.0]])         # a2 / l2
        self._p3 = np.concatenate([z, o, [1.0, 1.0]])                  # (da1/dt) / l1dot
        self._p4 = np.concatenate([z, -o, [0.0, -1.0]])                # (da2/dt) / l1dot
        self._pm = np.concatenate([self.mu_l * self._w01, self.mu_l * self._w01, [self.mc, self.ms]])

    # ---- prescribed climber path -------------------------------------------------------------
    def path(self, t):
        """(l1, dl1/dt, d2l1/dt2) at time t."""
        return self.l1_0 + self.v * t, self.v, 0.0

    # ---- exact central gravity, relative to the main satellite ---------------------------------
    def tidal_acc(self, r):
        """dg = g(R0 + r) - g(R0) for r (..., 3), computed without cancellation of g itself."""
        r0, mu = self.r0, self.mu
        R0 = np.array([0.0, 0.0, -r0])
        R = R0 + r
        a = np.einsum("...i,...i->...", R, R)
        D = -2.0 * r0 * r[..., 2] + np.einsum("...i,...i->...", r, r)    # |R|^2 - r0^2
        sa = np.sqrt(a)
        # |R|^3 - r0^3 = D (a + sqrt(a) r0 + r0^2) / (sqrt(a) + r0)
        diff3 = D * (a + sa * r0 + r0 * r0) / (sa + r0)
        Rc = a * sa
        inv_diff = -diff3 / (Rc * r0 ** 3)               # 1/|R|^3 - 1/r0^3
        return -mu * (r / Rc[..., None] + R0 * inv_diff[..., None])

    def phi(self, r):
        """-mu/|R0+r| + mu/r0 - omega^2 R0.r (second- and higher-order tidal potential)."""
        r0, mu = self.r0, self.mu
        z = r[..., 2]
        D = -2.0 * r0 * z + np.einsum("...i,...i->...", r, r)     # |R|^2 - r0^2
        Rn = np.sqrt(r0 * r0 + D)
        s = D / (Rn + r0)                                          # |R| - r0
        return mu / r0 * (s / (r0 + s) + z / r0)

    # ---- points carrying mass: r = a1 e1 + a2 e2 ---------------------------------------------
    def mass_points(self, t):
        """Coefficients (a1, a2, da1/dt, da2/dt, m) of every mass point (rod-1 Gauss points, rod-2
        Gauss points, climber, sub), r = a1 e1 + a2 e2, derivatives at fixed material s."""
        l1, l1d, _ = self.path(t)
        l2 = self.L - l1
        n = self._xi01.size
        a1 = self._p1 * l1
        a1[:n] *= self._xi01
        a2 = self._p2 * l2
        da1 = self._p3 * l1d
        da2 = self._p4 * l1d
        m = self._pm.copy()
        m[:n] *= l1
        m[n:2 * n] *= l2
        return a1, a2, da1, da2, m

    def moments(self, t):
        """S_ij = int a_i a_j dm, Sd_ij = int a_i da_j/dt dm, Sdd_ij = int a_i d2a_j/dt2 dm
        (closed form, as nested tuples of floats)."""
        l1, l1d, l1dd = self.path(t)
        l2 = self.L - l1
        mu_l, mc, ms = self.mu_l, self.mc, self.ms
        S00 = mu_l * l1 ** 3 / 3 + mu_l * l2 * l1 ** 2 + (mc + ms) * l1 ** 2
        S01 = mu_l * l1 * l2 ** 2 / 2 + ms * l1 * l2
        S11 = mu_l * l2 ** 3 / 3 + ms * l2 ** 2
        # a_1 moves at l1dot on rod 2, the climber and the sub; a_2 at -l1dot on rod 2 and the sub
        K10 = mu_l * l2 * l1 + (mc + ms) * l1          # int a_1 dm over the points whose a_1 moves
        K11 = mu_l * l2 ** 2 / 2 + ms * l2             # int a_2 dm over the same points
        K20 = mu_l * l2 * l1 + ms * l1                 # int a_1 dm over the points whose a_2 moves
        K21 = mu_l * l2 ** 2 / 2 + ms * l2
        S = ((S00, S01), (S01, S11))
        Sd = ((K10 * l1d, -K20 * l1d), (K11 * l1d, -K21 * l1d))
        Sdd = ((K10 * l1dd, -K20 * l1dd), (K11 * l1dd, -K21 * l1dd))
        return S, Sd, Sdd

    # ---- equations of motion -----------------------------------------------------------------
    def accel(self, t, q, qd, return_mass=False):
        """Generalised accelerations qddot (and the mass matrix M if return_mass)."""
        om = self.omega
        l1, l1d, _ = self.path(t)
        S, Sd, Sdd = self.moments(t)
        E, D, C, Jm = [], [], [], []
        for a, b, ad, bd in ((q[0], q[1], qd[0], qd[1]), (q[2], q[3], qd[2], qd[3])):
            ca, sa, cb, sb = cos(a), sin(a), cos(b), sin(b)
            e = (sa * cb, -sb, ca * cb)
            ea = (ca * cb, 0.0, -sa * cb)
            eb = (-sa * sb, -cb, -ca * sb)
            E.append(e)
            Jm.append((ea, eb))
            D.append(tuple(ea[k] * ad + eb[k] * bd for k in range(3)))
            # c = e_aa ad^2 + 2 e_ab ad bd + e_bb bd^2, with e_aa = (-sa cb, 0, -ca cb),
            # e_ab = (-ca sb, 0, sa sb), e_bb = (-sa cb, sb, -ca cb)
            A2, AB, B2 = ad * ad, 2.0 * ad * bd, bd * bd
            C.append((-sa * cb * (A2 + B2) - ca * sb * AB, sb * B2, -ca * cb * (A2 + B2) + sa * sb * AB))
        e1, e2 = np.array(E[0]), np.array(E[1])
        # gravity by quadrature
        a1, a2, _, _, m = self.mass_points(t)
        r = a1[:, None] * e1 + a2[:, None] * e2
        dg = self.tidal_acc(r)
        G = ((m * a1) @ dg, (m * a2) @ dg)
        rhs = np.empty(4)
        for i in (0, 1):
            F = []
            Vm = [Sd[i][0] * E[0][k] + S[i][0] * D[0][k] + Sd[i][1] * E[1][k] + S[i][1] * D[1][k]
                  for k in range(3)]
            for k in range(3):
                A = (Sdd[i][0] * E[0][k] + 2 * Sd[i][0] * D[0][k] + S[i][0] * C[0][k]
                     + Sdd[i][1] * E[1][k] + 2 * Sd[i][1] * D[1][k] + S[i][1] * C[1][k])
                Rm = S[i][0] * E[0][k] + S[i][1] * E[1][k]
                if k == 0:      # 2 Omega x Vm = 2 om (-Vm_z, 0, Vm_x); Omega x (Omega x Rm) = -om^2 (Rm_x, 0, Rm_z)
                    A += -2 * om * Vm[2] - om * om * Rm
                elif k == 2:
                    A += 2 * om * Vm[0] - om * om * Rm
                F.append(A - G[i][k])
            for j in (0, 1):
                Jc = Jm[i][j]
                rhs[2 * i + j] = -(Jc[0] * F[0] + Jc[1] * F[1] + Jc[2] * F[2])
        if self.flow_term:
            f = self.mu_l * l1d * l1d * l1
            for j in (0, 1):
                Jc = Jm[0][j]
                rhs[j] += f * sum(Jc[k] * (E[0][k] - E[1][k]) for k in range(3))
        M = np.empty((4, 4))
        for i in (0, 1):
            for k in (0, 1):
                for j in (0, 1):
                    for l in (0, 1):
                        u, w = Jm[i][j], Jm[k][l]
                        M[2 * i + j, 2 * k + l] = S[i][k] * (u[0] * w[0] + u[1] * w[1] + u[2] * w[2])
        qdd = np.linalg.solve(M, rhs)
        return (qdd, M) if return_mass else qdd

    def rhs(self, t, y):
        return np.concatenate([y[4:], self.accel(t, y[:4], y[4:])])

    # ---- diagnostics -------------------------------------------------------------------------
    def positions(self, t, q):
        """Climber and sub positions relative to the main satellite, orbital frame."""
        l1 = self.path(t)[0]
        e1 = _unit(q[0], q[1])[0]
        e2 = _unit(q[2], q[3])[0]
        rc = l1 * e1
        return rc, rc + (self.L - l1) * e2

    def jacobi(self, t, y):
        """Jacobi integral h = 1/2 qdot' M qdot + int U dm (conserved when speed_signed = 0)."""
        q, qd = y[:4], y[4:]
        _, M = self.accel(t, q, qd, return_mass=True)
        e1 = _unit(q[0], q[1])[0]
        e2 = _unit(q[2], q[3])[0]
        a1, a2, _, _, m = self.mass_points(t)
        r = a1[:, None] * e1 + a2[:, None] * e2
        U = self.phi(r) - 0.5 * self.omega ** 2 * (r[:, 0] ** 2 + r[:, 2] ** 2)
        return 0.5 * qd @ M @ qd + m @ U

    def lagrangian(self, t, q, qd):
        """T - V written directly from the material positions (for the finite-difference check).

        Constants (-mu m/r0) are subtracted from V to limit round-off; T is the full inertial value.
        """
        l1, l1d, _ = self.path(t)
        l2 = self.L - l1
        e1, e1a, e1b = _unit(q[0], q[1])[:3]
        e2, e2a, e2b = _unit(q[2], q[3])[:3]
        de1 = e1a * qd[0] + e1b * qd[1]
        de2 = e2a * qd[2] + e2b * qd[3]
        x, w = self._xi01, self._w01
        u1, u2 = l1 * x, l2 * x
        r = np.concatenate([u1[:, None] * e1, l1 * e1 + u2[:, None] * e2, [l1 * e1, l1 * e1 + l2 * e2]])
        rd = np.concatenate([u1[:, None] * de1,
                             l1d * (e1 - e2) + l1 * de1 + u2[:, None] * de2,
                             [l1d * e1 + l1 * de1, l1d * (e1 - e2) + l1 * de1 + l2 * de2]])
        m = np.concatenate([self.mu_l * l1 * w, self.mu_l * l2 * w, [self.mc, self.ms]])
        Om = np.array([0.0, -self.omega, 0.0])
        R0 = np.array([0.0, 0.0, -self.r0])
        W = rd + np.cross(Om, R0 + r)
        T = 0.5 * m @ np.einsum("ij,ij->i", W, W)
        V = -self.mu * m @ (1.0 / np.linalg.norm(R0 + r, axis=1) - 1.0 / self.r0)
        return T - V

    # ---- integration -------------------------------------------------------------------------
    def integrate(self, y0, t_out, dt=1.0):
        """RK4 from t = 0 (state y0) through the sorted output times t_out; returns (nt, 8)."""
        t_out = np.asarray(t_out, dtype=float)
        if np.any(np.diff(t_out) < 0) or t_out[0] < 0:
            raise ValueError("t_out must be sorted and >= 0")
        y = np.array(y0, dtype=float)
        t = 0.0
        out = np.empty((t_out.size, y.size))
        f = self.rhs
        for k, te in enumerate(t_out):
            nstep = int(np.ceil((te - t) / dt - 1e-9))
            if nstep > 0:
                h = (te - t) / nstep
                for j in range(nstep):
                    tj = t + j * h
                    k1 = f(tj, y)
                    k2 = f(tj + h / 2, y + h / 2 * k1)
                    k3 = f(tj + h / 2, y + h / 2 * k2)
                    k4 = f(tj + h, y + h * k3)
                    y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                t = te
            out[k] = y
        return out


def simulate_dumbbell(t_out, *, L=1e5, l1_0, speed_signed, m_climber=1000.0, m_sub=1000.0,
                      mu_l=2.88e-3, r0=6.6e6, mu=MU_EARTH, dt=1.0, tilt=(0, 0, 0, 0),
                      n_gauss=8, flow_term=True) -> dict:
    """Integrate the dumbbell from rest in the rotating frame and sample it at t_out.

    Parameters
    ----------
    t_out : sorted output times, s (t = 0 is the start; include 0 to get the initial state).
    l1_0 : initial material length main -> climber, m.
    speed_signed : d l1/dt = dp/dt of the climber, m/s (negative = up, toward the main satellite).
    tilt : initial angles (alpha1, alpha2, beta1, beta2) in rad (initial rates are zero in the
        rotating orbital frame).
    dt : RK4 step, s (shortened to land on every output time).

    Returns
    -------
    dict with "time" (nt,), "alpha" (nt, 2), "beta" (nt, 2) in rad (Eq. 25, lines main -> climber
    and climber -> sub), "climber_orbital" (nt, 3) and "sub_orbital" (nt, 3) in m relative to the
    main satellite (= CM here), "l1" (nt,), "state" (nt, 8) = (alpha1, beta1, alpha2, beta2, rates),
    "jacobi" (nt,) in J, and "model" (the DumbbellModel).
    """
    model = DumbbellModel(L=L, l1_0=l1_0, speed_signed=speed_signed, m_climber=m_climber,
                          m_sub=m_sub, mu_l=mu_l, r0=r0, mu=mu, n_gauss=n_gauss, flow_term=flow_term)
    t_out = np.atleast_1d(np.asarray(t_out, dtype=float))
    l1_end = model.path(t_out.max())[0]
    if not (0.0 < l1_0 < L and 0.0 < l1_end < L):
        raise ValueError(f"climber leaves the tether: l1(0) = {l1_0}, l1({t_out.max()}) = {l1_end}")
    a1, a2, b1, b2 = tilt
    y0 = np.array([a1, b1, a2, b2, 0.0, 0.0, 0.0, 0.0], dtype=float)
    Y = model.integrate(y0, t_out, dt=dt)
    rc = np.empty((t_out.size, 3))
    rs = np.empty((t_out.size, 3))
    for k, (t, y) in enumerate(zip(t_out, Y)):
        rc[k], rs[k] = model.positions(t, y[:4])
    al1, be1 = libration_angles(rc)
    al2, be2 = libration_angles(rs - rc)
    jac = np.array([model.jacobi(t, y) for t, y in zip(t_out, Y)])
    return {"time": t_out, "alpha": np.stack([al1, al2], axis=1), "beta": np.stack([be1, be2], axis=1),
            "climber_orbital": rc, "sub_orbital": rs, "l1": model.path(t_out)[0], "state": Y,
            "jacobi": jac, "model": model}
