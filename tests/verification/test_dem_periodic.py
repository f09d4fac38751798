"""Periodic boundaries along x in DEM (issue 14, item 3: steady inclined flows, shear cells).

A grain leaving one side re-enters the other; a pair across the seam acts by minimum image; the
contacts keep their tangential springs across the seam and through the re-wrapping at neighbour
rebuilds; momentum and energy balances hold across the seam.
"""

import math

import numpy as np
import pytest

from granbench.dem.neighbours import brute_force_pairs, build_pairs
from granbench.dem.system import System, Wall

RHO, KN, KS = 2650.0, 4e5, 1e5
R = 0.005


def _base(mu):
    return [Wall("base", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mu)]


def test_neighbour_list_across_the_seam_equals_the_minimum_image_twin():
    rng = np.random.default_rng(4)
    n, L = 400, 0.2
    pos = np.column_stack([rng.uniform(0, L, n), rng.uniform(0, 0.06, n), rng.uniform(0, 0.06, n)])
    rad = rng.uniform(0.003, 0.006, n)
    act = np.ones(n, bool)
    act[::17] = False
    got = set(zip(*(a.tolist() for a in build_pairs(pos, rad, act, 0.002, period=(0.0, L))[1:3])))
    want = brute_force_pairs(pos, rad, act, 0.002, period_x=L)
    across = {(i, j) for i, j in want if abs(pos[i, 0] - pos[j, 0]) > L / 2}
    assert got == want and len(across) > 10        # the seam pairs are found, and only the right ones
    with pytest.raises(ValueError, match="fewer than 3 neighbour cells"):
        build_pairs(pos, rad, act, 0.002, period=(0.0, 0.03))


def _pair(x0, L):
    """Two grains side by side on a frictionless base, squeezed between frictionless walls (every
    overlap δ = 0.01 mm: the normal forces balance), the second sliding past the first along +x: the
    pair's tangential spring loads, then sticks, while both drift along +x at about 0.3 m/s."""
    d = 1e-5
    pos = np.array([[x0, 0.0, R], [x0, 2 * R - d, R]])
    vel = np.array([[0.3, 0.0, 0.0], [0.35, 0.0, 0.0]])
    walls = _base(0.0) + [Wall("y-", (0, -R + d, 0), (0, 1, 0), 0.0), Wall("y+", (0, 3 * R - 2 * d, 0), (0, -1, 0), 0.0)]
    return System(pos, np.full(2, R), density=RHO, kn=KN, ks=KS, beta=0.0, mu=0.5, walls=walls,
                  gravity=(0, 0, -9.81), dt=2e-6, skin=0.5 * R, vel=vel, periodic_x=(0.0, L), nchunk=1,
                  lock_rotation=True)   # no rolling past each other: the friction makes the pair stick


def test_contact_and_its_spring_survive_the_seam():
    """The same sliding pair run once across the seam of a periodic box and once far from any
    seam: positions (mod L), velocities, spins and the tangential spring agree step by step to
    round-off (the branch vector differs from the plain one by rounding only)."""
    L = 0.1
    a = _pair(L - 0.01, L)                    # crosses x = L after about 0.03 s
    b = _pair(5.0, 10.0)                      # a long period: never near its seam
    crossed = False
    for _ in range(40):
        a.step(500)
        b.step(500)
        crossed |= bool((a.state.pos[:, 0] < 0.5 * L).any())
        # the same place modulo the period (within what the velocity bound below allows over 0.04 s)
        np.testing.assert_allclose(np.mod(a.state.pos[:, 0] - (L - 0.01), L),
                                   np.mod(b.state.pos[:, 0] - 5.0, L), rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.state.pos[:, 1:], b.state.pos[:, 1:], rtol=0, atol=1e-9)
        # forces differ by k_s × 2e-11 m ≈ 2e-6 N at most on grains of 1.4 g over 0.04 s: dv ≤ 6e-5 m/s
        np.testing.assert_allclose(a.state.vel, b.state.vel, rtol=0, atol=6e-5)
        np.testing.assert_allclose(a.state.omega, b.state.omega, rtol=0, atol=6e-5 / R)
        assert a.state.hist.shape == b.state.hist.shape == (1, 3)
        # the spring is a sum of 2e4 increments v_t dt ≈ 1e-7 m computed from positions whose rounding
        # differs between the twins (|x| ≈ 0.1 vs ≈ 5 m: ulp 1.4e-17 vs 8.9e-16 m): ≤ 2e4 × 8.9e-16 ≈ 2e-11 m
        np.testing.assert_allclose(a.state.hist, b.state.hist, rtol=0, atol=2e-11)
    assert crossed and a.scalars["rebuilds"] > 2                     # it wrapped, through rebuilds
    assert np.abs(a.state.hist).max() > 1e-7                      # a loaded spring, carried over
    assert (a.state.pos[:, 0] >= -0.5 * a.skin).all() and (a.state.pos[:, 0] < L + 0.5 * a.skin).all()


