"""Verification 1: Mohr-Coulomb return mapping (Taichi ti.func vs the NumPy twin).

Thousands of random trial stresses (random principal values and directions, plus the
special families that reach every branch: near-edge trials and hydrostatic tension).
Tolerances: the return is closed-form (no iteration) in f64, so the returned stress sits
on the yield surface to round-off, ~1e-15 |sigma|; we require |f| <= 1e-8 p (the issue's
bound) with p the mean pressure, and agreement Taichi vs NumPy to 1e-9 |sigma| (the two
use different eigen solvers — LAPACK vs Jacobi — whose eigenvectors agree to ~1e-13).
"""
import math

import numpy as np
import pytest

from granbench.mpm import runtime
from granbench.mpm import constitutive_ref as ref


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def _rot(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def _trials(rng, n, scale=1e4):
    """Random symmetric trial stresses: mostly compressive, some tensile, near-edge and
    hydrostatic-tension families."""
    out = []
    for i in range(n):
        kind = i % 5
        if kind == 0:      # generic, mostly compressive
            w = -scale * rng.uniform(0.0, 1.0, 3) + 0.2 * scale * rng.normal(size=3)
        elif kind == 1:    # two equal largest (triaxial-compression-like) -> right edge
            a, b = -scale * rng.uniform(0, 0.3), -scale * rng.uniform(0.5, 1.0)
            w = np.array([a, a * (1 + 1e-9 * rng.normal()), b])
        elif kind == 2:    # two equal smallest (extension-like) -> left edge
            a, b = -scale * rng.uniform(0, 0.3), -scale * rng.uniform(0.5, 1.0)
            w = np.array([a, b, b * (1 + 1e-9 * rng.normal())])
        elif kind == 3:    # tension: apex / tension cut-off
            w = scale * rng.uniform(0.0, 1.0, 3)
        else:              # mild deviator: elastic
            p = -scale * rng.uniform(0.5, 1.0)
            w = p + 0.05 * scale * rng.normal(size=3)
        Q = _rot(rng)
        out.append((Q * w) @ Q.T)
    return np.array(out)


PARAMS = [  # (phi deg, psi deg, c Pa)
    (30.0, 0.0, 0.0),
    (53.0, 0.0, 0.0),
    (30.0, 30.0, 0.0),     # associated
    (40.0, 10.0, 2.0e3),   # cohesive, non-associated
]
E, NU = 1.0e6, 0.3


def _numpy_all(sig, phi, psi, c):
    out = np.empty_like(sig)
    kinds = np.empty(len(sig), int)
    for i, s in enumerate(sig):
        out[i], kinds[i] = ref.return_mapping(s, E, NU, phi, psi, c)
    return out, kinds


@pytest.mark.parametrize("phi_deg,psi_deg,c", PARAMS)
def test_return_mapping_numpy_and_taichi(phi_deg, psi_deg, c):
    from granbench.mpm.constitutive import drive_3d
    rng = np.random.default_rng(int(phi_deg * 10 + psi_deg + c))
    phi, psi = math.radians(phi_deg), math.radians(psi_deg)
    sig = _trials(rng, 2000)
    out, kinds = _numpy_all(sig, phi, psi, c)
    K, G = ref.elastic_moduli(E, NU)
    lam = K - 2 * G / 3
    D = lam * np.ones((3, 3)) + 2 * G * np.eye(3)
    sphi, spsi = math.sin(phi), math.sin(psi)
    m_a = np.array([1 + spsi, 0.0, -(1 - spsi)])

    f_tr = np.array([ref.yield_tensor(s, phi, c) for s in sig])
    f_new = np.array([ref.yield_tensor(s, phi, c) for s in out])
    p_new = -np.trace(out, axis1=1, axis2=2) / 3
    p_tr = -np.trace(sig, axis1=1, axis2=2) / 3
    mag = np.abs(sig).max(axis=(1, 2))
    elastic = kinds == ref.ELASTIC
    # every branch is exercised
    for k in (ref.ELASTIC, ref.PLANE, ref.EDGE_RIGHT, ref.EDGE_LEFT, ref.APEX):
        assert np.sum(kinds == k) >= 20, f"branch {k} reached only {np.sum(kinds == k)} times"
    # elastic trials unchanged, and they really were inside
    assert np.all(f_tr[elastic] <= 1e-14 * mag[elastic])
    assert np.array_equal(out[elastic], sig[elastic])
    # plastic results on the surface: |f| <= 1e-8 p (p of the trial at the apex, where p_new = c cot phi)
    pl = ~elastic
    tol = 1e-8 * np.maximum(np.abs(p_new[pl]), np.abs(p_tr[pl]))
    assert np.all(np.abs(f_new[pl]) <= tol), np.abs(f_new[pl]).max()
    # and never outside anywhere
    assert np.all(f_new <= 1e-8 * np.maximum(np.abs(p_new), np.abs(p_tr)))
    # apex: hydrostatic at c cot(phi)
    apex = kinds == ref.APEX
    p_apex = c / math.tan(phi)
    assert np.allclose(out[apex], p_apex * np.eye(3), atol=1e-9 * mag[apex].max())
    # flow direction: plane returns move along D m (psi), coaxially with the trial
    for i in np.flatnonzero(kinds == ref.PLANE)[:300]:
        w, V = np.linalg.eigh(sig[i])
        o = np.argsort(w)[::-1]
        V = V[:, o]
        d = V.T @ (sig[i] - out[i]) @ V          # correction in the trial principal frame
        assert np.abs(d - np.diag(np.diag(d))).max() <= 1e-9 * mag[i]   # coaxial
        dd = np.diag(d)
        Dm = D @ m_a
        g = dd @ Dm / (Dm @ Dm)
        assert g > 0
        assert np.abs(dd - g * Dm).max() <= 1e-9 * np.abs(dd).max()
    if psi_deg == 0.0:
        # psi = 0: no plastic volume change -> p unchanged by face and edge returns
        fe = (kinds != ref.ELASTIC) & (kinds != ref.APEX)
        assert np.abs(p_new[fe] - p_tr[fe]).max() <= 1e-9 * mag[fe].max()

    # Taichi ti.func agrees with the twin to round-off
    # (drive_3d with one zero velocity gradient = the bare return mapping of sig)
    ti_out = sig.copy()
    ti_kind = np.zeros(len(sig), np.int32)
    drive_3d(ti_out, np.zeros((1, 3, 3)), ti_kind, 1.0, K, G, sphi, spsi, 2 * c * math.cos(phi), p_apex, 1)
    assert np.array_equal(ti_kind, kinds)
    assert np.abs(ti_out - out).max() <= 1e-9 * mag.max()


def test_plane_strain_return_matches_3d():
    """The 2-D (x-z plane + s_yy) return equals the 3-D one on plane-strain states."""
    from granbench.mpm.constitutive import batch_return_mapping_ps
    rng = np.random.default_rng(7)
    phi, psi, c = math.radians(35.0), math.radians(5.0), 500.0
    n = 3000
    s2 = np.zeros((n, 2, 2))
    a = -1e4 * rng.uniform(0, 1, (n, 2)) + 2e3 * rng.normal(size=(n, 2))
    b = 3e3 * rng.normal(size=n)
    s2[:, 0, 0], s2[:, 1, 1], s2[:, 0, 1], s2[:, 1, 0] = a[:, 0], a[:, 1], b, b
    syy = -1e4 * rng.uniform(0, 1, n) + 2e3 * rng.normal(size=n)
    t = slice(0, n // 10)   # a tenth in tension: apex / tension cut-off
    s2[t, 0, 0] = 1e4 * rng.uniform(0, 1, n // 10)
    s2[t, 1, 1] = 1e4 * rng.uniform(0, 1, n // 10)
    syy[t] = 1e4 * rng.uniform(0, 1, n // 10)
    b = s2[:, 0, 1]
    o2, oy = np.zeros_like(s2), np.zeros(n)
    kind = np.zeros(n, np.int32)
    K, G = ref.elastic_moduli(E, NU)
    batch_return_mapping_ps(s2, syy, o2, oy, kind, K, G, math.sin(phi), math.sin(psi),
                            2 * c * math.cos(phi), c / math.tan(phi))
    full = np.zeros((n, 3, 3))
    full[:, 0, 0], full[:, 2, 2], full[:, 0, 2], full[:, 2, 0], full[:, 1, 1] = (
        s2[:, 0, 0], s2[:, 1, 1], b, b, syy)
    out, kinds = _numpy_all(full, phi, psi, c)
    assert len(set(kinds.tolist())) == 5
    assert np.array_equal(kind, kinds)
    mag = np.abs(full).max()
    assert np.abs(o2[:, 0, 0] - out[:, 0, 0]).max() <= 1e-9 * mag
    assert np.abs(o2[:, 1, 1] - out[:, 2, 2]).max() <= 1e-9 * mag
    assert np.abs(o2[:, 0, 1] - out[:, 0, 2]).max() <= 1e-9 * mag
    assert np.abs(oy - out[:, 1, 1]).max() <= 1e-9 * mag


def test_associated_return_is_closest_point():
    """Independent check of the twin: for psi = phi the return is the closest point of
    the Mohr-Coulomb cone in the complementary-energy norm (a convex QP solved here by
    SLSQP with the six yield planes). Tolerance 1e-6 relative: SLSQP's own accuracy."""
    from scipy.optimize import minimize
    rng = np.random.default_rng(3)
    phi, c = math.radians(30.0), 1e3
    K, G = ref.elastic_moduli(E, NU)
    lam = K - 2 * G / 3
    Dinv = np.linalg.inv(lam * np.ones((3, 3)) + 2 * G * np.eye(3))
    s, co = math.sin(phi), math.cos(phi)
    planes = [(i, j) for i in range(3) for j in range(3) if i != j]
    checked = set()
    for sig in _trials(rng, 100):
        w_tr = np.sort(np.linalg.eigvalsh(sig))[::-1]
        w_new, kind, _ = ref.return_principal(w_tr, K, G, s, s, c, co)
        if kind == ref.ELASTIC:
            continue
        S = np.abs(w_tr).max()       # solve in scaled units (stress / S, energy * 2G)
        A = 2 * G * Dinv
        cons = [{"type": "ineq", "fun": (lambda x, i=i, j=j: -((x[i] - x[j]) + (x[i] + x[j]) * s - 2 * c * co / S))}
                for i, j in planes]
        res = minimize(lambda x: (x - w_tr / S) @ A @ (x - w_tr / S), w_new / S + 0.01,
                       jac=lambda x: 2 * A @ (x - w_tr / S), constraints=cons,
                       method="SLSQP", options={"ftol": 1e-15, "maxiter": 1000})
        assert np.abs(res.x * S - w_new).max() <= 1e-6 * S, (kind, res.x * S, w_new)
        checked.add(kind)
    assert {ref.PLANE, ref.EDGE_RIGHT, ref.EDGE_LEFT} <= checked
