"""compare/paper_figures.py: the founding paper's Figs 2–6 from result files, with known answers.

Hand-made results (written through cases.results.ResultWriter, read back with read_result) hold
lattices of points whose later snapshot is an exact simple shear or pure compression, a front that
moves at exactly twice the rest's speed, or a sample with a known top; synthetic results
(compare/synthetic.py) give force histories of known shape."""

import math
import re

import matplotlib
import matplotlib.text
import matplotlib.pyplot as plt
import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases.results import ResultWriter, Snapshot, read_result
from granbench.cases.walls import REPORTED
from granbench.compare import paper_figures as PF
from granbench.compare.metrics import analyse_run
from granbench.compare.synthetic import pulse, write_synthetic

KEYS = ["fig2_initial", "fig3_deformed", "fig4_velocity", "fig5_bands", "fig6_force"]
VERDICT = re.compile(r"\b(holds|does not hold|partly holds|cannot be checked)\b")
NUMBER = re.compile(r"\d+\.\d+")
GAMMA = math.radians(30.0)   # the simple shear of the hand-made "sheared" result
C = 0.6                      # the pure compression of the hand-made "compressed" result
X0 = 0.65                    # ... about the retaining wall of chute_40:small (wall_x_m)
H = 0.0075                   # lattice spacing, m: 20 × 20 points fill the 0.15 m small sample
NX = NZ = 20


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _analyse(path):
    return analyse_run(read_result(path), with_deadzone=False)


def _lattice():
    """(x, z) of a 20 × 20 lattice of spacing H filling [0, 0.15]², the points of column i at
    x = (i + ½) H (so the front 10 % of the mass is exactly the last two columns)."""
    X, Z = np.meshgrid((np.arange(NX) + 0.5) * H, (np.arange(NZ) + 0.5) * H, indexing="ij")
    return X.ravel(), Z.ravel()


def _write(path, solver, snaps, *, spec="chute_40:small", t_arrival=0.35, peak=0.5, static=0.25, end=1.0):
    """A result file with the given snapshots [(t, x, z, vx)] (y = 0, v_y = v_z = 0; masses of a
    bulk-density lattice of spacing H; DEM grains of radius H/2, MPM points of volume H²·W in plane
    strain) and the known force history compare.synthetic.pulse."""
    case = load_case(spec)
    g = case.geometry
    width = g.chute_width_m if solver == "dem" else case.numerics.mpm.slice_width_m
    rho = case.material.bulk_density_kg_m3
    w = ResultWriter(path, case=case, solver=solver, solver_version="hand-made", numerics={}, dt=1e-4,
                     dt_reason="test", channel_width_m=width)
    for t in np.arange(0.0, end + 1e-9, case.output.timeseries_interval_s):
        f = float(pulse(t, t_arrival, peak, static))
        row = {"time_s": t, "kinetic_energy_J": 0.0, "front_x_m": 0.5, "mass_lost_kg": 0.0}
        for wall in REPORTED:
            row[f"force_{wall}_N"] = np.zeros(3)
        row["force_retaining_N"] = np.array([f * 1e3 * width, 0.0, 0.0])
        w.append_timeseries(**row)
    for t, x, z, vx in snaps:
        n = len(x)
        pos = np.stack([x, np.zeros(n), z], axis=1)
        vel = np.stack([np.broadcast_to(vx, (n,)), np.zeros(n), np.zeros(n)], axis=1)
        fields = dict(position_m=pos, velocity_m_s=vel, mass_kg=np.full(n, rho * H * H * width),
                      volume_m3=np.full(n, H * H * width), id=np.arange(n))
        if solver == "dem":
            fields["radius_m"] = np.full(n, H / 2)
        w.write_snapshot(float(t), **fields)
    return w.close(completed=True, steps=1)