def _gas(beta, mu_pair, mu_base, seed=2, n=150, L=0.12):
    rng = np.random.default_rng(seed)
    g = []
    while len(g) < n:                               # non-overlapping grains in a periodic slab
        p = np.array([rng.uniform(0, L), rng.uniform(0.006, 0.054), rng.uniform(0.006, 0.09)])
        if all(np.linalg.norm(p - q - np.array([L * round((p - q)[0] / L), 0, 0])) > 2.1 * R for q in g):
            g.append(p)
    pos = np.array(g)
    vel = rng.normal(0, 0.3, (n, 3))
    walls = _base(mu_base) + [Wall("y-", (0, 0, 0), (0, 1, 0), mu_base), Wall("y+", (0, 0.06, 0), (0, -1, 0), mu_base)]
    return System(pos, np.full(n, R), density=RHO, kn=KN, ks=KS, beta=beta, mu=mu_pair, walls=walls,
                  gravity=(0.0, 0.0, -9.81), dt=5e-6, skin=0.5 * R, vel=vel, periodic_x=(0.0, L))


def _energy(s):
    st = s.state
    m = st.mass
    ke = 0.5 * (m * (st.vel ** 2).sum(axis=1)).sum() + 0.5 * ((0.4 * m * R * R) * (st.omega ** 2).sum(axis=1)).sum()
    pe = (m * 9.81 * st.pos[:, 2]).sum()
    el = 0.0
    pos, L = st.pos, s.period[1]
    for i, j in zip(st.pair_i, st.pair_j):
        d = pos[j] - pos[i]
        d[0] -= L * math.floor(d[0] / L + 0.5)
        dl = 2 * R - np.linalg.norm(d)
        if dl > 0:
            el += 0.5 * KN * dl * dl
    el += 0.5 * KN * (np.clip(R - pos[:, 2], 0, None) ** 2).sum()
    el += 0.5 * KN * (np.clip(R - pos[:, 1], 0, None) ** 2).sum() + 0.5 * KN * (np.clip(pos[:, 1] - 0.06 + R, 0, None) ** 2).sum()
    return ke + pe + el


def test_momentum_along_x_is_conserved_across_the_seam():
    """Frictionless walls push only along y and z, and pair forces come in equal and opposite
    pairs, across the seam too: the total x momentum stays at its start to round-off while the
    grains collide and cross the seam many times (with friction and damping between grains)."""
    s = _gas(beta=0.3, mu_pair=0.5, mu_base=0.0)
    L = s.period[1]
    p0 = float((s.state.mass * s.state.vel[:, 0]).sum())
    x_unwrapped = s.state.pos[:, 0].copy()
    for _ in range(20):
        x_before = s.state.pos[:, 0].copy()
        s.step(1000)
        x_unwrapped += np.mod(s.state.pos[:, 0] - x_before + L / 2, L) - L / 2
        p = float((s.state.mass * s.state.vel[:, 0]).sum())
        # round-off of summing ~1e-4 N·s momenta over 1e5 contact updates: far below 1e-12 N·s
        assert abs(p - p0) < 1e-12, (p, p0)
    crossed = int(((x_unwrapped < 0) | (x_unwrapped >= L)).sum())
    assert s.scalars["rebuilds"] > 5 and crossed > 10, crossed


def test_energy_is_conserved_without_dissipation_across_the_seam():
    """β = 0, μ = 0 everywhere: kinetic + gravitational + spring energy stays constant to the
    velocity-Verlet error (dt = t_c/43 here, relative error ~1e-4 over the run; 2e-3 allowed),
    whatever the seam does; with dissipation on it only decreases."""
    s = _gas(beta=0.0, mu_pair=0.0, mu_base=0.0)
    e0 = _energy(s)
    for _ in range(10):
        s.step(1000)
        assert abs(_energy(s) - e0) < 2e-3 * abs(e0), (_energy(s), e0)
    d = _gas(beta=0.3, mu_pair=0.5, mu_base=0.3)
    e_prev = _energy(d)
    for _ in range(10):
        d.step(1000)
        e = _energy(d)
        assert e <= e_prev * (1 + 1e-6)
        e_prev = e


