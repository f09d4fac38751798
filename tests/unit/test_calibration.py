"""μ(I) calibration (issue 14, item 4): the coarse-graining kernels against analytic values and a
Monte Carlo twin, the fit, the Bagnold profile, the rough-base lattice, the variant writing and the
command's errors; one short real DEM periodic flow through the runner (cached on the second call)."""

import math
import os
import stat
import tomllib
from pathlib import Path

import numpy as np
import pytest

from granbench.cases.loader import CaseError, load_case
from granbench.compare import calibration as C

ROOT = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------- sphere–slab volumes
def test_slab_volume_against_the_analytic_caps_and_the_whole_sphere():
    r, zc = 0.01, 0.0
    whole = 4.0 / 3.0 * math.pi * r ** 3
    v = C.slab_volume([zc], [r], np.array([-1.0, -r, 0.0, 0.5 * r]), np.array([1.0, r, 1.0, 1.0]))[0]
    # whole sphere; whole sphere (slab = its extent); upper half; the cap of height r/2: π h²(3r − h)/3
    np.testing.assert_allclose(v, [whole, whole, 0.5 * whole, math.pi * (0.5 * r) ** 2 * (2.5 * r) / 3.0],
                               rtol=1e-14)
    # bins that tile the line partition the volume: the sum over bins is the sphere's volume exactly
    rng = np.random.default_rng(1)
    zs, rs = rng.uniform(0.0, 0.1, 50), rng.uniform(0.003, 0.009, 50)
    edges = np.linspace(-0.02, 0.12, 71)
    tot = C.slab_volume(zs, rs, edges[:-1], edges[1:]).sum(axis=1)
    np.testing.assert_allclose(tot, 4.0 / 3.0 * math.pi * rs ** 3, rtol=1e-12)


def test_slab_volume_against_a_monte_carlo_twin():
    """Points uniform in the sphere: the fraction between the planes estimates V_slab/V with a
    binomial standard deviation √(p(1−p)/N) ≤ 0.5/√N = 0.0011 at N = 2e5; 5 sd allowed."""
    rng = np.random.default_rng(7)
    r, zc, N = 0.007, 0.0123, 200_000
    p = rng.normal(size=(N, 3))
    p *= (r * rng.random(N) ** (1.0 / 3.0) / np.linalg.norm(p, axis=1))[:, None]
    z = zc + p[:, 2]
    for lo, hi in [(0.01, 0.014), (0.0, 0.0123), (0.016, 0.03), (0.0075, 0.0095)]:
        mc = np.mean((z >= lo) & (z < hi))
        exact = C.slab_volume([zc], [r], lo, hi)[0, 0] / (4.0 / 3.0 * math.pi * r ** 3)
        assert abs(mc - exact) < 5 * 0.5 / math.sqrt(N), (lo, hi, mc, exact)