def _kinematic_run(path, solver, deform: str, front_speedup: float, top_extra: bool = False):
    """Snapshots: t = 0 the lattice at rest (with one extra row of points on top of its middle
    third if ``top_extra``); t = 0.25 and 0.30 shifted 0.3 m down the chute, v_x = 1 m/s and
    ``front_speedup`` m/s for the last two columns (the front 10 % of the mass); t = 1.0 the
    0.30 s state after an exact simple shear x' = x + z tan 30° ("shear") or an exact pure
    compression x' = X0 + (x − X0) 0.6 ("compress") — the force's first contact is at 0.35 s."""
    x, z = _lattice()
    x0, z0 = x, z
    if top_extra:   # ids 400…: not in the later snapshots, as if lost (ids keep the others matched)
        xm = (np.arange(NX) + 0.5) * H
        xm = xm[(xm > 0.05) & (xm < 0.10)]
        x0, z0 = np.concatenate([x, xm]), np.concatenate([z, np.full(len(xm), (NZ + 0.5) * H)])
    xs = x + 0.3
    vx = np.where(x > (NX - 2) * H, front_speedup, 1.0)
    after = xs + z * math.tan(GAMMA) if deform == "shear" else X0 + (xs - X0) * C
    snaps = [(0.0, x0, z0, 0.0), (0.25, xs, z, vx), (0.30, xs, z, vx), (1.0, after, z, 0.0)]
    return _write(path, solver, snaps)


@pytest.fixture(scope="module")
def handmade(tmp_path_factory):
    """DEM compressed, homogeneous, taller with a bumped top; MPM sheared, its front twice as fast."""
    d = tmp_path_factory.mktemp("hand")
    return {"dem": _analyse(_kinematic_run(d / "dem.h5", "dem", "compress", 1.0, top_extra=True)),
            "mpm": _analyse(_kinematic_run(d / "mpm.h5", "mpm", "shear", 2.0))}


@pytest.fixture(scope="module")
def handmade_swapped(tmp_path_factory):
    """The opposite: DEM sheared with a fast front, MPM compressed and homogeneous."""
    d = tmp_path_factory.mktemp("swap")
    return {"dem": _analyse(_kinematic_run(d / "dem.h5", "dem", "shear", 2.0)),
            "mpm": _analyse(_kinematic_run(d / "mpm.h5", "mpm", "compress", 1.0))}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("syn")
    pd_, _ = write_synthetic(d / "dem.h5", "dem", seed=1, peak_part_kN_m=0.3)
    pm_, _ = write_synthetic(d / "mpm.h5", "mpm", seed=2, accel_m_s2=2.5, peak_part_kN_m=0.6)
    return {"dem": _analyse(pd_), "mpm": _analyse(pm_)}


def _by_key(figs):
    return {f.key: f for f in figs}


# ------------------------------------------------------------------ the measures, exactly
def _snap(x, z, t=0.0):
    n = len(x)
    return Snapshot(t, {"position_m": np.stack([x, np.zeros(n), z], 1), "velocity_m_s": np.zeros((n, 3)),
                        "mass_kg": np.ones(n), "volume_m3": np.ones(n), "id": np.arange(n)})


def test_band_deformation_recovers_an_exact_shear_and_compression():
    """Random points in a strip region; the later snapshot an exact simple shear x' = x + z tan γ
    or an exact pure compression x' = x0 + (x − x0) c. The measures are exact identities of the
    least-squares line and the residual quantiles (module docstring of band_deformation): shear →
    atan(b' − b) = γ and width ratio 1; compression → width ratio c and shear atan((c − 1) b).
    Only floating-point rounding remains: tolerance 1e-9 (relative / in degrees)."""
    rng = np.random.default_rng(3)
    x, z = rng.uniform(0.30, 0.60, 4000), rng.uniform(0.0, 0.08, 4000)
    before = _snap(x, z)
    sh = PF.band_deformation(before, _snap(x + z * math.tan(GAMMA), z, 1.0), x_max=None)
    assert sh.measured == PF.N_STRIPS and sh.matched_by == "id" and sh.kept_fraction == 1.0
    np.testing.assert_allclose(sh.shear_deg, 30.0, atol=1e-9)
    np.testing.assert_allclose(sh.compression, 1.0, rtol=1e-9)
    assert sh.median_shear_deg == pytest.approx(30.0, abs=1e-9)
    co = PF.band_deformation(before, _snap(X0 + (x - X0) * C, z, 1.0), x_max=None)
    np.testing.assert_allclose(co.compression, C, rtol=1e-9)
    expect = np.degrees(np.arctan((C - 1) * np.tan(np.radians(co.tilt_before_deg))))
    np.testing.assert_allclose(co.shear_deg, expect, atol=1e-9)
    assert np.all(np.abs(co.shear_deg) < 2.0)          # random strips start near vertical
    # on a lattice the strips start exactly vertical, so the compression carries no shear at all
    xl, zl = _lattice()
    lat = PF.band_deformation(_snap(xl, zl), _snap(X0 + (xl - X0) * C, zl, 1.0))
    np.testing.assert_allclose(lat.shear_deg, 0.0, atol=1e-9)
    np.testing.assert_allclose(lat.compression, C, rtol=1e-9)


