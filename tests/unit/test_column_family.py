"""The column-collapse family (compare/column_family.py, issue 15 item 3): deposit measures on
synthetic deposits whose runout and height are known exactly, the threshold sensitivity, the rest
criterion, the power-law fit and its uncertainty, the case file and the sweep's --family flag.

Synthetic deposits are columns of point masses on a lattice of spacing δ = Δx/50 with the lattice
points at the midpoints of δ-cells: the bin average of a profile that is linear over a bin is then
exactly its value at the bin centre (the midpoint rule is exact for linear functions), so a runout
whose threshold crossing lies between the centres of two fully covered bins is recovered to
round-off (tolerance 1e-9 m), and a crossing in the last, partly covered bin to within Δx/2 (the
stated resolution of the piecewise-linear reading).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench.cases.loader import load_case
from granbench.cases.results import Result, Snapshot
from granbench.compare import column_family as CF

RHO, W = 1500.0, 0.02          # bulk density kg/m³, channel width m of the synthetic deposits


def lattice_deposit(h_fn, x_end, dx):
    """Point masses (x, m) carrying the thickness profile h_fn(x) for 0 ≤ x ≤ x_end (see module doc)."""
    d = dx / 50
    x = (np.arange(int(round(x_end / d))) + 0.5) * d
    return x, RHO * W * d * h_fn(x)


def edges(L=1.0, dx=0.01):
    return dx * np.arange(int(round(L / dx)) + 1)


# ------------------------------------------------------------------ profile, runout, height
def test_triangle_runout_and_height_are_recovered():
    H, X, dx = 0.1, 0.4, 0.01
    x, m = lattice_deposit(lambda x: H * (1 - x / X), X, dx)
    c, h = CF.thickness_profile(x, m, edges(dx=dx), RHO, W)
    assert abs(h.sum() * RHO * W * dx - m.sum()) < 1e-12 * m.sum()          # mass conserved
    for tau in (0.02, 0.05, 0.10, 0.30):            # crossings between two full bins: exact
        L, end = CF.runout_from_profile(c, h, tau * H)
        assert not end
        assert L == pytest.approx(X * (1 - tau), abs=1e-9), tau
    L, _ = CF.runout_from_profile(c, h, 0.01 * H)    # in the last, partly covered bin: ≤ Δx/2
    assert abs(L - X * 0.99) <= dx / 2
    # the maximum of the binned profile: the first bin's average, H(1 − Δx/(2X)) exactly
    assert h.max() == pytest.approx(H * (1 - dx / (2 * X)), rel=1e-12)
    # the top profile of points standing at z = h(x): its maximum is the first point's, H(1 − δ/(2X))
    top = CF.top_profile(x, H * (1 - x / X), edges(dx=dx))
    assert top.max() == pytest.approx(H * (1 - dx / 100 / X), rel=1e-12)
    assert CF.top_profile(x, H * (1 - x / X), edges(dx=dx), 0.002).max() == pytest.approx(top.max() + 0.002)
    assert top[int(X / dx):].max() == 0.0                                    # empty bins read 0


def test_trapezoid_height_runout_and_threshold_sensitivity():
    H, x1, X, dx, L0 = 0.05, 0.1, 0.3, 0.01, 0.05
    prof = lambda x: np.where(x < x1, H, H * (X - x) / (X - x1))  # noqa: E731
    x, m = lattice_deposit(prof, X, dx)
    c, h = CF.thickness_profile(x, m, edges(dx=dx), RHO, W)
    assert h.max() == pytest.approx(H, rel=1e-12)
    sens = CF.threshold_sensitivity(c, h, L0, (0.02, 0.05, 0.10, 0.5))
    for tau, v in sens.items():                      # L(τ) = X − (X − x1) τ L0 / H
        expected = X - (X - x1) * tau * L0 / H
        if tau == 0.02:                              # crossing 0.296 m: in the last bin, ≤ Δx/2
            assert abs(v * L0 + L0 - expected) <= dx / 2
        else:                                        # between two full bins: exact
            assert v == pytest.approx((expected - L0) / L0, abs=1e-8), tau
    # the sensitivity is real: a lower threshold reads a longer runout
    vals = [sens[t] for t in sorted(sens)]
    assert all(a > b for a, b in zip(vals, vals[1:]))


def test_runout_flags_a_deposit_at_the_chute_end_and_an_empty_profile():
    c = np.array([0.005, 0.015, 0.025])
    L, end = CF.runout_from_profile(c, np.array([0.1, 0.1, 0.1]), 0.01)
    assert end and L == pytest.approx(0.025)
    L, end = CF.runout_from_profile(c, np.zeros(3), 0.01)
    assert math.isnan(L) and not end


def test_spreading_kernels_conserve_mass_and_match_a_slow_twin():
    # sphere CDF against the numerical integral of the slice area π(r² − u²), r = 1
    u = np.linspace(-1, 1, 2001)
    slow = np.cumsum(np.pi * (1 - u ** 2)) * (u[1] - u[0]) / (4 / 3 * np.pi)
    assert np.max(np.abs(CF._cdf(u, "sphere") - slow)) < 2e-3          # Riemann sum error ~ du
    rng = np.random.default_rng(3)
    x = rng.uniform(0.1, 0.9, 500)
    r = rng.uniform(0.002, 0.003, 500)
    m = rng.uniform(1e-4, 2e-4, 500)
    for kind in ("sphere", "uniform"):
        c, h = CF.thickness_profile(x, m, edges(dx=0.005), RHO, W, r, kind)
        assert h.sum() * RHO * W * 0.005 == pytest.approx(m.sum(), rel=1e-12)
    # one grain straddling an edge: half its mass on each side
    c, h = CF.thickness_profile([0.01], [1.0], np.array([0.0, 0.01, 0.02]), 1.0, 1.0, [0.003], "sphere")
    assert h[0] == pytest.approx(h[1])


# ------------------------------------------------------------------ rest criterion
def test_rest_criterion():
    """KE/M = e0 exp(−t/τ): below the threshold from τ ln(e0/threshold) on (to one output)."""
    t = np.arange(0, 1.0 + 1e-9, 0.005)
    e0, tau = 1.0, 0.05
    ke = e0 * np.exp(-t / tau) * 2.0              # mass 2 kg → KE/M = e0 exp(−t/τ)
    s = CF.rest_state(t, ke, 2.0)
    assert s["at_rest"]
    t_cross = tau * math.log(e0 / CF.REST_KE_J_KG)  # below the threshold from this time on
    assert t_cross < s["rest_since_s"] <= t_cross + 0.005
    assert s["ke_last_max_J_kg"] == pytest.approx(e0 * math.exp(-t[-CF.REST_N_OUTPUTS] / tau))
    bump = ke.copy()
    bump[-5] = 2.0 * 10 * CF.REST_KE_J_KG           # one output of the last N above: not at rest
    s = CF.rest_state(t, bump, 2.0)
    assert not s["at_rest"] and s["ke_last_max_J_kg"] == pytest.approx(10 * CF.REST_KE_J_KG)
    slow = 2.0 * 1e-3 * np.ones_like(t)             # never stops
    s = CF.rest_state(t, slow, 2.0)
    assert not s["at_rest"] and math.isnan(s["rest_since_s"])
    assert not CF.rest_state(t[:5], ke[:5], 2.0)["at_rest"]   # fewer outputs than N


# ------------------------------------------------------------------ power-law fit
def test_power_law_fit_recovers_known_law_within_its_uncertainty():
    rng = np.random.default_rng(12)
    c, n, sig = 1.9, 2.0 / 3.0, 0.05
    a = np.geomspace(0.5, 8, 12)
    exact = CF.fit_power_law(a, c * a ** n)
    assert exact.c == pytest.approx(c, rel=1e-12) and exact.n == pytest.approx(n, rel=1e-12)
    assert exact.se_n < 1e-10
    law = CF.fit_power_law(a, c * a ** n * np.exp(rng.normal(0, sig, a.size)))
    assert abs(law.n - n) < 3 * law.se_n and abs(law.c - c) < 3 * law.se_c
    assert 0 < law.se_n < 0.1
    # the stated 1-se uncertainty is calibrated: ±1 se covers the true n in ≈ 68 % of 400 data sets
    # (binomial sd 2.3 %; the t-distribution with 10 dof gives 66 %: accept 58–76 %)
    hits_n = hits_c = 0
    for _ in range(400):
        f = CF.fit_power_law(a, c * a ** n * np.exp(rng.normal(0, sig, a.size)))
        hits_n += abs(f.n - n) <= f.se_n
        hits_c += abs(f.c - c) <= f.se_c
    assert 0.58 < hits_n / 400 < 0.76
    assert 0.58 < hits_c / 400 < 0.76
    lo, hi = law.band([1.0, 4.0])
    assert np.all(lo < law.predict([1.0, 4.0])) and np.all(law.predict([1.0, 4.0]) < hi)
    with pytest.raises(ValueError, match="≥ 3 points"):
        CF.fit_power_law([1, 2], [1, 2])


# ------------------------------------------------------------------ a run and the family
def _fake_result(case, H, run_len, solver="dem", at_rest=True, name="x.h5"):
    """A Result with a flat column (t = 0) and a trapezoid deposit (end) of point masses."""
    L0 = case.geometry.gate_x_m
    rho = case.material.bulk_density_kg_m3
    Wc = case.geometry.chute_width_m
    dx = CF.bin_width(case)
    d = dx / 50

    def snap(prof, x_end, t):
        x = (np.arange(int(round(x_end / d))) + 0.5) * d
        m = rho * Wc * d * prof(x)
        pos = np.column_stack([x, np.zeros_like(x), prof(x)])     # each point at the top of its column
        return Snapshot(t, {"position_m": pos, "mass_kg": m, "velocity_m_s": np.zeros_like(pos)})

    Hf = 0.5 * H
    s0 = snap(lambda x: np.full_like(x, H), L0, 0.0)
    # final: plateau Hf up to L0/2, then linear to 0 at run_len (same mass not needed here)
    s1 = snap(lambda x: np.where(x < L0 / 2, Hf, Hf * (run_len - x) / (run_len - L0 / 2)), run_len, 1.0)
    t = np.arange(0, 1.0 + 1e-9, 0.005)
    M = float(s1["mass_kg"].sum())
    ke = M * (np.exp(-t / 0.05) if at_rest else np.full_like(t, 1e-2))
    attrs = {"solver": solver, "completed": True, "channel_width_m": Wc, "case_label": case.label,
             "solver_version": "test"}
    ts = {"time_s": t, "kinetic_energy_J": ke, "mass_lost_kg": np.zeros_like(t)}
    from pathlib import Path
    return Result(path=Path(name), attrs=attrs, case=case, numerics={}, extra={}, timeseries=ts,
                  snapshots=(s0, s1))


def test_measure_run_on_a_synthetic_result():
    case = load_case("column_slot")
    L0, H = case.geometry.gate_x_m, case.geometry.sample_height_m
    run_len = 4.0 * L0
    r = CF.measure_run(_fake_result(case, H, run_len))
    assert r.a == pytest.approx(2.0)
    assert r.H0_measured_m == pytest.approx(H, rel=1e-12)
    assert r.height_norm == pytest.approx(0.5 * H / L0, rel=1e-12)
    # threshold 5 % L0 on the linear part: x = run_len − (run_len − L0/2) τ L0 / Hf
    Hf = 0.5 * H
    exp = run_len - (run_len - L0 / 2) * CF.DEFAULT_THRESHOLD * L0 / Hf
    assert r.runout_m == pytest.approx(exp, abs=1e-9)
    assert r.runout_norm == pytest.approx((exp - L0) / L0, abs=1e-8)
    assert r.at_rest and r.usable and not r.flags
    moving = CF.measure_run(_fake_result(case, H, run_len, at_rest=False))
    assert not moving.at_rest and not moving.usable and "NOT AT REST" in moving.flags[0]
    # grains spinning in place (rotational KE) do not move the deposit: reported, not part of the criterion
    spin = _fake_result(case, H, run_len)
    M = float(spin.snapshots[-1]["mass_kg"].sum())
    spin.timeseries["kinetic_energy_rot_J"] = np.full_like(spin.timeseries["time_s"], 5e-5 * M)
    rs = CF.measure_run(spin)
    assert rs.at_rest and rs.rest["ke_rot_last_max_J_kg"] == pytest.approx(5e-5)


def test_family_fits_and_page(tmp_path):
    """A synthetic family whose runout follows (L∞ − L0)/L0 = 1.5 a^0.7 exactly: the fit finds it;
    a run not at rest is flagged and left out; the page, figures (≥ 9 pt text) and CSVs are written."""
    from granbench.compare.report import small_texts
    base = load_case("column_slot")
    L0 = base.geometry.gate_x_m
    results = []
    for k, a in enumerate((0.5, 1, 2, 4, 8)):
        case = load_case("column_slot", [f"geometry.sample_height_m={a * L0:g}"])
        for solver in ("dem", "mpm"):
            run_len = L0 * (1 + 1.5 * a ** 0.7)
            # the profile's runout at 5 % L0 should equal run_len: extend the linear part to match
            Hf = 0.5 * a * L0
            tau = CF.DEFAULT_THRESHOLD * L0
            x_zero = (run_len - L0 / 2 * tau / Hf) / (1 - tau / Hf)
            results.append(_fake_result(case, a * L0, x_zero, solver, at_rest=not (solver == "mpm" and a == 8),
                                        name=f"{solver}-{k}.h5"))
    runs = [CF.measure_run(r) for r in results]
    fits = {(f["solver"], f["range"]): f for f in CF.family_fits(runs, "runout")}
    dem = fits[("dem", "all a")]["law"]
    # the tall columns' crossings lie in the last, partly covered bin (≤ Δx/2 = 0.06 L0 on runouts of
    # 1.5–6 L0, i.e. ≤ 4 % in ln y): n within 0.01, c within 2 %; the bias-free fit itself is exact above
    assert dem.n == pytest.approx(0.7, abs=0.01) and dem.c == pytest.approx(1.5, rel=0.02)
    assert dem.n != pytest.approx(0.65, abs=0.02)    # and it can tell a^0.7 from the published 0.65
    assert fits[("mpm", "all a")]["points"] == 4                 # the moving a = 8 run is out
    h = {f["solver"]: f["law"] for f in CF.family_fits(runs, "height") if f["range"] == "all a"}
    assert h["dem"].n == pytest.approx(1.0, abs=1e-9) and h["dem"].c == pytest.approx(0.5, rel=1e-9)
    for fig in (CF.laws_figure(runs), CF.profiles_figure(runs)):
        assert small_texts(fig) == []
    page = CF.build_family_report(results, tmp_path / "fam")
    for f in ("report.html", "report.md", "fig_laws.png", "fig_laws.svg", "fig_profiles.png", "runs.csv",
              "fits.csv"):
        assert (tmp_path / "fam" / f).is_file(), f
    md = (tmp_path / "fam" / "report.md").read_text()
    assert "NOT AT REST" in md and "Balmforth" in md and page.name == "report.html"


def test_not_a_column_collapse_is_refused():
    assert CF.column_case_error(load_case("column_slot")) is None
    why = CF.column_case_error(load_case("chute_40:small"))
    assert "inclination_deg = 40" in why and "retaining_wall" in why
    r = _fake_result(load_case("column_slot"), 0.15, 0.3)
    bad = Result(path=r.path, attrs=r.attrs, case=load_case("chute_40:small"), numerics={}, extra={},
                 timeseries=r.timeseries, snapshots=r.snapshots)
    with pytest.raises(CF.NotAColumnCollapse, match="not a column collapse"):
        CF.measure_run(bad)


# ------------------------------------------------------------------ the case and the CLI
def test_case_file_and_the_swept_aspect_ratio():
    from granbench.cases.runner import sweep
    c = load_case("column_slot")
    g, m = c.geometry, c.material
    assert g.inclination_deg == 0 and not g.retaining_wall and c.preparation.release == "gate"
    assert g.gate_x_m / m.d50_m >= 15                      # L0 spans ≥ 15 grains
    assert 3.5 <= g.chute_width_m / m.d50_m <= 5           # a slot a few grains wide
    assert m.d_max_m / m.d_min_m == pytest.approx(1.5)
    assert c.contact.rolling_model == "elastic_plastic" and 0.05 <= c.contact.rolling_friction <= 0.1
    assert c.numerics.mpm.dim == 2 and c.numerics.mpm.cell_size_m == pytest.approx(m.d50_m)
    assert c.continuum.friction_angle_deg == c.contact.friction_angle_deg
    heights = [0.5, 1, 2, 4, 8]
    grid = sweep.parse_grid(["geometry.sample_height_m=" + ",".join(f"{a * g.gate_x_m:g}" for a in heights)])
    points = sweep.expand(grid)
    assert sweep.validate("column_slot", points) == []
    for a, p in zip(heights, points):
        cp = load_case("column_slot", p.overrides)
        assert cp.geometry.sample_height_m / cp.geometry.gate_x_m == pytest.approx(a)
    # long enough for the a = 8 runout of the 2-D law ΔL/L0 ≈ 1.9 a^(2/3) (with 30 % to spare)
    assert g.chute_length_m >= 1.3 * g.gate_x_m * (1 + 1.9 * 8 ** (2 / 3))


def test_sweep_family_flag_bad_arguments(capsys):
    from granbench.cli import sweep as cli
    rc = cli.main(["chute_40:small", "--grid", "geometry.sample_height_m=0.1,0.12", "--family", "column",
                   "--dry-run"])
    err = capsys.readouterr().err
    assert rc == 2 and "not a column collapse" in err and "inclination_deg = 40" in err
    rc = cli.main(["column_slot", "--grid", "contact.damping_ratio=0.1,0.2", "--family", "column", "--dry-run"])
    err = capsys.readouterr().err
    assert rc == 2 and "does not vary a = H0/L0" in err
    with pytest.raises(SystemExit) as e:
        cli.main(["column_slot", "--grid", "geometry.sample_height_m=0.1", "--family", "drum"])
    assert e.value.code == 2
    rc = cli.main(["column_slot", "--grid", "geometry.sample_height_m=0.0375,0.075", "--family", "column",
                   "--dry-run", "--results", "/nonexistent-granbench-test"])
    assert rc == 0                                   # a valid family: the dry run lists it, runs nothing
