"""The contact law of one contact (pure numba scalar functions, inlined into the kernels).

Linear spring-dashpot with a Coulomb slider (Cundall & Strack 1979):

* normal: ``F_n = k_n δ + c_n δ̇`` with ``c_n = 2β√(m_eff k_n)``, clamped at zero (no tension). The
  contact therefore *ends when the force returns to zero*, before the overlap vanishes; the
  restitution is ``cases.derived.restitution_clamped`` (β = 0.3 → 0.450), not ``exp(−πβ/√(1−β²))``.
* tangential: incremental spring ``ξ`` (the contact's history), rotated into the current tangent
  plane every step (projection, magnitude kept), incremented by ``v_t dt``; trial force
  ``F_t = −k_s ξ − c_t v_t`` with ``c_t = 2β√(m_eff k_s)``; if ``|F_t| > μ F_n`` the force is scaled
  to the cap and the stored spring rescaled to carry the cap alone: ``ξ = −F_t / k_s``. When the
  (clamped) normal force is zero the history is reset.
* parameters per pair of grain materials (:class:`dem.records.Law`): k = k_c + k_m·m_eff covers
  the stiffness form (k_m = 0) and the visco-elastic one (k_c = 0).
* Hertz–Mindlin (``Law.law`` = 1, :func:`hertz_stiffness`): k_n, k_s scaled by √(R* δ) every step
  (F_n = (4/3) E* √R* δ^{3/2}, k_t = 8 G* √(R* δ)) and Tsuji-type dashpots (c = g √(m_eff S)).
* rolling resistance (torque only, :func:`rolling_torque`): 0 none, 1 constant torque (type A of
  Ai et al. 2011), 2 elastic–plastic spring-dashpot (type C), on the rolling part of ω_i − ω_j.

Geometry is in :mod:`dem.geometry`, the loops in :mod:`dem.pairs` and :mod:`dem.accumulate`.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def contact_law(delta, n, v, h, meff, kn, ks, gn, gt, mu, dt):
    """One contact: force on particle i and the updated tangential spring.

    ``delta`` the overlap (m), ``n`` = (nx, ny, nz) the unit normal from i towards the other body,
    ``v`` (m/s) the velocity of i's contact point relative to the other body's, ``h`` the stored
    tangential spring (displacement, m), ``meff`` kg, stiffnesses ``kn``, ``ks`` N/m; dashpots
    c_n = gn √(m_eff k_n), c_t = gt √(m_eff k_s) (gn = gt = 2β in the stiffness form); ``mu`` the
    Coulomb coefficient, ``dt`` the spring increment's time (s; 0: a force evaluation without a
    step). Returns ``(fx, fy, fz, hx, hy, hz, fn)``: force on i (N), the new spring, F_n (N).
    """
    nx, ny, nz = n
    vx, vy, vz = v
    hx, hy, hz = h
    vn = vx * nx + vy * ny + vz * nz          # > 0: approaching
    cn = gn * math.sqrt(meff * kn)
    fn = kn * delta + cn * vn
    if fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    # rotate the stored spring into the current tangent plane, keep its length
    h2 = hx * hx + hy * hy + hz * hz
    if h2 > 0.0:
        hn = hx * nx + hy * ny + hz * nz
        hx -= hn * nx
        hy -= hn * ny
        hz -= hn * nz
        p2 = hx * hx + hy * hy + hz * hz
        if p2 > 0.0:
            s = math.sqrt(h2 / p2)
            hx *= s
            hy *= s
            hz *= s
    hx += vtx * dt
    hy += vty * dt
    hz += vtz * dt
    ct = gt * math.sqrt(meff * ks)
    ftx = -ks * hx - ct * vtx
    fty = -ks * hy - ct * vty
    ftz = -ks * hz - ct * vtz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    cap = mu * fn
    if ft2 > cap * cap:
        s = cap / math.sqrt(ft2)
        ftx *= s
        fty *= s
        ftz *= s
        if ks > 0.0:
            hx = -ftx / ks
            hy = -fty / ks
            hz = -ftz / ks
    return ftx - fn * nx, fty - fn * ny, ftz - fn * nz, hx, hy, hz, fn


@njit(cache=True, inline="always")
def hertz_stiffness(kn_c, ks_c, rstar, delta):
    """Hertz–Mindlin secant normal and tangent tangential stiffness of one contact, N/m.

    ``kn_c`` = (4/3) E* (Pa), ``ks_c`` = 8 G* (Pa), ``rstar`` the effective radius R* (m), ``delta``
    the overlap (m). Returns ``(k_n, k_t)`` with k_n δ = (4/3) E* √R* δ^{3/2} (Hertz's normal force,
    N) and k_t = 8 G* √(R* δ) (Mindlin's no-slip tangential stiffness). The normal tangent
    stiffness dF_n/dδ = 2 E* √(R* δ) = 1.5 k_n; the dashpot factors of
    :func:`cases.derived.contact_parameters` carry that √1.5.
    """
    sq = math.sqrt(rstar * delta)
    return kn_c * sq, ks_c * sq


@njit(cache=True, inline="always")
def rolling_torque(rmodel, n, w, m, fn, mu_r, rstar, kr, cr, ia, dt, dt_step):
    """Rolling-resistance torque on body i of one contact (N·m) and its updated spring (N·m).

    ``n`` = (nx, ny, nz) the unit contact normal, ``w`` = ω_i − ω_j (rad/s; ω_i − ω_body against a body), of which
    only the rolling part ω_r = w − (w·n) n is resisted (the twist about n is free). ``m`` the
    stored rolling spring torque M_k (N·m, type C), ``fn`` the normal force (N), ``mu_r`` μ_r (1),
    ``rstar`` R* (m); limit M_max = μ_r R* F_n.

    * ``rmodel`` 1 (type A, constant torque): M = −min(M_max, I_A |ω_r| / dt_step) ω_r/|ω_r|,
      ``ia`` = I_A = (1/I_i + 1/I_j)⁻¹ (kg·m²; I about the centres, = I_i against a body). The cap
      regularises ω_r → 0: this torque alone changes ω_r by −dt M/I_A per step (+M on i, −M on j),
      so below the cap it is the dashpot I_A/dt that brings ω_r to zero in one step (velocity
      Verlet, dashpots at the half-step velocity: ω_h' = ω_h (1 − c dt/I_A) = 0) instead of
      reversing it — no chatter. ``dt_step`` the integration step (s).
    * ``rmodel`` 2 (type C, elastic–plastic spring-dashpot): the stored M_k is rotated into the
      current tangent plane (projected, magnitude kept), M_k ← M_k − k_r ω_r dt (``kr`` = k_r,
      N·m/rad; ``dt`` the history increment, 0 for a force evaluation without a step); if
      |M_k| > M_max it is rescaled to M_max and the dashpot is off (Ai et al.'s f = 0), else the
      dashpot −C_r ω_r is added (``cr`` = C_r, N·m·s/rad).

    No normal force (``fn`` ≤ 0): no torque, the spring is reset. Returns ``(Mx, My, Mz, mx, my, mz)``.
    """
    nx, ny, nz = n
    wx, wy, wz = w
    mx, my, mz = m
    if fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    wn = wx * nx + wy * ny + wz * nz
    wrx = wx - wn * nx
    wry = wy - wn * ny
    wrz = wz - wn * nz
    mmax = mu_r * rstar * fn
    if rmodel == 1:
        w2 = wrx * wrx + wry * wry + wrz * wrz
        if w2 == 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        w = math.sqrt(w2)
        m = mmax
        if dt_step > 0.0 and ia * w < m * dt_step:
            m = ia * w / dt_step
        s = -m / w
        return s * wrx, s * wry, s * wrz, 0.0, 0.0, 0.0
    m2 = mx * mx + my * my + mz * mz
    if m2 > 0.0:
        mn = mx * nx + my * ny + mz * nz
        mx -= mn * nx
        my -= mn * ny
        mz -= mn * nz
        p2 = mx * mx + my * my + mz * mz
        if p2 > 0.0:
            s = math.sqrt(m2 / p2)
            mx *= s
            my *= s
            mz *= s
    mx -= kr * wrx * dt
    my -= kr * wry * dt
    mz -= kr * wrz * dt
    m2 = mx * mx + my * my + mz * mz
    if m2 > mmax * mmax:
        s = mmax / math.sqrt(m2)
        mx *= s
        my *= s
        mz *= s
        return mx, my, mz, mx, my, mz
    return mx - cr * wrx, my - cr * wry, mz - cr * wrz, mx, my, mz


@njit(cache=True, inline="always")
def rolling_inertia(mi, ri, mj, rj):
    """(I_A, I_r) of a pair, kg·m²: I_A = (1/I_i + 1/I_j)⁻¹ with I = 2/5 m r² (type A's cap) and
    I_r = (1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²))⁻¹, the pair's inertia about the contact point
    (type C's dashpot, Ai et al. 2011). Against a body (infinite inertia): I_A = I_i and
    I_r = I_i + m_i r_i² = 7/5 m_i r_i² (:func:`wall_rolling_inertia`)."""
    ii = 0.4 * mi * ri * ri
    ij = 0.4 * mj * rj * rj
    return ii * ij / (ii + ij), 1.0 / (1.0 / (ii + mi * ri * ri) + 1.0 / (ij + mj * rj * rj))


@njit(cache=True, inline="always")
def wall_rolling_inertia(mi, ri):
    """(I_A, I_r) against a body of infinite inertia, kg·m²: I_A = I_i = 2/5 m r², I_r = I_i + m_i r_i²
    = 7/5 m_i r_i² (the body does not turn back)."""
    ii = 0.4 * mi * ri * ri
    return ii, ii + mi * ri * ri


@njit(cache=True, inline="always")
def pair_constants(kn_c, kn_m, ks_c, ks_m, gn, gt, mu, a, b, meff):
    """(k_n, k_s, g_n, g_t, μ) of a contact between grain materials ``a`` and ``b`` (indices into the
    (M, M) tables of :class:`dem.records.Law`, passed as arrays: this runs inside parallel loops)
    with effective mass ``meff`` (kg), before any Hertz scaling: k = k_c + k_m·m_eff (N/m). Against a
    body: ``a = b`` the grain's material, m_eff = m (the body's own friction replaces μ)."""
    return (kn_c[a, b] + kn_m[a, b] * meff, ks_c[a, b] + ks_m[a, b] * meff, gn[a, b], gt[a, b], mu[a, b])