def test_band_deformation_matches_by_id_after_points_are_lost():
    """Points leaving the domain drop out of later snapshots and shift the array positions:
    matching by id keeps the measure exact; points over the wall (x > x_max) are left out."""
    rng = np.random.default_rng(4)
    x, z = rng.uniform(0.3, 0.6, 1500), rng.uniform(0.0, 0.08, 1500)
    after = _snap(x + z * math.tan(GAMMA), z, 1.0)
    keep = np.arange(1500) % 7 != 0                   # every 7th point lost; the rest reversed in order
    idx = np.nonzero(keep)[0][::-1]
    lost = Snapshot(1.0, {k: v[idx] for k, v in after.fields.items()})
    b = PF.band_deformation(_snap(x, z), lost)
    np.testing.assert_allclose(b.shear_deg, 30.0, atol=1e-9)
    assert b.kept_fraction == pytest.approx(keep.mean())
    over = PF.band_deformation(_snap(x, z), _snap(x + 0.2, z, 1.0), x_max=0.7)   # x > 0.7: over the wall
    assert over.kept_fraction < 0.7 and np.all(over.after_index[x + 0.2 > 0.7] == -1)
    ia, ib, how = PF.match_points(_snap(x, z), lost)
    assert how == "id" and np.array_equal(lost["id"][ib], _snap(x, z)["id"][ia])


def test_front_motion_and_velocity_field_known_answers():
    x, z = _lattice()
    v = np.where(x > (NX - 2) * H, 2.0, 1.0)          # the last two of 20 columns: the front 10 %
    s = Snapshot(0.25, {"position_m": np.stack([x + 0.3, 0 * x, z], 1),
                        "velocity_m_s": np.stack([v, 0 * v, 0 * v], 1), "mass_kg": np.ones(len(x)),
                        "id": np.arange(len(x))})
    fm = PF.front_motion(s, _snap(x, z))
    assert fm["front_vx_m_s"] == pytest.approx(2.0) and fm["rest_vx_m_s"] == pytest.approx(1.0)
    assert fm["front_ratio"] == pytest.approx(2.0) and fm["disp_ratio"] == pytest.approx(1.0)  # all moved 0.3 m
    # velocity field: uniform v_x in filled cells; a cell with under 10 % of a full cell's mass is NaN
    edges = np.arange(0.0, 0.5001, 0.015)
    full = 1000.0 * 0.1 * 0.015 ** 2                  # ρ_bulk W dx dz, kg
    pts = np.array([[0.0075, 0, 0.0075]] * 4 + [[0.0225, 0, 0.0075]])
    snap = Snapshot(0.0, {"position_m": pts, "velocity_m_s": np.array([[1.5, 0, 0]] * 5),
                          "mass_kg": np.array([0.3 * full / 4] * 4 + [0.05 * full])})
    vx, mass = PF.velocity_field(snap, edges, edges, 1000.0, 0.1)
    assert vx[0, 0] == pytest.approx(1.5) and np.isnan(vx[0, 1]) and mass[0, 1] == pytest.approx(0.05 * full)
    assert np.isfinite(vx).sum() == 1


def test_sample_shape_of_a_lattice_box():
    """MPM plane-strain points of volume H²W: half-size H/2, so the box is exactly 0.15 × 0.15 m
    with a flat top (std 0); the centroid is the box centre."""
    x, z = _lattice()
    s = _snap(x, z)
    s.fields["volume_m3"] = np.full(len(x), H * H * 0.025)

    class R:  # the two things point_half_size reads of a result
        numerics, channel_width_m = {}, 0.025
    hs = PF.point_half_size(s, R)
    np.testing.assert_allclose(hs, H / 2, rtol=1e-12)
    sh = PF.sample_shape(s, hs, 0.0141)
    assert sh["length_m"] == pytest.approx(0.15, abs=1e-12) and sh["height_mean_m"] == pytest.approx(0.15, abs=1e-12)
    assert sh["top_std_m"] == pytest.approx(0.0, abs=1e-12) and sh["top_bulge_m"] == pytest.approx(0.0, abs=1e-12)
    assert (sh["centroid_x_m"], sh["centroid_z_m"]) == pytest.approx((0.075, 0.075))


