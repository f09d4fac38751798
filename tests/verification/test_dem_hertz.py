"""DEM verification: the Hertz–Mindlin (no-slip) contact law (issue 15, item 2).

Normal force F_n = (4/3) E* √R* δ^{3/2}, tangential stiffness k_t = 8 G* √(R* δ), Tsuji-type dashpots
(β = ln e/√(ln² e + π²), c_n = −2√(5/6) β √(S_n m*), S_n = 2 E* √(R* δ); c_t with S_t = k_t), normal
force clamped at zero as every contact of this DEM. E* = E/(2(1 − ν²)), G* = E/(4(2 − ν)(1 + ν)) between
two grains, twice these against a rigid wall (cases.derived.hertz_effective_moduli, dem.contact).

Checks: the force kernel against the formula (pairs and walls); the elastic contact duration of a
head-on pair impact and of a wall impact against Hertz's t_c = 2.87 (m*²/(R* E*² v))^{1/5} at several
speeds; the restitution of the damped law (independent of the speed, equal to the input e_n: the normal
dashpot is sized for the clamped contact, cases.derived.hertz_normal_damping, checked by a slow RK4 twin);
the Rayleigh time step; the case-file rules of contact.model = "hertz_mindlin".
"""

import math

import numpy as np
import pytest

from granbench.cases.derived import (HERTZ_TC_FACTOR, contact_parameters, dem_time_step, hertz_clamped_restitution,
                           hertz_contact_duration, hertz_effective_moduli, hertz_normal_damping, rayleigh_time_step,
                           tsuji_beta)
from granbench.cases.loader import CaseError, load_case
from granbench.dem.system import System, Wall
from tests.fakes.util import LIB

E, NU, RHO, R = 1.0e8, 0.3, 2650.0, 0.005
M = RHO * 4.0 / 3.0 * math.pi * R ** 3
ES, GS = hertz_effective_moduli(E, NU)


class _C:  # the contact block's fields contact_parameters reads
    model, youngs_modulus_Pa, poisson_ratio, friction = "hertz_mindlin", E, NU, 0.5

    def __init__(self, e):
        self.restitution_normal = e


def _cpar(e):
    p = contact_parameters(_C(e))
    return np.stack([p[k] for k in ("kn_c", "kn_m", "ks_c", "ks_m", "gn", "gt", "mu")])


def test_effective_moduli_and_parameters():
    assert ES == pytest.approx(E / (2 * (1 - NU ** 2)), rel=1e-15)
    assert GS == pytest.approx(E / (4 * (2 - NU) * (1 + NU)), rel=1e-15)
    # the general formulas 1/E* = Σ (1 − ν²)/E, 1/G* = Σ 2(2 − ν)(1 + ν)/E (Johnson 1985) for equal grains
    assert 1 / ES == pytest.approx(2 * (1 - NU ** 2) / E, rel=1e-15)
    assert 1 / GS == pytest.approx(2 * 2 * (2 - NU) * (1 + NU) / E, rel=1e-15)
    p = _cpar(0.5)
    b = tsuji_beta(0.5)
    assert b == pytest.approx(math.log(0.5) / math.sqrt(math.log(0.5) ** 2 + math.pi ** 2), rel=1e-15) and b < 0
    assert p[0, 0, 0] == pytest.approx(4 / 3 * ES) and p[2, 0, 0] == pytest.approx(8 * GS)
    assert p[4, 0, 0] == hertz_normal_damping(0.5)
    assert hertz_clamped_restitution(p[4, 0, 0]) == pytest.approx(0.5, abs=1e-10)
    # more damping than Tsuji's coefficient, which restitutes e_n only without the force clamp
    assert p[4, 0, 0] > -2 * math.sqrt(5 / 6) * b * math.sqrt(1.5)
    assert p[5, 0, 0] == pytest.approx(-2 * math.sqrt(5 / 6) * b)
    assert tsuji_beta(1.0) == 0.0 and _cpar(1.0)[4, 0, 0] == 0.0
    # the exact factor of t_c (Beta function) is Hertz's 2.87 to rounding
    assert HERTZ_TC_FACTOR == pytest.approx(2.87, abs=2e-3)


