"""Derived quantities against hand-computed numbers (Table 1 of the seed)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granbench.cases import derived as d
from granbench.cases import load_case

RHO_S, D50, KN, BETA = 2650.0, 0.0141, 400e3, 0.3
M50 = RHO_S * math.pi / 6 * D50 ** 3  # 3.8896e-3 kg by hand


def test_masses():
    assert d.bulk_density(2650, 0.48) == pytest.approx(1378.0)
    assert d.sphere_mass(D50, RHO_S) == pytest.approx(3.8896e-3, rel=1e-4)
    assert d.effective_mass(M50, M50) == pytest.approx(M50 / 2)
    assert d.effective_mass(M50) == M50
    lo, hi = d.particle_mass_range(0.0094, 0.0188, RHO_S)
    assert hi / lo == pytest.approx(8.0)


def test_particle_count_full_and_small():
    # ⟨d³⟩ uniform by number in [9.4, 18.8] mm = (18.8⁴ − 9.4⁴)/(4·9.4) mm³ = 3114.8 mm³
    assert d.mean_cubed_diameter(0.0094, 0.0188, "uniform_number") == pytest.approx(3114.8e-9, rel=1e-4)
    assert d.estimated_particle_count(0.25 ** 3, 0.48, 0.0094, 0.0188, "uniform_number") == pytest.approx(4982, abs=2)
    assert d.estimated_particle_count(0.15 ** 3, 0.48, 0.0094, 0.0188, "uniform_number") == pytest.approx(1076, abs=2)
    # uniform by volume puts more grains at the fine end: smaller ⟨d³⟩
    assert d.mean_cubed_diameter(0.0094, 0.0188, "uniform_volume") < d.mean_cubed_diameter(0.0094, 0.0188, "uniform_number")


def test_restitution_both_conventions():
    assert d.restitution_overlap(0.3) == pytest.approx(0.372, abs=5e-4)
    assert d.restitution_clamped(0.3) == pytest.approx(0.450, abs=2e-3)
    assert d.restitution_clamped(0.0) == 1.0 and d.restitution_overlap(0.0) == 1.0
    for beta in (0.05, 0.3, 0.6, 0.8):
        assert d.damping_ratio_from_restitution(d.restitution_overlap(beta)) == pytest.approx(beta, rel=1e-10)
        assert d.damping_ratio_from_restitution(d.restitution_clamped(beta), clamped=True) == pytest.approx(beta, rel=1e-8)


def _integrate_contact(beta, clamp):
    """Slow twin: integrate m δ̈ = −(k δ + c δ̇) (clamped at ≥ 0 if asked) until the contact ends."""
    m, k, v0 = M50 / 2, KN, 1.0
    c = d.dashpot_coefficient(beta, m, k)

    def rhs(t, y):
        f = k * y[0] + c * y[1]
        if clamp:
            f = max(f, 0.0)
        return [y[1], -f / m]

    ev = (lambda t, y: k * y[0] + c * y[1]) if clamp else (lambda t, y: y[0])
    ev.terminal, ev.direction = True, -1
    sol = solve_ivp(rhs, (0, 1e-2), [0.0, v0], events=ev, rtol=1e-11, atol=1e-14, first_step=1e-9)
    return sol.t_events[0][0], abs(sol.y_events[0][0][1]) / v0


@pytest.mark.parametrize("beta", [0.1, 0.3, 0.5])
def test_closed_forms_against_ode(beta):
    """Tolerance 1e-6: the ODE integrator runs at rtol 1e-11, events located to ~1e-10 relative."""
    m = M50 / 2
    t_o, e_o = _integrate_contact(beta, clamp=False)
    assert t_o == pytest.approx(d.contact_duration(KN, m, beta), rel=1e-6)
    assert e_o == pytest.approx(d.restitution_overlap(beta), rel=1e-6)
    t_c, e_c = _integrate_contact(beta, clamp=True)
    assert t_c == pytest.approx(d.contact_duration_clamped(KN, m, beta), rel=1e-6)
    assert e_c == pytest.approx(d.restitution_clamped(beta), rel=1e-6)


def test_contact_duration_seed_numbers():
    c = d.dashpot_coefficient(BETA, M50 / 2, KN)
    assert c == pytest.approx(2 * 0.3 * math.sqrt(M50 / 2 * KN))
    assert d.contact_duration(KN, M50 / 2, BETA) == pytest.approx(2.30e-4, rel=5e-3)
    # formula as written: π / √(k/m − (c/2m)²)
    m = M50 / 2
    assert d.contact_duration(KN, m, BETA) == pytest.approx(math.pi / math.sqrt(KN / m - (c / (2 * m)) ** 2))
    assert d.contact_duration(KN, M50, BETA) == pytest.approx(2.30e-4 * math.sqrt(2), rel=5e-3)


def test_dem_time_step_and_refusal():
    case = load_case("chute_40")
    dt, reason, bound = d.dem_time_step(case.material, case.contact, 0.05)
    assert "particle-particle normal" in reason
    assert dt == pytest.approx(0.05 * d.contact_duration(KN, d.sphere_mass(0.0094, RHO_S) / 2, BETA))
    assert dt < bound
    with pytest.raises(ValueError, match="exceeds the stability bound"):
        d.dem_time_step(case.material, case.contact, 0.05, dt_explicit=2 * bound)
    # stability bound of an undamped spring is 2/ω0
    assert d.dem_critical_dt(KN, 1e-3, 0.0) == pytest.approx(2 / math.sqrt(KN / 1e-3))


def test_dem_critical_dt_is_the_verlet_limit():
    """Slow twin: velocity Verlet on a damped oscillator stays bounded just below the bound and not above."""
    k, m, beta = KN, 1e-3, 0.3
    c = d.dashpot_coefficient(beta, m, k)
    bound = d.dem_critical_dt(k, m, beta)

    def amplitude(dt, n=4000):
        x, v = 1e-3, 0.0
        a = -(k * x + c * v) / m
        for _ in range(n):
            vh = v + 0.5 * dt * a
            x = x + dt * vh
            a = -(k * x + c * vh) / m  # dashpot on the half-step velocity, as the solver does
            v = vh + 0.5 * dt * a
            if abs(x) > 1.0:  # diverged
                return math.inf
        return abs(x)
    assert amplitude(0.9 * bound) < 1e-3
    assert amplitude(1.2 * bound) > 1.0


def test_continuum_moduli_seed():
    E, nu, rho = 50e3, 0.25, 1378.0
    assert d.bulk_modulus(E, nu) == pytest.approx(33333.33, rel=1e-6)
    assert d.shear_modulus(E, nu) == pytest.approx(20000.0)
    M = d.constrained_modulus(E, nu)
    assert M == pytest.approx(d.bulk_modulus(E, nu) + 4 / 3 * d.shear_modulus(E, nu))
    assert M == pytest.approx(60000.0)
    assert d.p_wave_speed(M, rho) == pytest.approx(6.6, abs=0.01)
    assert d.mpm_cfl_dt(0.01, 6.6, 3.4, 0.5) == pytest.approx(0.5 * 0.01 / 10.0)


def test_earth_pressure_coefficients():
    phi = math.radians(30)
    assert d.k0_jaky(phi) == pytest.approx(0.5)
    assert d.rankine_ka(phi) == pytest.approx(1 / 3)
    assert d.rankine_kp(phi) == pytest.approx(3.0)
    assert d.k0_elastic(0.25) == pytest.approx(1 / 3)
    assert d.mc_triaxial_stress_ratio(phi) == pytest.approx(1.2)


def test_incline_accelerations():
    t = math.radians(40)
    assert d.sliding_acceleration(t, 0.466) == pytest.approx(9.81 * (math.sin(t) - 0.466 * math.cos(t)))
    assert d.sliding_acceleration(math.radians(20), 0.466) == 0.0  # μ > tan θ: stays put
    assert d.rolling_acceleration(t, 0.466) == pytest.approx(5 / 7 * 9.81 * math.sin(t))
    assert d.rolling_acceleration(t, 0.1) == pytest.approx(9.81 * (math.sin(t) - 0.1 * math.cos(t)))
    assert d.slip_time_on_flat(1.0, 0.5) == pytest.approx(2 / (7 * 0.5 * 9.81))


def test_summary_lists_the_issue_numbers():
    s = d.summary(load_case("chute_40"))
    assert s["restitution (until overlap vanishes)"][0] == pytest.approx(0.372, abs=5e-4)
    assert s["MPM wave speed c_p"][0] == pytest.approx(6.6, abs=0.01)
    assert np.isfinite(s["DEM dt"][0])


# ------------------------------------------------------------------ memory estimate (issue 12, item 6)
@pytest.mark.parametrize("spec, sets", [
    ("chute_40:small", []), ("impact_block:small", []), ("column_collapse", []), ("bounce", []),
    ("chute_40:small", ["numerics.mpm.dim=3", "numerics.mpm.cell_size_m=0.02"]),
    ("chute_30", ["numerics.mpm.particles_per_cell=3", "numerics.mpm.slice_width_m=0.01"]),
])
def test_mpm_point_and_node_counts_are_the_models(spec, sets):
    """The estimate counts what mpm/solver.py builds: fill_box's points and MpmSim's nodes."""
    from granbench.mpm.sim import fill_box
    from granbench.mpm.solver import _geometry
    case = load_case(spec, sets)
    dim, dx, width, lo, hi, box = _geometry(case)
    x, _ = fill_box(box[0], box[1], dx, case.numerics.mpm.particles_per_cell, thickness=width, dim=dim)
    nn = np.ceil((np.asarray(hi) - np.asarray(lo)) / dx).astype(int) + 2 * 3 + 1   # MpmSim, pad = 3
    assert d.mpm_point_and_node_counts(case) == (len(x), int(np.prod(nn)))
    est = d.mpm_memory_estimate(case)
    floats = 2 * dim + 2 * dim * dim + 4                                          # mpm.kernels.layout(dim)["n"]
    from granbench.mpm.kernels import layout, n_grid_cols
    assert layout(dim)["n"] == floats
    assert est["grid"] == est["nodes"] * n_grid_cols(dim) * 8
    assert est["total"] == pytest.approx(sum(est[k] for k in ("state", "grid", "snapshots", "timeseries", "base")))


def test_dem_grain_count_is_what_the_packing_draws():
    """granbench.dem.packing.draw_diameters draws to the sample mass: its count matches the estimate."""
    from granbench.dem.packing import draw_diameters
    case = load_case("chute_40:small")
    m, g = case.material, case.geometry
    target = m.bulk_density_kg_m3 * g.sample_volume_m3
    for seed in (1, 2, 3):
        dd = draw_diameters(np.random.default_rng(seed), target, m.d_min_m, m.d_max_m, m.size_distribution,
                            m.grain_density_kg_m3)
        assert len(dd) == pytest.approx(d.dem_grain_count(case), rel=0.05)
    assert d.dem_grain_count(load_case("bounce")) == 2


def test_dem_bytes_per_grain_against_system_nbytes():
    """The per-grain and per-pair figures reproduce dem.system.System.nbytes() of a small bed."""
    from granbench.dem.system import System, box_walls
    rng = np.random.default_rng(11)
    n = 300
    g = np.arange(7) * 0.02 + 0.012
    pos = np.array([(x, y, z) for z in g for y in g for x in g])[:n] + rng.uniform(-3e-3, 3e-3, (n, 3))
    walls = box_walls((0, 0, 0), (0.15, 0.15, 1), 0.466, 0.268)
    s = System(pos, rng.uniform(0.0047, 0.0094, n), density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=1.3,
               walls=walls, gravity=(0, 0, -9.81), dt=6e-6, skin=0.0038, nchunk=16)
    s.step(5)
    pairs = s.state.pair_i.shape[0]
    # the solver's own per-grain arrays (true mass, volume, id: 24 B) are not in System.nbytes
    predicted = n * (d.DEM_GRAIN_BYTES - 24 + d.DEM_WALL_SPRING_BYTES * len(walls)) + pairs * d.DEM_PAIR_BYTES
    assert s.nbytes() == pytest.approx(predicted, rel=0.05)


def test_memory_estimate_scales_and_names_its_parts():
    small = d.dem_memory_estimate(load_case("chute_40:small"))
    big = d.dem_memory_estimate(load_case("chute_40:small", ["geometry.sample_height_m=0.3"]))
    assert big["grains"] == pytest.approx(2 * small["grains"], rel=0.01)
    assert big["state"] == pytest.approx(2 * small["state"], rel=0.01)
    line = d.describe_memory(small)
    assert line.startswith(f"{small['total'] / 1e9:.3g} GB (1,076 grains: state ")
    assert "snapshots" in line and "pairs" in line
    with pytest.raises(ValueError):
        d.memory_estimate(load_case("chute_40:small"), "lbm")