# ---------------------------------------------------------------- a case: grains on a conveyor belt
BELT = """
name = "belt"
description = "3 mm spheres on a conveyor belt in a periodic box (geometry.periodic_x)"

[geometry]
kind = "bodies"
domain_lo_m = [0.0, 0.0, -0.005]
domain_hi_m = [0.04, 0.02, 0.05]
periodic_x = true

[[bodies]]
name = "belt"
kind = "plane"
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
friction = 0.5
motion = "translation"
velocity_m_s = [0.5, 0.0, 0.0]
start_time_s = 0.05
ramp_time_s = 0.05

[[bodies]]
name = "front"
kind = "plane"
point_m = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
friction = 0.0

[[bodies]]
name = "rear"
kind = "plane"
point_m = [0.0, 0.02, 0.0]
normal = [0.0, -1.0, 0.0]
friction = 0.0

[material]
grain_density_kg_m3 = 2400.0
porosity = 0.4
d50_m = 0.003
d_min_m = 0.003
d_max_m = 0.003
size_distribution = "uniform_number"

[contact]
contact_time_s = 1.0e-3
restitution_normal = 0.3
restitution_tangential = 0.3
friction_angle_deg = 26.57

[preparation]
dem = "lattice"
lattice_lo_m = [0.0, 0.0005, 0.002]
lattice_hi_m = [0.04, 0.0195, 0.009]
lattice_gap_m = 0.0005
release = "gate"

[output]
timeseries_interval_s = 0.005
snapshot_interval_s = 0.05

[run]
end_time_s = 0.4
seed = 1
solvers = ["dem"]
solver_notes = "the MPM model has no periodic boundaries"

[numerics.dem]
dt_safety = 0.05

[reference]
citation = "test case"
measured = "nothing"
"""


def test_a_periodic_bodies_case_carries_its_grains_across_the_seam(tmp_path, write_case):
    """The belt drags the grains along +x by friction: they travel more than the period (so they
    cross the seam), none is lost at the x ends of the domain box, every snapshot position lies
    within skin/2 of [x0, x0 + L), and the bottom layer reaches the belt's speed."""
    from granbench.cases import load_case
    from granbench.cases.results import read_result
    from granbench.dem import solver
    case = load_case(str(write_case(BELT, "belt.toml")))
    r = read_result(solver.run(case, tmp_path / "belt.h5"))
    L, skin = 0.04, case.numerics.dem.skin_fraction * case.material.d_max_m
    first, last = r.snapshots[0], r.snapshots[-1]
    assert r.completed and float(r.timeseries["mass_lost_kg"][-1]) == 0.0
    assert len(last["mass_kg"]) == len(first["mass_kg"]) > 30
    for snap in r.snapshots:
        x = snap["position_m"][:, 0]
        assert (x >= -0.5 * skin).all() and (x < L + 0.5 * skin).all()
    vx = last["velocity_m_s"][:, 0]
    bottom = last["position_m"][:, 2] < 0.0025
    assert bottom.any() and float(np.median(vx[bottom])) > 0.45       # belt 0.5 m/s
    # travelled: the mean speed after the belt's ramp × 0.3 s ≫ L (the seam was crossed many times)
    assert float(np.mean(vx)) * 0.3 > 2 * L