def _static_pair(delta, vt=0.0, dt=0.0, e=0.5):
    pos = np.array([[0.0, 0.0, 0.0], [2 * R - delta, 0.0, 0.0]])
    vel = np.array([[0.0, vt, 0.0], [0.0, 0.0, 0.0]])
    return System(pos, np.full(2, R), density=RHO, cpar=_cpar(e), walls=[], gravity=(0, 0, 0), dt=max(dt, 1e-9),
                  skin=0.2 * R, vel=vel, contact_model="hertz_mindlin", nchunk=1)


@pytest.mark.parametrize("delta", [1e-7, 1e-6, 1e-5, 1e-4])
def test_normal_force_is_hertz(delta):
    """At rest (no dashpot) the pair force is (4/3) E* √R* δ^{3/2} along the normal, the wall force
    (4/3) (2 E*) √R δ^{3/2}, with δ as the kernel sees it (r_i + r_j − |x_j − x_i| in floating point:
    δ = 1e-7 of 2R = 1e-2 carries a relative rounding of ~1e-11): products of the same factors, so
    rtol 1e-12."""
    s = _static_pair(delta)
    f, x = s.state.force, s.state.pos
    d = 2 * R - (x[1, 0] - x[0, 0])
    want = 4.0 / 3.0 * ES * math.sqrt(R / 2) * d ** 1.5
    assert f[1, 0] == pytest.approx(want, rel=1e-12) and -f[0, 0] == pytest.approx(want, rel=1e-12)
    assert np.abs(f[:, 1:]).max() == 0.0
    w = System(np.array([[0.0, 0.0, R - delta]]), np.array([R]), density=RHO, cpar=_cpar(0.5),
               walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.5)], gravity=(0, 0, 0), dt=1e-9, skin=0.2 * R,
               contact_model="hertz_mindlin", nchunk=1)
    d = R - w.state.pos[0, 2]
    assert w.state.force[0, 2] == pytest.approx(4.0 / 3.0 * 2 * ES * math.sqrt(R) * d ** 1.5, rel=1e-12)


def test_force_exponent_and_tangential_stiffness():
    """log F_n against log δ has slope 3/2; one step of tangential sliding v_t with the spring empty
    gives F_t = −k_t v_t dt with k_t = 8 G* √(R* δ) (e = 1: no dashpot; the overlap changes by
    round-off during that step only, the normal does not turn: rtol 1e-9)."""
    ds = np.logspace(-7, -4, 7)
    fs = [_static_pair(d).state.force[1, 0] for d in ds]
    slope = np.polyfit(np.log(ds), np.log(fs), 1)[0]
    assert slope == pytest.approx(1.5, abs=1e-9)      # δ's rounding (above) at 1e-7: ~1e-11 in log F
    delta, vt, dt = 1e-5, 1e-3, 1e-7
    s = _static_pair(delta, vt=vt, dt=dt, e=1.0)
    s.step(1)
    br = s.state.pos[1] - s.state.pos[0]
    d, n = 2 * R - np.linalg.norm(br), br / np.linalg.norm(br)
    kt = 8 * GS * math.sqrt(R / 2 * d)
    # the half-step velocity the spring integrates is vt (the first half kick saw no tangential force);
    # the normal has turned by vt dt/2R = 1e-8 rad: compare the tangential part of the force
    f = s.state.force[0]
    ft = f - (f @ n) * n
    assert s.state.hist[0, 1] == pytest.approx(vt * dt, rel=1e-9)
    assert ft[1] == pytest.approx(-kt * vt * dt, rel=1e-7)


def _impact(v, e, nsub, wall=False):
    """Head-on impact at approach speed v with about ``nsub`` steps per elastic contact duration;
    returns (duration from the linear interpolation of the overlap's zero crossings, s, and
    the restitution −v_after/v_before)."""
    meff, rstar, estar = (M, R, 2 * ES) if wall else (M / 2, R / 2, ES)
    dt = hertz_contact_duration(meff, rstar, estar, v) / nsub
    if wall:
        pos, vel, walls = np.array([[0.0, 0.0, R + 5 * v * dt]]), np.array([[0.0, 0.0, -v]]), [
            Wall("base", (0, 0, 0), (0, 0, 1), 0.5)]
    else:
        pos = np.array([[0.0, 0.0, 0.0], [2 * R + 5 * v * dt, 0.0, 0.0]])
        vel, walls = np.array([[v / 2, 0.0, 0.0], [-v / 2, 0.0, 0.0]]), []
    s = System(pos, np.full(len(pos), R), density=RHO, cpar=_cpar(e), walls=walls, gravity=(0, 0, 0), dt=dt,
               skin=0.2 * R, vel=vel, contact_model="hertz_mindlin", nchunk=1)
    t, d = [0.0], [-5 * v * dt]
    while True:
        s.step(1)
        st = s.state
        t.append(s.time)
        d.append(R - st.pos[0, 2] if wall else 2 * R - (st.pos[1, 0] - st.pos[0, 0]))
        if d[-1] < 0 < d[-2]:
            break
        assert len(t) < 4 * nsub
    t, d = np.array(t), np.array(d)
    a, b = np.flatnonzero(d > 0)[[0, -1]]
    t0 = t[a - 1] + (t[a] - t[a - 1]) * (-d[a - 1]) / (d[a] - d[a - 1])
    t1 = t[b] + (t[b + 1] - t[b]) * d[b] / (d[b] - d[b + 1])
    vout = -st.vel[0, 2] if wall else st.vel[1, 0] - st.vel[0, 0]
    return t1 - t0, vout / v if not wall else -vout / v


