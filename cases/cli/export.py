"""``granbench export RESULT.h5 …``: write an XDMF 3 description, RESULT.xdmf,
beside each result file so that ParaView (or meshio) opens its snapshots as a
time series of moving points with their fields: one grid per snapshot, with its
own Time, Polyvertex topology, Geometry (that snapshot's position_m) and point
attributes (position_m, velocity_m_s, mass_kg, volume_m3 and, where present,
radius_m, angular_velocity_rad_s, stress_Pa, id, colour). No copy of the data: DataItems point into the .h5; only the
Polyvertex connectivity 0…N−1 goes to a small sidecar RESULT.xdmf.h5 (see
compare/xdmf.py). Exit status: 0 written, 2 a file missing or unreadable.

With ``--csv OUT.csv`` it writes instead the one result (RESULT.h5, or the current result of
``--case SPEC --solver dem|mpm``) in the import format of ``granbench import`` (cases/external.py,
README "Importing another code's results"): provenance lines, time and every wall's force vector
in N, kinetic energy, front, mass lost, each value as the shortest decimal that reads back as the
same float64; ``--snapshots OUT.npz`` adds the snapshots (float64 as stored). Importing those
files gives the same measures as the result itself."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .options import RESULTS_HELP


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granbench export", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="ParaView: open the .xdmf and choose the reader \"Xdmf3 Reader\" (paraview.simple:\n"
               "Xdmf3ReaderT); \"Xdmf3 Reader (Top Level Partition)\" (Xdmf3ReaderS) and the legacy\n"
               "\"Xdmf Reader\" read it too. Show the points with the Point Gaussian representation;\n"
               "speed = mag(velocity_m_s) via the Calculator.\n"
               "meshio: meshio.xdmf.TimeSeriesReader (meshio.read reads a single mesh, not a time\n"
               "series); per step, read_data(k) gives the moving positions as point data \"position_m\".\n"
               "Keep RESULT.xdmf and RESULT.xdmf.h5 in the folder of RESULT.h5 (relative references).\n\n"
               "examples:\n"
               "  granbench export results/chute_40__small/dem-<key>.h5                      # XDMF\n"
               "  granbench export results/chute_40__small/dem-<key>.h5 --csv dem.csv --snapshots dem.npz\n"
               "  granbench export --case chute_40:small --solver dem --csv examples/external/"
               "chute_40_small_granbench_dem.csv\n"
               "  granbench import dem.csv --name dem-copy --snapshots dem.npz                 # and back")
    ap.add_argument("results", nargs="*", metavar="RESULT.h5", help="result file(s) written by a solver run")
    ap.add_argument("--csv", default=None, metavar="OUT.csv",
                    help="write the result in the import format of granbench import instead of XDMF (one result)")
    ap.add_argument("--snapshots", default=None, metavar="OUT.npz", help="with --csv: also the snapshots, as NPZ")
    ap.add_argument("--who", default=None, help="with --csv: the '# who:' line (default: granbench export)")
    ap.add_argument("--case", default=None, metavar="SPEC",
                    help="with --csv: export the current result of this case's target instead of RESULT.h5")
    ap.add_argument("--solver", choices=("dem", "mpm"), default="dem", help="with --case: the target's solver "
                    "(default dem)")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help="with --case: the target's overrides, e.g. --set geometry.inclination_deg=35")
    ap.add_argument("--results", default=None, metavar="DIR", help="with --case: " + RESULTS_HELP)
    return ap


def export_csv_main(a) -> int:
    """``--csv``: one result in the import format (cases.external.export_csv)."""
    from ..external import export_csv
    from ..loader import CaseError
    from ..results import ResultFormatError
    if a.case:
        if a.results_given:
            print("error: give RESULT.h5 or --case, not both", file=sys.stderr)
            return 2
        from ..runner import Target, default_results
        try:
            t = Target(a.case, a.solver, tuple(a.overrides), Path(a.results) if a.results else default_results())
            state, why = t.state()
        except CaseError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if state != "done":
            print(f"error: {t.path}: {state} ({why}); run it first: granbench run {a.case} --solver {a.solver}",
                  file=sys.stderr)
            return 2
        src = t.path
    elif len(a.results) == 1:
        src = Path(a.results[0])
    else:
        print(f"error: --csv exports one result; got {len(a.results)}", file=sys.stderr)
        return 2
    if not src.exists():
        print(f"error: {src}: no such file", file=sys.stderr)
        return 2
    try:
        out, npz, left_out = export_csv(src, a.csv, a.snapshots, who=a.who)
    except (ResultFormatError, CaseError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({out.stat().st_size} bytes) from {src}"
          + (f" and {npz} ({npz.stat().st_size} bytes)" if npz else ""))
    for x in left_out:
        print(f"  left out: {x}")
    return 0


def main(argv=None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    a.results_given = bool(a.results)
    if a.csv:
        return export_csv_main(a)
    if a.snapshots or a.case or a.who:
        ap.error("--snapshots, --who and --case go with --csv")
    if not a.results:
        ap.error("the following arguments are required: RESULT.h5")
    from compare.xdmf import sidecar_path, write_xdmf, xdmf_path

    from ..results import ResultFormatError, read_result, verify_result
    status = 0
    for p in map(Path, a.results):
        if not p.exists():
            print(f"error: {p}: no such file", file=sys.stderr)
            status = 2
            continue
        try:
            r = read_result(p, allow_incomplete=True)
        except ResultFormatError as e:   # "FILE: damaged (…)", "FILE: not a readable HDF5 file (…)", …
            print(f"error: {e}", file=sys.stderr)
            status = 2
            continue
        verdict = verify_result(p)
        if verdict and verdict.startswith("damaged"):
            print(f"error: {p}: {verdict}", file=sys.stderr)
            status = 2
            continue
        links = [q for q in (xdmf_path(p), sidecar_path(p)) if q.is_symlink()]
        if links:
            print(f"error: {links[0]}: refusing symlinked output (symlinks in a results folder are never "
                  "followed); remove it", file=sys.stderr)
            status = 2
            continue
        try:
            out = write_xdmf(p)
        except (OSError, ValueError) as e:
            print(f"error: {p}: could not write its XDMF ({type(e).__name__}: {e})", file=sys.stderr)
            status = 2
            continue
        note = "" if r.completed else " (run did not complete: partial snapshots)"
        if verdict:  # an older writer's file: readable, its data unverifiable
            note += f" (note: {verdict}, not verified)"
        print(f"wrote {out} ({len(r.snapshots)} snapshots; connectivity in {out.with_suffix('.xdmf.h5').name}){note}")
    return status


if __name__ == "__main__":
    sys.exit(main())
