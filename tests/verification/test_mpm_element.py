"""Verification 2: triaxial element tests reach the Mohr-Coulomb stress ratio.

Drained triaxial compression at constant cell pressure p0: axial strain increments,
lateral strain found each step (brentq) so that the lateral stress stays -p0. For an
elastic-perfectly plastic Mohr-Coulomb material the stress ratio at failure is exactly
    q/p = 6 sin(phi) / (3 - sin(phi))    (compression; 6 sin/(3 + sin) in extension)
with p = -tr(sigma)/3, q = |sigma_a - sigma_r|. The return is closed-form, so the only
error is the root finder's (xtol 1e-16 in strain): we require 1e-9 relative.
The same strain path is then replayed through the Taichi stress update (drive_3d) and
must give the same stress to 1e-9 relative (round-off over the path).
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from granbench.cases.derived import mc_triaxial_stress_ratio
from granbench.mpm import runtime
from granbench.mpm import constitutive_ref as ref

E, NU, P0 = 5.0e4, 0.25, 2.0e3


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def _triaxial(phi, psi, sign, steps=60):
    """sign = +1 compression (axial strain negative), -1 extension. Returns the stress
    history and the strain increments (3x3 each). The increment is sized so that the
    elastic estimate of the failure strain, q_f / E, is reached a third of the way."""
    r = mc_triaxial_stress_ratio(phi)
    q_f = r * P0 / (1 - r / 3)
    de = -3.0 * (q_f / E) / steps
    sig = -P0 * np.eye(3)
    hist, incs = [sig.copy()], []
    for _ in range(steps):
        dez = sign * de

        def lateral_residual(e):
            d = np.diag([e, e, dez])
            s, _ = ref.stress_update(sig, d, E, NU, phi, psi, 0.0)
            return s[0, 0] + P0

        e = brentq(lateral_residual, -20 * abs(dez), 20 * abs(dez), xtol=1e-18, rtol=1e-15)
        d = np.diag([e, e, dez])
        sig, _ = ref.stress_update(sig, d, E, NU, phi, psi, 0.0)
        hist.append(sig.copy())
        incs.append(d)
    return np.array(hist), np.array(incs)


@pytest.mark.parametrize("phi_deg,psi_deg", [(30.0, 0.0), (53.0, 0.0), (35.0, 10.0)])
def test_triaxial_compression_and_extension_ratio(phi_deg, psi_deg):
    from granbench.mpm.constitutive import drive_3d
    phi, psi = math.radians(phi_deg), math.radians(psi_deg)
    for sign, expect in ((+1, mc_triaxial_stress_ratio(phi)),
                         (-1, 6 * math.sin(phi) / (3 + math.sin(phi)))):
        hist, incs = _triaxial(phi, psi, sign)
        s = hist[-1]
        p = -np.trace(s) / 3
        q = abs(s[2, 2] - s[0, 0])
        assert abs(s[0, 0] + P0) <= 1e-9 * P0          # the cell pressure was held
        assert abs(q / p - expect) <= 1e-9 * expect, (sign, q / p, expect)
        # the ratio is a plateau (perfect plasticity), reached before the end
        qp = np.abs(hist[:, 2, 2] - hist[:, 0, 0]) / (-np.trace(hist, axis1=1, axis2=2) / 3)
        assert np.all(qp <= expect * (1 + 1e-9))
        assert abs(qp[len(qp) // 2] - expect) <= 1e-9 * expect
        # replay through Taichi: velocity gradient L = d / dt with dt = 1
        K, G = ref.elastic_moduli(E, NU)
        sig_ti = (-P0 * np.eye(3))[None].copy()
        drive_3d(sig_ti, incs.copy(), np.zeros(1, np.int32), 1.0, K, G, math.sin(phi), math.sin(psi), 0.0, 0.0, 1)
        assert np.abs(sig_ti[0] - s).max() <= 1e-9 * np.abs(s).max()
