"""NumPy single-point twin of the Mohr-Coulomb return mapping (slow, obvious, for tests).

Sign convention: tension positive (continuum mechanics), so a granular pile at rest has
negative normal stresses. Principal stresses are sorted s1 >= s2 >= s3.

Yield function (Mohr-Coulomb, main plane):
    f = (s1 - s3) + (s1 + s3) sin(phi) - 2 c cos(phi)
Plastic potential (non-associated, dilatancy psi):
    g = (s1 - s3) + (s1 + s3) sin(psi)
Elastic-perfectly plastic, isotropic linear elasticity (K, G). Because elasticity is
isotropic the return keeps the trial principal directions, so the update is done on the
three principal values with the 3x3 principal elasticity matrix
    D = (K - 2G/3) 1 1^T + 2G I,
and the stress tensor is rebuilt from the trial eigenvectors.

Returns (one closed-form step each, no iteration needed for perfect plasticity):
  - plane  : s = s_tr - dgam D m,            dgam = f / (n . D m)
  - edge   : two active planes a, b (the main plane and its neighbour across the
             s1 = s2 "right" edge or the s2 = s3 "left" edge), 2x2 solve for dgam_a, dgam_b
  - apex   : s = p_apex (1, 1, 1), p_apex = c cot(phi)  (for c = 0 the tension cut-off:
             a trial state that cannot be returned onto a face or an edge with
             non-negative multipliers maps to zero stress)
The plane return is accepted if the ordering s1 >= s2 >= s3 survives; otherwise the edge
on the violated side is tried and accepted if both multipliers are >= 0 and s1 >= s3;
otherwise the apex.
"""
from __future__ import annotations

import numpy as np

# return kinds: the one enumeration (mpm.constitutive.KINDS) shared with the Taichi law
from granbench.mpm.constitutive import APEX, EDGE_LEFT, EDGE_RIGHT, ELASTIC, PLANE


def elastic_moduli(E: float, nu: float) -> tuple[float, float]:
    """(K, G) from Young's modulus and Poisson ratio."""
    try:
        from granbench.cases.derived import bulk_modulus, shear_modulus
        return float(bulk_modulus(E, nu)), float(shear_modulus(E, nu))
    except Exception:  # cases.derived not present yet
        return E / (3.0 * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))


def yield_principal(s: np.ndarray, sin_phi: float, cohesion: float, cos_phi: float) -> float:
    """Main-plane Mohr-Coulomb yield value for sorted principal stresses s1>=s2>=s3."""
    return (s[0] - s[2]) + (s[0] + s[2]) * sin_phi - 2.0 * cohesion * cos_phi


def yield_tensor(sig: np.ndarray, phi: float, cohesion: float) -> float:
    s = np.sort(np.linalg.eigvalsh(sig))[::-1]
    return yield_principal(s, np.sin(phi), cohesion, np.cos(phi))


def return_principal(s_tr, K, G, sin_phi, sin_psi, cohesion, cos_phi):
    """Return map sorted principal trial stresses. Returns (s_new (3,), kind, dgam (2,))."""
    s_tr = np.asarray(s_tr, dtype=np.float64)
    lam = K - 2.0 * G / 3.0
    D = lam * np.ones((3, 3)) + 2.0 * G * np.eye(3)
    k = 2.0 * cohesion * cos_phi
    n_a = np.array([1.0 + sin_phi, 0.0, -(1.0 - sin_phi)])
    m_a = np.array([1.0 + sin_psi, 0.0, -(1.0 - sin_psi)])
    f = n_a @ s_tr - k
    scale = max(abs(s_tr).max(), abs(k), 1e-300)
    if f <= 1e-14 * scale:
        return s_tr.copy(), ELASTIC, np.zeros(2)
    Dm_a = D @ m_a
    dg = f / (n_a @ Dm_a)
    s = s_tr - dg * Dm_a
    tol = 1e-12 * scale
    if s[0] >= s[1] - tol and s[1] >= s[2] - tol:
        return s, PLANE, np.array([dg, 0.0])
    if s[0] < s[1] - tol:  # right edge s1 = s2
        n_b = np.array([0.0, 1.0 + sin_phi, -(1.0 - sin_phi)])
        m_b = np.array([0.0, 1.0 + sin_psi, -(1.0 - sin_psi)])
        kind = EDGE_RIGHT
    else:  # left edge s2 = s3
        n_b = np.array([1.0 + sin_phi, -(1.0 - sin_phi), 0.0])
        m_b = np.array([1.0 + sin_psi, -(1.0 - sin_psi), 0.0])
        kind = EDGE_LEFT
    Dm_b = D @ m_b
    A = np.array([[n_a @ Dm_a, n_a @ Dm_b], [n_b @ Dm_a, n_b @ Dm_b]])
    rhs = np.array([f, n_b @ s_tr - k])
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    ga = (rhs[0] * A[1, 1] - A[0, 1] * rhs[1]) / det
    gb = (A[0, 0] * rhs[1] - A[1, 0] * rhs[0]) / det
    s = s_tr - ga * Dm_a - gb * Dm_b
    if ga >= 0.0 and gb >= 0.0 and s[0] >= s[2] - tol:
        return s, kind, np.array([ga, gb])
    p_apex = cohesion * cos_phi / sin_phi if sin_phi > 0 else 0.0
    return np.full(3, p_apex), APEX, np.zeros(2)