@pytest.mark.parametrize("wall", [False, True], ids=["pair", "wall"])
@pytest.mark.parametrize("v", [0.1, 1.0, 5.0])
def test_elastic_contact_duration_is_hertz(v, wall):
    """e = 1: the contact lasts t_c = 2.868 (m*²/(R* E*² v))^{1/5} (m* = m/2, R* = R/2, E* for a pair;
    m, R, 2E* against the wall). 400 steps per contact: velocity Verlet's phase error is
    O((dt/t_c)²) ≈ 1e-5 and the zero crossings are interpolated linearly (error O(dt²) on a curve of
    curvature ~1/t_c²): measured error −3.2e-6 at all speeds, pair and wall — 1e-3 is asserted against
    the exact factor, and 1 % against Hertz's rounded 2.87 (which is 6e-4 above it). The rebound speed equals the impact speed (the
    Verlet energy error of an elastic contact is ~(dt/t_c)², measured 3e-7)."""
    tc, e = _impact(v, 1.0, 400, wall)
    meff, rstar, estar = (M, R, 2 * ES) if wall else (M / 2, R / 2, ES)
    want = hertz_contact_duration(meff, rstar, estar, v)
    assert tc == pytest.approx(want, rel=1e-3)
    assert tc == pytest.approx(2.87 * (meff ** 2 / (rstar * estar ** 2 * v)) ** 0.2, rel=1e-2)
    assert e == pytest.approx(1.0, abs=1e-5)


def _twin_restitution(e, clamp=True, n=20000, tsuji=False):
    """Slow obvious twin, dimensional: RK4 on m* δ̈ = −F(δ, δ̇) with F = (4/3) E* √R* δ^{3/2} + c_n δ̇,
    c_n = g √(m* k_n), k_n = (4/3) E* √(R* δ) the secant stiffness, g = hertz_normal_damping(e) (or
    Tsuji's −2√(5/6) β √1.5 with ``tsuji``), clamped at F ≥ 0 if ``clamp``, from δ = 0, δ̇ = v = 1 m/s,
    step t_c/n·1.5, run to δ < 0 (not to the force's zero, as cases.derived.hertz_clamped_restitution
    does); the restitution −δ̇ / v (velocity-independent for a δ^{1/4} dashpot)."""
    meff, rstar, estar, v = M / 2, R / 2, ES, 1.0
    g = -2 * math.sqrt(5 / 6) * tsuji_beta(e) * math.sqrt(1.5) if tsuji else hertz_normal_damping(e)
    h = 1.5 * hertz_contact_duration(meff, rstar, estar, v) / n

    def acc(d, u):
        if d <= 0:
            return 0.0
        kn = 4 / 3 * estar * math.sqrt(rstar * d)
        f = kn * d + g * math.sqrt(meff * kn) * u
        return -max(f, 0.0) / meff if clamp else -f / meff

    d, u = 0.0, v
    while not (d < 0 and u < 0):
        k1d, k1u = u, acc(d, u)
        k2d, k2u = u + h / 2 * k1u, acc(d + h / 2 * k1d, u + h / 2 * k1u)
        k3d, k3u = u + h / 2 * k2u, acc(d + h / 2 * k2d, u + h / 2 * k2u)
        k4d, k4u = u + h * k3u, acc(d + h * k3d, u + h * k3u)
        d += h / 6 * (k1d + 2 * k2d + 2 * k3d + k4d)
        u += h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u)
    return -u / v