# ------------------------------------------------------------------ the figures, end to end
def test_every_figure_with_a_measured_sentence(synthetic):
    figs = PF.paper_figures(synthetic)
    assert [f.key for f in figs] == KEYS
    for f in figs:
        assert f.title.startswith("Paper Fig. ") and f.caption
        assert NUMBER.search(f.finding) and VERDICT.search(f.finding), (f.key, f.finding)
        assert f.measures and all(isinstance(v, float) for v in f.measures.values())
        w, h = f.fig.get_size_inches()
        assert 7 <= w <= 10.5 and h <= 12, (f.key, w, h)
        f.fig.canvas.draw()
        small = [t.get_text() for t in f.fig.findobj(matplotlib.text.Text)
                 if t.get_visible() and t.get_text().strip() and t.get_fontsize() < 9]
        assert not small, (f.key, small[:5])
        assert plt.fignum_exists(f.fig.number)         # returned open, for the report to save and close
    b = _by_key(figs)
    assert "0.24 s" in b["fig3_deformed"].title
    assert b["fig3_deformed"].measures["dem_time_s"] == pytest.approx(0.25)   # nearest snapshot (0.05 s apart)
    assert "0.25 s" in b["fig3_deformed"].caption


def test_fig2_fig3_fig5_verdicts_follow_the_known_kinematics(handmade, handmade_swapped):
    b = _by_key(PF.paper_figures(handmade))
    m5 = b["fig5_bands"].measures
    # before impact = the 0.30 s snapshot (first contact at 0.35 s), after = the end (1.0 s)
    assert m5["dem_before_s"] == pytest.approx(0.30) and m5["dem_after_s"] == pytest.approx(1.0)
    assert m5["dem_compression_median"] == pytest.approx(C, rel=1e-9)
    assert m5["dem_shear_deg_median"] == pytest.approx(0.0, abs=1e-9)
    assert m5["mpm_shear_deg_median"] == pytest.approx(30.0, abs=1e-9)
    assert m5["mpm_compression_median"] == pytest.approx(1.0, rel=1e-9)
    assert m5["dem_matched_by_id"] == 1.0 and m5["dem_kept_fraction"] == pytest.approx(1.0, abs=0.03)
    assert "compressed normal to the wall, MPM strips sheared' holds" in b["fig5_bands"].finding
    m3 = b["fig3_deformed"].measures
    assert m3["mpm_front_ratio"] == pytest.approx(2.0) and m3["dem_front_ratio"] == pytest.approx(1.0)
    assert "faster MPM front wedge' holds" in b["fig3_deformed"].finding
    m2 = b["fig2_initial"].measures
    assert m2["mpm_length_m"] == pytest.approx(0.15, abs=1e-12) and m2["mpm_top_std_m"] == pytest.approx(0, abs=1e-12)
    assert m2["dem_height_max_m"] == pytest.approx(0.1575) and m2["dem_top_bulge_m"] > 0.004
    assert m2["height_diff_m"] > 0 and "MPM box' holds" in b["fig2_initial"].finding
    s = _by_key(PF.paper_figures(handmade_swapped))
    assert "MPM strips sheared' does not hold" in s["fig5_bands"].finding
    assert "faster MPM front wedge' does not hold" in s["fig3_deformed"].finding
    assert "MPM box' does not hold" in s["fig2_initial"].finding        # equal boxes: not taller, not rougher


def test_fig6_peaks_experiment_and_the_40_degree_verdict(synthetic, tmp_path):
    f = _by_key(PF.paper_figures(synthetic))["fig6_force"]
    m = f.measures
    for s in ("dem", "mpm"):
        assert m[f"{s}_peak_kN_m"] == synthetic[s].force.peak and m[f"{s}_t_peak_s"] == synthetic[s].force.t_peak
    assert m["measured_peak_kN_m"] == 0.8 and m["measured_applies"] == 0.0
    assert "orientation only" in f.finding and "0.8 kN/m" in f.finding
    assert m["mpm_peak_kN_m"] > m["dem_peak_kN_m"]
    assert "40° observation" in f.finding and "MPM higher) holds" in f.finding
    ax = f.fig.axes[0]
    assert any(abs(ln.get_ydata()[0] - 0.8) < 1e-12 for ln in ax.lines if len(ln.get_ydata()) == 2)  # the line
    # swapped: DEM's peak higher → the "MPM higher" part fails
    pd_, _ = write_synthetic(tmp_path / "d.h5", "dem", seed=1, peak_part_kN_m=0.6)
    pm_, _ = write_synthetic(tmp_path / "m.h5", "mpm", seed=2, peak_part_kN_m=0.3)
    f2 = PF.fig6_force({"dem": _analyse(pd_), "mpm": _analyse(pm_)})
    assert "partly holds (not met: MPM's peak above DEM's)" in f2.finding