def test_profiles_of_a_simple_cubic_stack_are_the_hand_computed_ones():
    """A simple cubic stack of spheres (radius r, spacing 2r in x, y, z) filling L × W: every layer
    is a cube of side 2r per sphere, so a bin [2rk, 2r(k+1)] — and each of its halves — holds solid
    fraction π/6; the layer k moves at v_x = a z_k, so the mass-weighted u of its bins is a z_k.
    Two snapshots with velocities a and 3a average to 2a z_k."""
    r, nx, ny, nz = 0.005, 6, 4, 5
    L, W = nx * 2 * r, ny * 2 * r
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    z = r + 2 * r * g[:, 2]
    rad = np.full(len(z), r)
    a = 3.0
    edges = np.arange(0.0, 2 * r * nz + 1e-12, r)           # half-layer bins
    phi, u = C.profiles([(z, rad, a * z), (z, rad, 3 * a * z)], edges, L * W)
    np.testing.assert_allclose(phi, math.pi / 6.0, rtol=1e-12)
    zk = r + 2 * r * (np.arange(len(edges) - 1) // 2)       # the centre of the layer each bin cuts
    np.testing.assert_allclose(u, 2 * a * zk, rtol=1e-12)


def test_pressure_of_a_uniform_layer_is_the_hydrostatic_weight():
    """φ = φ0 on [0, H] and 0 above: p(z) = ρs g cos θ φ0 (H − z) at the bin centres, exactly (the
    midpoint rule is exact for a piecewise constant φ)."""
    dz, H, phi0, rho, gn = 0.002, 0.1, 0.55, 2650.0, 9.81 * math.cos(0.4)
    edges = np.arange(0.0, 0.13 + 1e-12, dz)
    zc = 0.5 * (edges[1:] + edges[:-1])
    phi = np.where(zc < H, phi0, 0.0)
    np.testing.assert_allclose(C.pressure(phi, dz, rho, gn), rho * gn * phi0 * np.clip(H - zc, 0, None),
                               rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------- fit and Bagnold
def test_the_fit_recovers_known_parameters_within_its_stated_uncertainty():
    true = (0.38, 0.64, 0.28)
    rng = np.random.default_rng(3)
    I = np.geomspace(0.005, 0.6, 60)
    mu = C.mu_of_I(I, *true) + rng.normal(0.0, 0.004, len(I))
    p, e = C.fit_mu_I(I, mu)
    assert all(abs(p[k] - true[k]) < 3 * e[k] for k in range(3)), (p, e)
    assert all(e[k] < 0.2 * true[k] for k in range(3))      # and the uncertainty is informative
    # per-inclination flows (the command's path): bins of each flow scatter in I around I_θ
    flows = []
    for th in (22.0, 23.5, 25.0, 26.5, 28.0, 29.5):
        mu_t = math.tan(math.radians(th))
        It = C.I_of_mu(mu_t, *true)
        n = 12
        flows.append(C.Flow(path="x", theta_deg=th, status="steady", why="", I=list(It * (1 + rng.normal(0, 0.03, n))),
                            used=[True] * n))
    flows.append(C.Flow(path="y", theta_deg=20.0, status="stopped", why="mean speed 0"))
    fit = C.fit_flows(flows, C.Settings(bootstrap=200))
    for k in ("mu_s", "mu_2", "I0"):
        assert abs(fit[k] - dict(zip(("mu_s", "mu_2", "I0"), true))[k]) < 3 * fit[f"{k}_err"], fit
    assert fit["angles_used"] == [22.0, 23.5, 25.0, 26.5, 28.0, 29.5] and "20" in fit["angles_left_out"]
    assert "bootstrap" in fit["err_kind"]
    few = C.fit_flows(flows[:2] + flows[-1:])
    assert "error" in few and "mu_s" not in few               # 2 steady flows: reported, no fit


def test_a_synthetic_bagnold_profile_gives_back_its_inertial_number():
    """u(ζ) = (2/3)(I/d)√(φ g cos θ)[h^{3/2} − (h − ζ)^{3/2}] sampled at bin centres: the least-squares
    fit returns I exactly (round-off), and the coarse-graining chain — central differences of the
    binned u, p from the uniform φ — gives I(ζ) = I in the used bins to 0.5 % (central-difference
    error Δz² u'''/6u' = Δz²/(24 (h−ζ)²) ≤ 0.3 % at 3 d50 from the surface with Δz = d50/2)."""
    d, h, phi, th, I = 0.0141, 12 * 0.0141, 0.56, math.radians(25.0), 0.12
    dz = 0.5 * d
    edges = np.arange(0.0, h + 3 * d, dz)
    zc = 0.5 * (edges[1:] + edges[:-1])
    u = C.bagnold_u(zc, h, I, d, phi, th)
    inside = zc <= h
    assert C.bagnold_fit(zc[inside], u[inside], h, d, phi, th) == pytest.approx(I, rel=1e-12)
    p = C.pressure(np.where(zc < h, phi, 0.0), dz, 2650.0, 9.81 * math.cos(th))
    with np.errstate(divide="ignore", invalid="ignore"):      # p = 0 above the surface
        Iz = np.gradient(u, dz) * d / np.sqrt(p / 2650.0)
    used = (zc >= 2 * d) & (zc <= h - 3 * d)
    np.testing.assert_allclose(Iz[used], I, rtol=5e-3)
    assert C.I_of_mu(C.mu_of_I(0.3, 0.4, 0.7, 0.25), 0.4, 0.7, 0.25) == pytest.approx(0.3, rel=1e-12)


# ---------------------------------------------------------------- the rough-base lattice and the flow case
def test_the_flow_case_has_a_rough_polydisperse_base_and_the_chute_grains(tmp_path):
    from granbench.cases import bodies
    from granbench.cli.calibration_cases import angle_override, write_flow_case
    chute = load_case("chute_40")
    path = write_flow_case(chute, tmp_path)
    mtime = path.stat().st_mtime_ns
    assert write_flow_case(chute, tmp_path) == path and path.stat().st_mtime_ns == mtime   # unchanged: not rewritten
    f = load_case(str(path), [angle_override(24.0)])
    assert f.geometry.periodic_x and f.geometry.inclination_deg == 24.0 and f.contact == chute.contact
    s = bodies.sample(f)
    m = chute.material
    assert (s.radius >= m.d_min_m / 2).all() and (s.radius <= m.d_max_m / 2).all()
    # uniform by number: mean diameter (d_min + d_max)/2 within 4 sd of the mean of n draws
    n = len(s.radius)
    assert abs(2 * s.radius.mean() - 0.5 * (m.d_min_m + m.d_max_m)) < 4 * (m.d_max_m - m.d_min_m) / math.sqrt(12 * n)
    # no two grains overlap (periodic along x: minimum image)
    L = f.geometry.domain_hi_m[0] - f.geometry.domain_lo_m[0]
    dx = s.pos[:, None, :] - s.pos[None, :, :]
    dx[..., 0] -= L * np.round(dx[..., 0] / L)
    dist = np.linalg.norm(dx, axis=-1) + np.eye(n)
    assert (dist >= s.radius[:, None] + s.radius[None, :]).all()
    # the glued grains: the first layer, their tops at random heights (spread of the radii)
    fz = s.pos[s.fixed, 2]
    assert 0 < s.fixed.sum() < n and np.allclose(fz, fz[0]) and (s.pos[~s.fixed, 2] > fz[0]).all()
    tops = fz + s.radius[s.fixed]
    assert tops.std() > 0.2 * (m.d_max_m - m.d_min_m) / 2
    # the same seed gives the same sample, another seed another one
    assert np.array_equal(bodies.sample(f).radius, s.radius)
    other = load_case(str(path), [angle_override(24.0), "run.seed=2"])
    assert not np.array_equal(bodies.sample(other).radius, s.radius)


@pytest.mark.parametrize("edit, key, words", [
    ("lattice_fixed_below_m = 0.017228569217935037", "preparation.lattice_fixed_below_m", "fixes no grain"),
    ("lattice_fixed_below_m = 5.0", "preparation.lattice_fixed_below_m", "fixes every grain"),
    ('lattice_sizes = "equal"', "material.d_max_m", "lattice_sizes = 'distribution'"),
])
def test_rough_base_keys_errors_name_the_key(tmp_path, edit, key, words):
    from granbench.cli.calibration_cases import write_flow_case
    path = write_flow_case(load_case("chute_40"), tmp_path)
    text = path.read_text()
    k = edit.split(" = ")[0]
    line = next(ln for ln in text.splitlines() if ln.startswith(k + " = "))
    bad = edit if "0.0172" not in edit else "lattice_fixed_below_m = 0.001"
    (tmp_path / "bad.toml").write_text(text.replace(line, bad))
    with pytest.raises(CaseError) as e:
        load_case(str(tmp_path / "bad.toml"))
    assert key in str(e.value) and words in str(e.value), str(e.value)


def test_a_chute_case_refuses_the_lattice_keys():
    with pytest.raises(CaseError, match="preparation.lattice_fixed_below_m.*given, but preparation.dem"):
        load_case("chute_40:small", ["preparation.lattice_fixed_below_m=0.01"])
    with pytest.raises(CaseError, match="preparation.lattice_sizes.*given, but preparation.dem"):
        load_case("chute_40:small", ["preparation.lattice_sizes=distribution"])


# ---------------------------------------------------------------- writing the variants
FIT = dict(mu_s=0.3812, mu_2=0.6401, I0=0.2793, mu_s_err=0.01, mu_2_err=0.02, I0_err=0.05, err_kind="bootstrap")
PROV = dict(date="2026-12-15T09:00:00+00:00", case="chute_40", case_hash="abc", angles_used=[22.0, 24.0, 26.0],
            angles_left_out={"20": "stopped"}, data="reports/calibration/chute_40/calibration.json")


def _copy(tmp_path, name="chute_40.toml"):
    """The library's chute_40.toml without its calibrated block (the library's own variants are
    written by ``granbench calibrate --write``; these tests write their own)."""
    from granbench.cli.calibration_cases import MARK_BEGIN
    text = (ROOT / "cases" / "library" / "chute_40.toml").read_text()
    if MARK_BEGIN in text:
        text = text[:text.index(MARK_BEGIN)].rstrip("\n") + "\n"
    p = tmp_path / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def test_write_variants_appends_then_replaces_the_block_keeping_the_rest_byte_for_byte(tmp_path):
    from granbench.cli.calibration_cases import MARK_BEGIN, MARK_END, write_variants
    p = _copy(tmp_path)
    original = p.read_bytes()
    case = load_case(str(p))
    write_variants(case, FIT, PROV)
    once = p.read_bytes()
    assert once.startswith(original) and once.count(MARK_BEGIN.encode()) == 1
    raw = tomllib.loads(once.decode())
    want = {"model": "mu_i", "youngs_modulus_Pa": 50.0e3, "poisson_ratio": 0.25, "mu_s": 0.3812, "mu_2": 0.6401,
            "I0": 0.2793, "grain_diameter_m": 0.0141}
    assert raw["variants"]["mu_i"]["continuum"] == want
    small = raw["variants"]["small_mu_i"]
    assert small["continuum"] == want and small["geometry"] == raw["variants"]["small"]["geometry"]
    assert small["run"] == raw["variants"]["small"]["run"]
    assert "0.3812 ± 0.0100" in once.decode() and "case hash abc" in once.decode()   # provenance comments
    # a second write replaces the block: the text outside the markers is the original, byte for byte
    write_variants(case, dict(FIT, mu_s=0.40), PROV)
    twice = p.read_text()
    b, e = twice.index(MARK_BEGIN), twice.index(MARK_END) + len(MARK_END) + 1
    assert (twice[:b] + twice[e:]).encode() == original + b"\n"     # + the blank line the first write put
    assert twice.count(MARK_BEGIN) == 1
    assert tomllib.loads(twice)["variants"]["mu_i"]["continuum"]["mu_s"] == 0.40
    # a block placed in the middle of a file is replaced where it is, with what follows kept
    text = twice[:b] + twice[b:e] + "\n# trailing text kept\n[variants.other]\nrun = { end_time_s = 1.0 }\n"
    p.write_text(text)
    write_variants(case, dict(FIT, mu_s=0.41), PROV)
    after = p.read_text()
    assert after.endswith("\n# trailing text kept\n[variants.other]\nrun = { end_time_s = 1.0 }\n")
    assert after[:b] == text[:b]


def test_write_variants_refuses_a_hand_written_variant_and_a_read_only_file(tmp_path, monkeypatch):
    from granbench.cli.calibration_cases import write_variants
    p = _copy(tmp_path)
    p.write_text(p.read_text() + '\n[variants.mu_i]\ndescription = "by hand"\n')
    before = p.read_bytes()
    with pytest.raises(CaseError, match="variants.mu_i.*by hand"):
        write_variants(load_case(str(p)), FIT, PROV)
    assert p.read_bytes() == before
    q = _copy(tmp_path, "ro/chute_40.toml")
    ro_before = q.read_bytes()
    os.chmod(q, stat.S_IRUSR)
    try:
        if os.access(q, os.W_OK):       # root writes read-only files: the check is os.access, so ask it "no"
            import granbench.cli.calibration_cases as cc
            monkeypatch.setattr(cc.os, "access", lambda path, mode: Path(path) != q)
        with pytest.raises(CaseError, match="not writable"):
            write_variants(load_case(str(q)), FIT, PROV)
        assert q.read_bytes() == ro_before
    finally:
        os.chmod(q, stat.S_IRUSR | stat.S_IWUSR)


# ---------------------------------------------------------------- the command
def test_calibrate_bad_arguments_give_clear_errors(capsys):
    from granbench.cli.calibrate import main
    assert main(["no_such_case"]) == 2
    assert "not a library case" in capsys.readouterr().err
    assert main(["drum"]) == 2
    assert "needs a chute case" in capsys.readouterr().err
    assert main(["chute_40:small", "--write"]) == 2
    assert "is a variant" in capsys.readouterr().err
    for bad, words in (("3,22,24", "out of range"), ("22,24", "at least 3"), ("22,22,24", "twice"), ("a,b", "expected")):
        with pytest.raises(SystemExit) as e:
            main(["chute_40", "--angles", bad])
        assert e.value.code == 2 and words in capsys.readouterr().err


def test_calibrate_runs_short_flows_through_the_runner_and_caches_them(tmp_path, capsys):
    """Three tiny periodic flows (≈ 100 grains, 0.25 s) through the runner: not steady that soon, so no
    fit (exit 1) but a full report naming each flow's status; the second call reruns nothing."""
    from granbench.cli.calibrate import main
    args = ["chute_40", "--angles", "22,26,30", "--end-time", "0.25", "--depth-d50", "3", "--length-d50", "6",
            "--width-d50", "3", "-j", "2", "-q", "--out", str(tmp_path / "rep"), "--results", str(tmp_path / "res")]
    rc = main(args)
    out = capsys.readouterr()
    assert rc == 1 and "no fit" in out.err, out
    import json
    doc = json.loads((tmp_path / "rep" / "calibration.json").read_text())
    assert [f["theta_deg"] for f in doc["flows"]] == [22.0, 26.0, 30.0]
    assert all(f["status"] in ("accelerating", "decelerating", "stopped", "steady", "too thin") for f in doc["flows"])
    assert (tmp_path / "rep" / "mu_I.png").stat().st_size > 10_000 and (tmp_path / "rep" / "index.html").exists()
    md = (tmp_path / "rep" / "index.md").read_text()           # the one page renderer writes both pages
    assert "## Flows" in md and "no fit" in md and "![mu\\_I](mu_I.png)" in md, md
    assert doc["provenance"]["case_hash"] == load_case("chute_40").content_hash
    speeds = [f["mean_speed_m_s"] for f in doc["flows"]]
    assert speeds[0] < speeds[1] < speeds[2]                  # a steeper incline drives the layer faster
    rc2 = main(args[:-4] + ["--out", str(tmp_path / "rep2"), "--results", str(tmp_path / "res")])
    assert rc2 == 1
    json2 = json.loads((tmp_path / "rep2" / "calibration.json").read_text())
    assert json2["flows"] == doc["flows"]                     # the same results, not rerun
    assert set(json2["provenance"]["run_status"].values()) == {"skipped"}
    assert set(doc["provenance"]["run_status"].values()) == {"done"}


@pytest.mark.validation
def test_full_calibration_of_chute_40(tmp_path, capsys):
    """The full `granbench calibrate chute_40` (6 flows, ≈ 12 min on 2 cores): a fit with finite,
    ordered parameters, μs below the tangent of every steady angle and μ2 above it."""
    import json
    from granbench.cli.calibrate import main
    rc = main(["chute_40", "-j", "2", "-q", "--out", str(tmp_path / "rep")])
    doc = json.loads((tmp_path / "rep" / "calibration.json").read_text())
    fit = doc["fit"]
    assert rc == 0 and fit["n_flows"] >= 3, capsys.readouterr()
    assert 0 < fit["mu_s"] < fit["mu_2"] and fit["I0"] > 0
    for f in doc["flows"]:
        if f["status"] == "steady":
            assert fit["mu_s"] < f["tan_theta"] < fit["mu_2"]
