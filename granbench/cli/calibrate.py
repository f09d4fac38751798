"""``granbench calibrate``: μ(I) parameters of a chute case's grains from steady DEM inclined flows.

    granbench calibrate CASE [--angles 21,23,25,27,29,31] [-j N] [--write] [--out DIR] [--results DIR]
                        [--end-time S] [--depth-d50 H] [--length-d50 L] [--width-d50 W] [--timeout S]
                        [--force] [-q]

For each inclination θ a periodic bodies case of the chute's grains (same material and contact block;
a layer of about ``--depth-d50`` d50 over a rough base of glued grains; granbench/cli/calibration_cases.py) is run
by DEM through the runner: one target per angle, cached by its key, so a second call reruns nothing.
Each result is coarse-grained into depth profiles φ(z), u(z), γ̇(z), p(z), I(z) with μ = τ/p = tan θ
from the momentum balance of a steady uniform flow (compare/calibration.py states every choice); a
flow that stopped or did not become steady is reported and left out of the fit. The fit
μ(I) = μs + (μ2 − μs)/(I0/I + 1) with its uncertainties is printed and written, with the data and
a figure, to ``--out`` (default ``reports/calibration/<case>``: index.html, mu_I.png,
calibration.json, calibration.csv).

``--write`` puts the calibrated continuum into the case's own TOML file as ``[variants.mu_i]``
and ``[variants.small_mu_i]`` (the file's ``small`` variant + the μ(I) continuum) between marker
comments, with the fit's provenance; an earlier calibrated block is replaced and the rest of the
file is kept byte for byte. A hand-written variant of either name is refused, as is a file that is
not writable. Exit status: 0 fit done, 1 a run failed or no fit was possible, 2 bad input.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from dataclasses import asdict, replace
from pathlib import Path

from .calibration_cases import FlowGeometry, angle_override, write_flow_case, write_variants
from granbench.cases.loader import CaseError, load_case
from granbench.cases.runner import Interrupted, Target, default_results, run_targets
from granbench.cases.runner.sources import ROOT
from .options import RESULTS_HELP, folder_arg, folder_error, job_count, positive_float

# measured (12 s flows of chute_40's grains): 21° stops, 23–29° flow steadily at I ≈ 0.07–0.29
DEFAULT_ANGLES = (21.0, 23.0, 25.0, 27.0, 29.0, 31.0)
ANGLE_RANGE = (5.0, 60.0)    # steady dense flows of frictional grains lie far inside this


def angle_list(text: str) -> tuple:
    """``"20,22.5,25"`` → (20.0, 22.5, 25.0): each in [5, 60] °, distinct, at least 3 (argparse type)."""
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated angles in degrees, e.g. 20,22,24") from None
    lo, hi = ANGLE_RANGE
    for v in vals:
        if not (lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"angle {v:g}° is out of range: each inclination must lie in "
                                             f"[{lo:g}, {hi:g}]° (steady inclined flows)")
    if len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"{text!r}: an angle is given twice")
    if len(vals) < 3:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 3 inclinations are needed for a 3-parameter fit")
    return tuple(sorted(vals))


MAX_CELL_D50 = 1000.0     # --depth-d50, --length-d50, --width-d50 (default 12, 16, 5 d50; 1 000³ d50 is 1e9 grains)
MAX_END_TIME_S = 400.0    # --end-time (default 12 s; snapshots every 0.05 s, at most 10 000 of them)


def cell_size(text: str) -> float:
    """A cell size in d50 (argparse type): a finite number in (0, MAX_CELL_D50]."""
    v = positive_float(text)
    if v > MAX_CELL_D50:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: at most {MAX_CELL_D50:g} d50 (the cell's grains "
                                         "grow with the product of the three sizes)")
    return v


def end_time(text: str) -> float:
    """Simulated seconds per flow (argparse type): a finite number in (0, MAX_END_TIME_S]."""
    v = positive_float(text)
    if v > MAX_END_TIME_S:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: at most {MAX_END_TIME_S:g} s per flow")
    return v


def _options(a) -> str:
    return (f"--depth-d50 {a.depth_d50:g} --length-d50 {a.length_d50:g} --width-d50 {a.width_d50:g} "
            f"--end-time {a.end_time:g}")


def flow_error(case, geo, a) -> str | None:
    """Why the flows of ``geo`` (from the options ``a``) cannot run, before anything is built or
    written (None: they can): a cell too short for the periodic neighbour cells or narrower than a
    grain, more grains than cases.limits.MAX_LATTICE_GRAINS (counted, not built), an end time
    shorter than 50 DEM steps (the time-series interval is end/50), then the flow case's memory,
    time-step and wall-time limits (the runner's, cases.runner.Target.check_memory)."""
    import tomllib

    from granbench.cases import limits
    from granbench.cases.bodies import lattice_count
    from granbench.cases.derived import dem_time_step
    from granbench.cases.loader import build_case
    from granbench.cases.runner.targets import memory_error
    from .calibration_cases import flow_case_text, flow_tables

    m, nd = case.material, case.numerics.dem
    where = f"{case.source}: granbench calibrate {case.label} {_options(a)}"
    need_l = 3.0 * m.d_max_m * (1.0 + nd.skin_fraction) / m.d50_m
    if a.length_d50 < need_l:
        return (f"{where}: --length-d50 {a.length_d50:g} is too short: the periodic length must hold 3 neighbour "
                f"cells of d_max + skin, at least {need_l:.3g} d50 ({3.0 * m.d_max_m * (1.0 + nd.skin_fraction):.4g} m)")
    if a.width_d50 * m.d50_m < m.d_max_m:
        return (f"{where}: --width-d50 {a.width_d50:g} is too narrow: the cell must hold a grain of d_max = "
                f"{m.d_max_m:g} m, at least {m.d_max_m / m.d50_m:.3g} d50")
    try:
        dt, _, _ = dem_time_step(m, case.contact, nd.dt_safety, nd.dt_s, case.grain_materials)
    except ValueError as e:
        return f"{where}: {e}"
    if a.end_time < 50.0 * dt:
        return (f"{where}: --end-time {a.end_time:g} s is too short: the time series is written every end/50, which "
                f"must not be shorter than the DEM step {dt:.4g} s (at least {50.0 * dt:.4g} s)")
    tables = flow_tables(case, geo)
    p = tables["preparation"]
    n = lattice_count(p["lattice_lo_m"], p["lattice_hi_m"], m.d_max_m, p["lattice_gap_m"])
    if n > limits.MAX_LATTICE_GRAINS:
        return (f"{where}: the flow cell holds {n:,} grains; at most {limits.MAX_LATTICE_GRAINS:,} are allowed "
                "(cases.limits.MAX_LATTICE_GRAINS): smaller --depth-d50, --length-d50 or --width-d50")
    raw = tomllib.loads(flow_case_text(case, geo))
    raw["geometry"]["inclination_deg"] = float(a.angles[0])
    try:
        flow = build_case(raw, f"{where} (its flow case)")
    except CaseError as e:
        return str(e)
    why = memory_error(flow, "dem")
    bad = None if why else limits.run_time_error(flow, "dem")
    if why or bad:
        return (f"{where}: each flow: {why or bad[2]} (calibrate's flows take numerics.dem.max_memory_GB, "
                "max_steps and max_hours from the chute case's file)")
    return None


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench calibrate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", help="a chute case: library name or path to a .toml, optionally :variant")
    ap.add_argument("--angles", type=angle_list, default=DEFAULT_ANGLES, metavar="A,B,C,…",
                    help=f"inclinations in degrees (default {','.join(f'{a:g}' for a in DEFAULT_ANGLES)})")
    ap.add_argument("-j", "--jobs", type=job_count, default=1, help="flows run in parallel (default 1, at most 256)")
    ap.add_argument("--write", action="store_true", help="write [variants.mu_i] and [variants.small_mu_i] "
                                                         "into the case's TOML file")
    ap.add_argument("--out", default=None, type=folder_arg, metavar="DIR",
                    help="report folder (default reports/calibration/<case>)")
    ap.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)
    g = FlowGeometry()
    ap.add_argument("--end-time", type=end_time, default=g.end_time_s, metavar="S",
                    help=f"simulated seconds per flow (default {g.end_time_s:g})")
    ap.add_argument("--depth-d50", type=cell_size, default=g.depth_d50, metavar="H",
                    help=f"flowing depth in d50 (default {g.depth_d50:g})")
    ap.add_argument("--length-d50", type=cell_size, default=g.length_d50, metavar="L",
                    help=f"periodic length in d50 (default {g.length_d50:g})")
    ap.add_argument("--width-d50", type=cell_size, default=g.width_d50, metavar="W",
                    help=f"width between the frictionless side walls in d50 (default {g.width_d50:g})")
    ap.add_argument("--timeout", type=positive_float, default=None, metavar="S", help="seconds before a worker is killed")
    ap.add_argument("--force", action="store_true", help="rerun flows that are up to date")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return ap


