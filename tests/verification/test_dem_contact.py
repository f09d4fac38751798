"""DEM verification: binary collisions and conservation (issue 7, tests 1 and 5).

Convention under test: the normal force k δ + c δ̇ is clamped at zero and the
contact ends when that force returns to zero (before the overlap vanishes), so
the restitution is ``restitution_clamped(β)`` (β = 0.3 → 0.4510) and the duration
``contact_duration_clamped`` — not exp(−πβ/√(1−β²)) = 0.372 and π/ω_d.
"""

import math

import numpy as np
import pytest

from granbench.cases.derived import (contact_duration_clamped, dashpot_coefficient, effective_mass,
                           restitution_clamped, restitution_overlap)
from granbench.dem.system import System, Wall, box_walls

RHO = 2650.0
KN = 4.0e5
KS = 1.0e5
R = 0.00705          # d50 / 2 of the chute case


def _mass(r):
    return RHO * 4.0 / 3.0 * math.pi * r ** 3


def _collide(beta, wall, steps_per_tc=2000, v0=1.0):
    """Head-on impact; returns (restitution, contact duration) measured with the
    contact start/end located by linear interpolation of the (unclamped) normal
    force law between steps."""
    m = _mass(R)
    meff = effective_mass(m, math.inf if wall else m)
    tc = contact_duration_clamped(KN, meff, beta)
    dt = tc / steps_per_tc
    gap = 50 * v0 * dt                      # contact starts after ~50 steps
    if wall:
        pos = np.array([[0.0, 0.0, R + gap]])
        vel = np.array([[0.0, 0.0, -v0]])
        walls = [Wall("base", (0, 0, 0), (0, 0, 1), 0.5)]
    else:
        pos = np.array([[0.0, 0.0, 0.0], [2 * R + 2 * gap, 0.0, 0.0]])
        vel = np.array([[v0, 0.0, 0.0], [-v0, 0.0, 0.0]])
        walls = []
    s = System(pos, np.full(len(pos), R), density=RHO, kn=KN, ks=KS, beta=beta, mu=0.5,
               walls=walls, gravity=(0, 0, 0), dt=dt, skin=0.2 * R, vel=vel)
    c = dashpot_coefficient(beta, meff, KN)

    def overlap_and_rate():
        p, v = s.state.pos, s.state.vel
        if wall:
            return R - p[0, 2], -v[0, 2]
        return 2 * R - (p[1, 0] - p[0, 0]), v[0, 0] - v[1, 0]

    t_start = t_end = None
    prev = None
    for _ in range(3 * steps_per_tc + 200):
        s.step(1)
        d, dd = overlap_and_rate()
        # dashpot velocity is the half-step one in the kernel; for locating the
        # zero of the force the full-step rate is within O(dt) — same order as
        # the interpolation
        f = KN * d + c * dd
        t = s.time
        if prev is not None:
            tp, dp, fp = prev
            if t_start is None and dp <= 0.0 < d:
                t_start = tp + (t - tp) * (-dp) / (d - dp)
            if t_start is not None and t_end is None and fp > 0.0 >= f:
                t_end = tp + (t - tp) * fp / (fp - f)
        prev = (t, d, f)
        if t_end is not None and d < 0:
            break
    v = s.state.vel
    if wall:
        e = v[0, 2] / v0
    else:
        e = (v[1, 0] - v[0, 0]) / (2 * v0)
    return e, t_end - t_start, tc


@pytest.mark.parametrize("wall", [False, True], ids=["sphere-sphere", "sphere-wall"])
@pytest.mark.parametrize("beta", [0.0, 0.3, 0.6])
def test_restitution_and_duration(beta, wall):
    # The dashpot uses the half-step velocity (velocity Verlet), an O(dt/t_c)
    # error: with 2000 steps per contact the measured e and t_c differ from the
    # closed forms by ~2e-4 (measured), so rtol 1e-3 is 5× that and still tight
    # enough to tell the clamped convention (0.451) from the overlap one (0.372).
    e, tc_meas, tc = _collide(beta, wall)
    assert e == pytest.approx(restitution_clamped(beta), rel=1e-3)
    assert tc_meas == pytest.approx(tc, rel=1e-3)
    if beta > 0:
        assert abs(e - restitution_overlap(beta)) > 0.05


def test_restitution_converges_first_order():
    # halving dt must roughly halve the error (first order in dt, see above)
    e1 = _collide(0.3, False, steps_per_tc=200)[0]
    e2 = _collide(0.3, False, steps_per_tc=400)[0]
    ref = restitution_clamped(0.3)
    r = abs(e1 - ref) / abs(e2 - ref)
    assert 1.6 < r < 2.4