@pytest.mark.parametrize("edit, key, words", [
    (('kind = "plane"\npoint_m = [0.0, 0.02, 0.0]\nnormal = [0.0, -1.0, 0.0]',
      'kind = "plane"\npoint_m = [0.0, 0.02, 0.0]\nnormal = [0.1, -1.0, 0.0]'), "bodies[2]",
     "needs every body to be a plane whose normal has no x component"),
    (('solvers = ["dem"]', 'solvers = ["dem", "mpm"]'), "geometry.periodic_x", "no periodic boundaries"),
    (("domain_hi_m = [0.04, 0.02, 0.05]", "domain_hi_m = [0.01, 0.02, 0.05]"), "geometry.domain_hi_m",
     "must hold 3 neighbour cells"),
])
def test_periodic_case_errors_name_the_key(write_case, edit, key, words):
    from granbench.cases import load_case
    from granbench.cases.loader import CaseError
    text = BELT.replace(*edit)
    if "mpm" in edit[1]:           # a case that MPM runs has its continuum physics and initial stress
        text = text.replace('release = "gate"', 'release = "gate"\nmpm_stress = "geostatic"')
        text += ("\n[continuum]\nyoungs_modulus_Pa = 2.0e5\npoisson_ratio = 0.3\nfriction_angle_deg = 24.0\n"
                 "dilatancy_angle_deg = 0.0\ncohesion_Pa = 0.0\n")
    if "0.01, 0.02" in edit[1]:
        text = text.replace("lattice_hi_m = [0.04,", "lattice_hi_m = [0.01,")
    with pytest.raises(CaseError) as e:
        load_case(str(write_case(text, "bad.toml")))
    assert key in str(e.value) and words in str(e.value), str(e.value)


def test_a_chute_cannot_be_periodic():
    from granbench.cases import load_case
    from granbench.cases.loader import CaseError
    with pytest.raises(CaseError, match="geometry.periodic_x.*bodies"):
        load_case("chute_40:small", ["geometry.periodic_x=true"])


def test_a_sphere_rolls_down_a_periodic_incline_at_five_sevenths_g_sin_theta(tmp_path, write_case):
    """geometry.inclination_deg tilts gravity in a periodic bodies case: one sphere on the plane
    z = 0 (μ = 0.5 ≥ (2/7) tan θ, so it rolls without slipping) accelerates at a = (5/7) g sin θ
    (solid sphere: m a = m g sin θ − F, F r = (2/5) m r² a / r), through many crossings of the seam.
    The model's torque arm is the radius r whatever the overlap, so once the tangential spring
    carries the steady friction force F = (2/7) m g sin θ the motion is exactly this uniform
    acceleration (measured: 3e-13 relative); 1e-6 allows for the settling transient's tail in the
    fit window (t ≥ 0.2 s, snapshot velocities every 0.02 s)."""
    from granbench.cases import load_case
    from granbench.cases.derived import G
    from granbench.cases.results import read_result
    from granbench.dem import solver
    theta = 20.0
    text = (BELT.replace("periodic_x = true", f"periodic_x = true\ninclination_deg = {theta}")
            .replace('motion = "translation"\nvelocity_m_s = [0.5, 0.0, 0.0]\nstart_time_s = 0.05\nramp_time_s = 0.05\n', "")
            .replace("lattice_lo_m = [0.0, 0.0005, 0.002]", "lattice_lo_m = [0.019, 0.0085, 0.0016]")
            .replace("lattice_hi_m = [0.04, 0.0195, 0.009]", "lattice_hi_m = [0.0225, 0.0116, 0.0047]")
            .replace("snapshot_interval_s = 0.05", "snapshot_interval_s = 0.02")
            .replace("end_time_s = 0.4", "end_time_s = 0.5"))
    case = load_case(str(write_case(text, "incline.toml")))
    assert np.allclose(case.geometry.gravity, G * np.array([math.sin(math.radians(theta)), 0, -math.cos(math.radians(theta))]))
    r = read_result(solver.run(case, tmp_path / "incline.h5"))
    assert len(r.snapshots[0]["mass_kg"]) == 1
    t = np.array([s.time_s for s in r.snapshots])
    vx = np.array([s["velocity_m_s"][0, 0] for s in r.snapshots])
    sel = t >= 0.2
    a = np.polyfit(t[sel], vx[sel], 1)[0]
    want = 5.0 / 7.0 * G * math.sin(math.radians(theta))
    assert a == pytest.approx(want, rel=1e-6), (a, want)
    x = np.array([s["position_m"][0, 0] for s in r.snapshots])
    assert float(vx[-1]) * 0.5 / 2 > 2 * 0.04 and (x >= -0.001).all() and (x < 0.041).all()   # many crossings


def test_inclination_in_a_bodies_case_needs_periodic_x(write_case):
    from granbench.cases import load_case
    from granbench.cases.loader import CaseError
    text = BELT.replace("periodic_x = true", "inclination_deg = 20.0")
    with pytest.raises(CaseError, match="geometry.inclination_deg.*needs geometry.periodic_x = true"):
        load_case(str(write_case(text, "tilt.toml")))