def test_fig6_at_30_degrees_checks_a_rise_to_a_constant(tmp_path):
    pd_, _ = write_synthetic(tmp_path / "d.h5", "dem", spec="chute_30:small", seed=1, peak_part_kN_m=0.0,
                             static_kN_m=0.3, noise_kN_m=0.002)
    pm_, _ = write_synthetic(tmp_path / "m.h5", "mpm", spec="chute_30:small", seed=2, peak_part_kN_m=0.0,
                             static_kN_m=0.2, noise_kN_m=0.002)
    f = PF.fig6_force({"dem": _analyse(pd_), "mpm": _analyse(pm_)})
    assert f.measures["dem_peak_static_ratio"] < 1.1 and f.measures["measured_peak_kN_m"] == 0.3
    assert "30° observation" in f.finding and "MPM lower) holds" in f.finding


def test_a_missing_solver_is_drawn_without_and_named(synthetic):
    figs = PF.paper_figures({"dem": synthetic["dem"]})
    assert [f.key for f in figs] == KEYS
    for f in figs:
        assert "no MPM result" in f.finding and "cannot be checked" in f.finding and NUMBER.search(f.finding)
        assert not any(k.startswith("mpm_") for k in f.measures)
    assert PF.paper_figures({}) == []


def test_a_result_without_snapshots_keeps_only_the_force_figure(tmp_path, synthetic):
    bare = _analyse(_write(tmp_path / "mpm.h5", "mpm", []))
    alone = PF.paper_figures({"mpm": bare})
    assert [f.key for f in alone] == ["fig6_force"]
    both = _by_key(PF.paper_figures({"dem": synthetic["dem"], "mpm": bare}))
    assert list(both) == KEYS
    for k in KEYS[:4]:
        assert "MPM wrote no snapshots" in both[k].finding, k
        assert not any(m.startswith("mpm_") for m in both[k].measures)
    assert "mpm_peak_kN_m" in both["fig6_force"].measures


def test_another_solver_is_drawn_by_its_name_in_its_own_colour(synthetic):
    an = dict(synthetic, **{"external:yade": synthetic["dem"]})
    b = _by_key(PF.paper_figures(an))
    assert "external:yade_peak_kN_m" in b["fig6_force"].measures
    assert "external:yade_front_ratio" in b["fig3_deformed"].measures
    lines = {ln.get_label().split(":")[0]: ln.get_color() for ln in b["fig6_force"].fig.axes[0].lines
             if not ln.get_label().startswith("_")}
    assert lines["DEM"] == "tab:blue" and lines["MPM"] == "tab:red"
    # named and coloured as in the report's tables and its own figures (compare.names): never the raw key
    assert lines["yade (imported)"] not in ("tab:blue", "tab:red")
    from granbench.compare.names import COLORS
    assert lines["yade (imported)"] == COLORS["external:yade"]
    assert "DEM" in b["fig4_velocity"].finding and "yade (imported)" in b["fig4_velocity"].finding
    assert not any("external:yade" in t.get_text() for f in b.values() for t in f.fig.findobj(matplotlib.text.Text))


def test_an_angle_below_round_off_reads_0():
    """Fig. 5 printed a strip that did not shear as "shear 1.57e-16°" (issue 30): round-off of the
    fits reads 0, and counts as no shear when DEM and MPM are compared; a real angle is kept."""
    from granbench.compare.paper_common import ROUND_OFF_DEG, _deg, _deg0
    assert [_deg(v) for v in (1.57e-16, -2.2e-15, 0.0, 0.5, -12.34, float("nan"), None)] == \
        ["0", "0", "0", "0.5", "-12.3", "n/a", "n/a"]
    assert _deg0(1.57e-16) == 0.0 and _deg0(0.01) == 0.01 and ROUND_OFF_DEG <= 1e-6