def _elastic_energy(s):
    st = s.state
    a = st.active
    p, r = st.pos, st.radius
    e = 0.0
    d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))
    ov = (r[:, None] + r[None, :]) - d
    np.fill_diagonal(ov, 0.0)
    e += 0.5 * KN * 0.5 * float(np.sum(np.clip(ov, 0, None) ** 2))
    for k, w in enumerate(s.walls):
        if not st.w_active[k]:
            continue
        sd = (p - np.asarray(w.point)) @ s.primitives.normal[k]
        dl = np.where((sd > 0) & (sd < r) & a, r - sd, 0.0)
        e += 0.5 * KN * float(np.sum(dl ** 2))
    return e


def test_energy_conserved_without_damping_and_friction():
    rng = np.random.default_rng(3)
    L = 0.12
    n = 27
    g = np.linspace(0.02, L - 0.02, 3)
    pos = np.array([(x, y, z) for x in g for y in g for z in g]) + rng.uniform(-3e-3, 3e-3, (n, 3))
    rad = rng.uniform(0.0047, 0.0094, n)
    vel = rng.normal(0.0, 2.0, (n, 3))
    m_min = _mass(rad.min())
    dt = contact_duration_clamped(KN, m_min / 2, 0.0) / 50
    walls = box_walls((0, 0, 0), (L, L, L), 0.0, 0.0, top=True)
    s = System(pos, rad, density=RHO, kn=KN, ks=KS, beta=0.0, mu=0.0, walls=walls,
               gravity=(0, 0, 0), dt=dt, skin=0.002, vel=vel)
    e0 = sum(s.kinetic_energy()) + _elastic_energy(s)
    collisions = 0
    touching = set()
    for _ in range(5000):
        s.step(20)
        st = s.state
        i, j = st.pair_i, st.pair_j
        d = np.linalg.norm(st.pos[j] - st.pos[i], axis=1)
        now = {(a, b) for a, b, ok in zip(i, j, d < st.radius[i] + st.radius[j]) if ok}
        collisions += len(now - touching)
        touching = now
    e1 = sum(s.kinetic_energy()) + _elastic_energy(s)
    print(f"energy: {collisions} collisions, relative drift {(e1 - e0) / e0:.3e}")
    # sampling every 20 steps (a contact lasts ≥ 50) still may undercount collisions: this is a lower bound
    assert collisions > 100
    # velocity Verlet is symplectic: the energy error stays bounded (O(dt²) per
    # contact onset, random sign); 1e-3 is the bound, measured ~1e-5.
    assert abs(e1 - e0) / e0 < 1e-3
    # rotation never starts without friction (n × (−F_n n) is zero up to rounding)
    assert np.abs(s.state.omega).max() < 1e-9


def test_momentum_conserved_to_roundoff():
    rng = np.random.default_rng(5)
    n = 40
    pos = rng.uniform(-0.04, 0.04, (n, 3))
    rad = np.full(n, 0.004)
    # remove overlaps of the random placement by spreading the cloud
    pos *= 1.0
    keep = [0]
    for k in range(1, n):
        if np.all(np.linalg.norm(pos[keep] - pos[k], axis=1) > 0.0085):
            keep.append(k)
    pos, rad = pos[keep], rad[keep]
    vel = -3.0 * pos / 0.04 + rng.normal(0, 0.3, pos.shape)        # converging cloud
    m = _mass(0.004)
    dt = contact_duration_clamped(KN, m / 2, 0.3) / 30
    s = System(pos, rad, density=RHO, kn=KN, ks=KS, beta=0.3, mu=0.5, walls=[], gravity=(0, 0, 0),
               dt=dt, skin=0.001, vel=vel)
    mass = s.state.mass
    p0 = (mass[:, None] * s.state.vel).sum(0)
    scale = float((mass * np.linalg.norm(s.state.vel, axis=1)).sum())
    s.step(4000)
    p1 = (mass[:, None] * s.state.vel).sum(0)
    # pair forces are computed once and applied ±: only the rounding of
    # v += dt/2·F/m per particle remains (~1e-16 relative per step)
    assert np.abs(p1 - p0).max() / scale < 1e-12
    # the test is not vacuous: there were collisions that changed the velocities
    assert s.scalars["rebuilds"] > 1
    assert np.abs(s.state.omega).max() > 0