def main(argv=None) -> int:
    from granbench.compare import calibration as C

    a = build_parser().parse_args(argv)
    try:
        case = load_case(a.case)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not case.geometry.is_chute:
        print(f"error: {case.source}: key 'geometry.kind' = {case.geometry.kind!r}: granbench calibrate needs a "
              "chute case (it calibrates the chute's grains)", file=sys.stderr)
        return 2
    results = Path(a.results) if a.results else default_results()
    out = Path(a.out) if a.out else ROOT / "reports" / "calibration" / case.label.replace(":", "__")
    for opt, folder in (("--results", results), ("--out", out)):
        bad = folder_error(opt, folder)
        if bad:
            print(bad, file=sys.stderr)
            return 2
    if a.write:  # refuse before any run: the file must be writable
        import os
        if case.variant:
            print(f"error: {case.source}: --write puts [variants.mu_i] and [variants.small_mu_i] of the base case "
                  f"into its file; {case.label} is a variant (calibrate {case.name} itself, or run without --write)",
                  file=sys.stderr)
            return 2
        src = Path(case.source)
        if not os.access(src, os.W_OK) or not os.access(src.parent, os.W_OK):
            print(f"error: {src}: not writable: --write cannot put the calibrated variants there", file=sys.stderr)
            return 2
    geo = replace(FlowGeometry(), end_time_s=a.end_time, depth_d50=a.depth_d50, length_d50=a.length_d50,
                  width_d50=a.width_d50, snapshot_interval_s=min(FlowGeometry().snapshot_interval_s, a.end_time / 10),
                  timeseries_interval_s=min(FlowGeometry().timeseries_interval_s, a.end_time / 50))
    bad = flow_error(case, geo, a)    # the cell's grains, memory and time, before anything is built or written
    if bad:
        print(f"error: {bad}", file=sys.stderr)
        return 2
    flow_file = write_flow_case(case, results / "calibration_cases", geo)
    targets = [Target(str(flow_file), "dem", (angle_override(th),), results_dir=results) for th in a.angles]
    try:
        for t in targets:
            t.case
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from granbench.cases.bodies import sample
    n = len(sample(targets[0].case).pos)
    print(f"calibrate {case.label}: {len(targets)} periodic flows of {n} grains ({geo.length_d50:g} × {geo.width_d50:g} "
          f"d50, depth ≈ {geo.depth_d50:g} d50), {geo.end_time_s:g} s each, θ = "
          f"{', '.join(f'{x:g}' for x in a.angles)}°; flow case {flow_file}")
    try:
        recs = run_targets(targets, jobs=a.jobs, force=a.force, timeout=a.timeout, quiet=a.quiet)
    except Interrupted:
        print("calibrate interrupted: finished flows are kept; rerun the same command to continue", file=sys.stderr)
        return 130
    flows, failed = [], []
    for t, th, r in zip(targets, a.angles, recs):
        # the file the runner wrote or found (its key was taken when the run started: a source edited
        # meanwhile changes t.key, not what was run)
        path = Path(r.get("path") or t.path)
        if r["status"] in ("done", "skipped") and path.is_file():
            try:
                flows.append(C.analyse_flow(path))
            except Exception as e:  # noqa: BLE001 — reported, never silent
                flows.append(C.Flow(path=str(path), theta_deg=th, status="unreadable", why=f"{type(e).__name__}: {e}"))
        else:
            failed.append(f"θ = {th:g}°: {r['status']}: {r['why']}")
            flows.append(C.Flow(path=str(path), theta_deg=th, status="failed", why=f"{r['status']}: {r['why']}"))
    fit = C.fit_flows(flows)
    def rel(p):  # paths inside the repository relative to it (the report is committed)
        p = Path(p).absolute()
        return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)

    prov = dict(case=case.label, case_file=rel(case.source), case_hash=case.content_hash,
                dem_hash=case.solver_hash("dem"), flow_case=rel(flow_file),
                flow_geometry=asdict(geo), angles=list(a.angles), angles_used=fit.get("angles_used", []),
                angles_left_out=fit.get("angles_left_out", {}),
                results=[Path(f.path).name for f in flows], result_folder=rel(targets[0].folder),
                run_times_s={f"{t_.theta_deg:g}": r.get("seconds") for t_, r in zip(flows, recs)},
                run_status={f"{t_.theta_deg:g}": r.get("status") for t_, r in zip(flows, recs)},
                date=dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
                data=rel(out / "calibration.json"))
    C.write_report(out, flows, fit, prov)
    print(f"\n{'θ °':>6} {'tan θ':>7} {'status':<13} {'I_θ':>8} {'± sd':>7} {'I Bagnold':>9} {'φ':>6} {'h/d50':>6} "
          f"{'U chg':>7} {'|Fx|/Fz':>8} {'wall s':>7}")
    for f in flows:
        print(f"{f.theta_deg:6g} {f.mu:7.4f} {f.status:<13} {f.I_theta:8.4f} {f.I_theta_sd:7.4f} {f.I_bagnold_fit:9.4f} "
              f"{f.phi_bulk:6.3f} {f.depth_m / case.material.d50_m:6.1f} {'—' if f.status == 'stopped' else f'{100 * f.u_change:+6.1f}%':>7} "
              f"{f.base_ratio:8.4f} {f.wall_s:7.0f}")
    for f in flows:
        if f.status != "steady":
            print(f"left out θ = {f.theta_deg:g}°: {f.status}: {f.why}")
    if "mu_s" not in fit:
        print(f"\nno fit: {fit['error']}\nreport: {out / 'index.html'}", file=sys.stderr)
        return 1
    print(f"\nμ(I) fit ({fit['n_flows']} flows, {fit['n_points']} points; ± {fit['err_kind']}):\n"
          f"  μs = {fit['mu_s']:.4f} ± {fit['mu_s_err']:.4f}\n  μ2 = {fit['mu_2']:.4f} ± {fit['mu_2_err']:.4f}\n"
          f"  I0 = {fit['I0']:.4f} ± {fit['I0_err']:.4f}\n"
          f"  (covariance errors: {fit['cov_err']['mu_s']:.4f}, {fit['cov_err']['mu_2']:.4f}, {fit['cov_err']['I0']:.4f};"
          f" rms residual {fit['residual_rms']:.4f})\nreport: {out / 'index.html'}")
    if a.write:
        try:
            path = write_variants(case, fit, prov)
        except CaseError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"wrote [variants.mu_i] and [variants.small_mu_i] into {path}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