@pytest.mark.parametrize("e", [0.3, 0.6, 0.9])
def test_restitution_of_the_tsuji_dashpot(e):
    """Measured restitution against the input e_n.

    * Without the clamp the Tsuji/LIGGGHTS relation is exact: the twin with Tsuji's coefficient returns
      e_n to 1e-5 (its RK4 error at t_c/13000 steps; measured 1e-6) — that is where √(5/6) comes from.
    * This DEM clamps the normal force at zero (the contact ends when the force does, before δ = 0);
      with Tsuji's coefficient the grains would restitute 0.397 / 0.632 / 0.902 for e_n = 0.3 / 0.6 /
      0.9. The normal dashpot is therefore sized for the clamped contact (hertz_normal_damping): the
      clamped twin returns e_n to 1e-4 (RK4 at t_c/13000 plus the step at which δ < 0 is caught), and
      the kernel does to 1e-3 (200 steps per contact; the dashpot sees the half-step velocity, an O(dt)
      error, measured ≤ 1.4e-4 before), pair and wall.
    * Tsuji's δ^{1/4} dashpot makes e independent of the speed (the clamped ODE is self-similar in v):
      pairs at 0.2 and 2 m/s with the same steps per contact agree to 1e-5 (their O(dt) errors, ~1e-4,
      nearly coincide; measured difference 2e-6). A linear dashpot on a Hertz spring would not: its
      restitution falls with the speed (∝ v^{1/5} in the damping exponent).
    """
    assert _twin_restitution(e, clamp=False, tsuji=True) == pytest.approx(e, abs=1e-5)
    assert _twin_restitution(e, tsuji=True) - e > 0.001          # the clamp's excess with Tsuji's coefficient
    assert _twin_restitution(e) == pytest.approx(e, abs=1e-4)
    _, e_slow = _impact(0.2, e, 200)
    _, e_fast = _impact(2.0, e, 200)
    _, e_wall = _impact(2.0, e, 200, wall=True)
    assert e_slow == pytest.approx(e_fast, abs=1e-5)
    assert e_slow == pytest.approx(e, abs=1e-3) and e_wall == pytest.approx(e, abs=1e-3)


# ------------------------------------------------------------------ time step and case files
class _Mat:
    d_min_m, d_max_m, grain_density_kg_m3 = 0.004, 0.008, RHO


class _HC(_C):
    contact_time_s = None

    @property
    def form(self):
        return "hertz_mindlin"


def test_rayleigh_time_step():
    """dt = dt_safety × π R_min √(ρ/G)/(0.1631 ν + 0.8766), G = E/(2(1 + ν)); the reason names it;
    an explicit dt above the Rayleigh time is refused."""
    c = _HC(0.5)
    dt, reason, bound = dem_time_step(_Mat, c, 0.2)
    want = math.pi * 0.002 * math.sqrt(RHO / (E / (2 * (1 + NU)))) / (0.1631 * NU + 0.8766)
    assert bound == pytest.approx(want, rel=1e-14) and rayleigh_time_step(0.002, RHO, E, NU) == bound
    assert dt == pytest.approx(0.2 * want, rel=1e-14) and "Rayleigh" in reason
    # the Rayleigh time is shorter than the contact of two d_min grains even at 10 m/s (measured 1.9 ×),
    # so dt_safety = 0.2 gives ≥ 9 steps per contact there
    m = RHO * math.pi / 6 * 0.004 ** 3
    assert hertz_contact_duration(m / 2, 0.001, ES, 10.0) > 1.5 * bound
    with pytest.raises(ValueError, match="Rayleigh"):
        dem_time_step(_Mat, c, 0.2, dt_explicit=2 * bound)


HERTZ = """[contact]
model = "hertz_mindlin"
youngs_modulus_Pa = 1.0e8
poisson_ratio = 0.3
restitution_normal = 0.5
friction_angle_deg = 53.0
"""


def _case_with_contact(tmp_path, block):
    text = (LIB / "chute_40.toml").read_text()
    i, j = text.index("[contact]"), text.index("[continuum]")
    p = tmp_path / "hm.toml"
    p.write_text(text[:i] + block + "\n" + text[j:])
    return p