def return_mapping(sig_tr, E, nu, phi, psi, cohesion):
    """Full-tensor return mapping of a symmetric 3x3 trial stress. Returns (sig_new, kind)."""
    K, G = elastic_moduli(E, nu)
    w, V = np.linalg.eigh(np.asarray(sig_tr, dtype=np.float64))
    order = np.argsort(w)[::-1]
    w, V = w[order], V[:, order]
    s, kind, _ = return_principal(w, K, G, np.sin(phi), np.sin(psi), cohesion, np.cos(phi))
    if kind == ELASTIC:
        return np.array(sig_tr, dtype=np.float64), kind
    return (V * s) @ V.T, kind


def stress_update(sig, deps, E, nu, phi, psi, cohesion, dW=None, plastic=True):
    """Single-point objective stress update: Hughes-Winget rotation by the spin increment
    dW (3x3 skew, = W dt), elastic predictor with the strain increment deps (3x3 sym),
    Mohr-Coulomb corrector. The slow twin of mpm.constitutive.stress_update_3d."""
    sig = np.asarray(sig, dtype=np.float64)
    if dW is not None:
        I = np.eye(3)
        R = np.linalg.solve(I - 0.5 * dW, I + 0.5 * dW)
        sig = R @ sig @ R.T
    K, G = elastic_moduli(E, nu)
    lam = K - 2.0 * G / 3.0
    tr = np.trace(deps)
    sig_tr = sig + lam * tr * np.eye(3) + 2.0 * G * deps
    if not plastic:
        return sig_tr, ELASTIC
    return return_mapping(sig_tr, E, nu, phi, psi, cohesion)


def mu_i_friction(I, mu_s: float, mu_2: float, I0: float):
    """μ(I) = μs + (μ2 − μs) / (I0 / I + 1) (Jop, Forterre & Pouliquen 2006); μ(0) = μs."""
    I = np.asarray(I, float)
    return mu_s + (mu_2 - mu_s) * I / (I0 + I)


def mu_i_return(sig_tr, G: float, dt: float, mu_s: float, mu_2: float, I0: float, d: float, rho_s: float):
    """Slow twin of ``mpm.constitutive.mu_i_return3``: the μ(I) return of one 3x3 trial stress
    (tension positive, Pa). Returns (stress, kind, plastic shear rate γ̇p in 1/s).

    p = −tr σ / 3; τ̄ = √(s:s / 2) of the deviator s. p ≤ 0: zero stress (APEX); τ̄ ≤ μs p:
    elastic; otherwise the residual r(γ̇) = τ̄ − G dt γ̇ − p μ(γ̇ d √(ρs / p)) — strictly
    decreasing, r(0) > 0, r(τ̄ / (G dt)) < 0 — is bisected to a relative bracket of 1e-15
    (no closed form: an independent check of the Taichi quadratic), and the deviator is
    scaled by the new τ̄ / τ̄_tr at unchanged p."""
    from granbench.mpm.constitutive import MU_I_FLOW
    sig_tr = np.asarray(sig_tr, float)
    p = -np.trace(sig_tr) / 3.0
    if p <= 0.0:
        return np.zeros((3, 3)), APEX, 0.0
    s = sig_tr + p * np.eye(3)
    tau = float(np.sqrt(0.5 * np.sum(s * s)))
    if tau <= mu_s * p:
        return sig_tr.copy(), ELASTIC, 0.0
    a = d * np.sqrt(rho_s / p)

    def r(g):
        return tau - G * dt * g - p * float(mu_i_friction(a * g, mu_s, mu_2, I0))

    lo, hi = 0.0, tau / (G * dt)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if r(mid) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    g = 0.5 * (lo + hi)
    tau_n = tau - G * dt * g
    return (tau_n / tau) * s - p * np.eye(3), MU_I_FLOW, g