def test_hertz_case_loads_and_sets_the_solver(tmp_path):
    from granbench.dem import solver
    p = _case_with_contact(tmp_path, HERTZ)
    case = load_case(str(p))
    assert case.contact.model == "hertz_mindlin" and case.contact.form == "hertz_mindlin"
    dt, reason, _ = solver.time_step(case)
    assert "Rayleigh" in reason
    assert solver.contact_convention(case.contact).startswith("Hertz-Mindlin")
    # the library keeps the linear law, and its hash does not see the new keys
    lib = load_case("chute_40")
    assert lib.contact.model == "linear" and lib.contact.rolling_model == "none"


@pytest.mark.parametrize("extra,key", [("kn_N_m = 4.0e5\n", "contact.kn_N_m"),
                                       ("damping_ratio = 0.3\n", "contact.damping_ratio"),
                                       ("contact_time_s = 1e-4\n", "contact.contact_time_s"),
                                       ("restitution_tangential = 0.5\n", "contact.restitution_tangential")])
def test_hertz_refuses_linear_keys(tmp_path, extra, key):
    p = _case_with_contact(tmp_path, HERTZ + extra)
    with pytest.raises(CaseError) as ei:
        load_case(str(p))
    assert ei.value.key == key and str(p) in str(ei.value) and "hertz_mindlin" in str(ei.value)


@pytest.mark.parametrize("drop,key", [("youngs_modulus_Pa", "contact.youngs_modulus_Pa"),
                                      ("poisson_ratio", "contact.poisson_ratio"),
                                      ("restitution_normal", "contact.restitution_normal")])
def test_hertz_requires_its_keys(tmp_path, drop, key):
    block = "".join(line + "\n" for line in HERTZ.splitlines() if not line.startswith(drop))
    p = _case_with_contact(tmp_path, block)
    with pytest.raises(CaseError) as ei:
        load_case(str(p))
    assert ei.value.key == key and str(p) in str(ei.value)


def test_linear_refuses_hertz_keys(tmp_path):
    block = ("[contact]\nkn_N_m = 4.0e5\nks_N_m = 1.0e5\ndamping_ratio = 0.3\nfriction_angle_deg = 53.0\n"
             "youngs_modulus_Pa = 1.0e8\n")
    p = _case_with_contact(tmp_path, block)
    with pytest.raises(CaseError) as ei:
        load_case(str(p))
    assert ei.value.key == "contact.youngs_modulus_Pa" and ei.value.value == 1.0e8 and str(p) in str(ei.value)
    p = _case_with_contact(tmp_path, HERTZ.replace("0.3", "0.7"))
    with pytest.raises(CaseError) as ei:
        load_case(str(p))
    assert ei.value.key == "contact.poisson_ratio" and ei.value.value == 0.7


@pytest.mark.parametrize("model,eta", [("constant_torque", 0.0), ("elastic_plastic", 0.3)])
def test_rolling_resistance_with_hertz(model, eta):
    """Rolling resistance on the Hertz law (k_r = k_t R*² with Mindlin's k_t): a sphere rolling on a
    plane decelerates at (5/7) μ_r g whatever the law (tests/verification/test_dem_rolling.py derives
    it); measured to 1e-10 after the start-up (fit from the 10th sample on), rtol 1e-6."""
    mu_r, v0, g = 0.2, 0.05, 9.81
    d0 = (M * g / (4.0 / 3.0 * 2 * ES * math.sqrt(R))) ** (2.0 / 3.0)       # static Hertz overlap on the wall
    dt = rayleigh_time_step(R, RHO, E, NU) * 0.1
    s = System(np.array([[0.0, 0.0, R - d0]]), np.array([R]), density=RHO, cpar=_cpar(0.5),
               walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.5)], gravity=(0, 0, -g), dt=dt, skin=0.2 * R,
               vel=np.array([[v0, 0.0, 0.0]]), omega=np.array([[0.0, v0 / R, 0.0]]), contact_model="hertz_mindlin",
               rolling_model=model, rolling_friction=mu_r, rolling_damping=eta)
    t, v = [], []
    for _ in range(60):          # 0.042 s: it stops at v0/a = 0.036 s
        s.step(50)
        t.append(s.time)
        v.append(s.state.vel[0, 0])
    t, v = np.array(t), np.array(v)
    sel = (np.arange(len(t)) >= 10) & (v > 0.2 * v0)
    assert sel.sum() > 20
    assert np.polyfit(t[sel], v[sel], 1)[0] == pytest.approx(-5.0 / 7.0 * mu_r * g, rel=1e-6)
