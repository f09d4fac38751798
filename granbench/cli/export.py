"""``granbench export RESULT.h5 …``: write an XDMF 3 description, RESULT.xdmf,
beside each result file so that ParaView (or meshio) opens its snapshots as a
time series of moving points with their fields: one grid per snapshot, with its
own Time, Polyvertex topology, Geometry (that snapshot's position_m) and point
attributes (position_m, velocity_m_s, mass_kg, volume_m3 and, where present,
radius_m, angular_velocity_rad_s, stress_Pa, id, colour). No copy of the data: DataItems point into the .h5; only the
Polyvertex connectivity 0…N−1 goes to a small sidecar RESULT.xdmf-connectivity.hdf5 (see
compare/xdmf.py; not .h5, so that a glob such as dem-*.h5 never takes it for a result; the
sidecar an earlier version wrote as RESULT.xdmf.h5 is removed, and skipped with a note when
named). Exit status: 0 written, 2 a file missing or unreadable, or an output refused.

With ``--csv OUT.csv`` it writes instead the one result (RESULT.h5, or the current result of
``--case SPEC --solver dem|mpm``) in the import format of ``granbench import`` (cases/external.py,
README "Importing another code's results"): provenance lines, time and every wall's force vector
in N, kinetic energy, front, mass lost, each value as the shortest decimal that reads back as the
same float64; ``--snapshots OUT.npz`` adds the snapshots (float64 as stored). Importing those
files gives the same measures as the result itself.

Every output follows the rule of cases/outputs.py: it is written as a regular file in a folder
that exists (none is created), through no symbolic link, never onto a device node, a FIFO, a
socket, a folder or the input itself; an existing file is replaced through a temporary file and a
rename, and no temporary file is left on any error. The input must be a regular file too (a FIFO
or a device is refused before it is opened)."""

from __future__ import annotations

import argparse
import contextlib
import os
import shlex
import stat
import sys
from pathlib import Path

from granbench.cases.outputs import OutputError, check_output, kind, os_reason, replacing
from granbench.cases.solvers import names as solver_names
from .options import RESULTS_HELP, folder_arg, folder_error, one_line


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
               "Keep RESULT.xdmf and RESULT.xdmf-connectivity.hdf5 in the folder of RESULT.h5 (relative\n"
               "references).\n\n"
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
    ap.add_argument("--who", default=None, type=one_line,
                    help="with --csv: the '# who:' line (default: granbench export; one line, no control characters)")
    ap.add_argument("--case", default=None, metavar="SPEC",
                    help="with --csv: export the current result of this case's target instead of RESULT.h5")
    ap.add_argument("--solver", choices=solver_names(), default="dem", help="with --case: the target's solver "
                    "(default dem)")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help="with --case: the target's overrides, e.g. --set geometry.inclination_deg=35")
    ap.add_argument("--results", default=None, type=folder_arg, dest="results_dir", metavar="DIR",
                    help="with --case: " + RESULTS_HELP)
    return ap


def input_problem(path) -> str | None:
    """Why ``path`` cannot be read as a result file (None: it can be tried): missing, or not a
    regular file (a FIFO would block the reader, a device never ends). Opens nothing."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "no such file"
    except OSError as e:
        return f"cannot be examined ({os_reason(e)})"
    if not stat.S_ISREG(st.st_mode):
        return f"it is {kind(st.st_mode)}, not a result file"
    return None


def export_csv_main(a) -> int:
    """``--csv``: one result in the import format (cases.external.export_csv), written by the
    output rule (cases.outputs): checked first, then through temporary files and renames."""
    from granbench.cases.external import export_csv
    from granbench.cases.loader import CaseError
    from granbench.cases.results import ResultFormatError
    if a.case:
        if a.results_given:
            print("error: give RESULT.h5 or --case, not both", file=sys.stderr)
            return 2
        from granbench.cases.runner import Target, default_results
        try:
            folder = a.results_dir if a.results_dir is not None else default_results()
            bad = folder_error("--results", folder, write=False)
            if bad:
                print(bad, file=sys.stderr)
                return 2
            t = Target(a.case, a.solver, tuple(a.overrides), folder)
            state, why = t.state()
        except CaseError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if state != "done":
            # the run command that makes exactly this target: its --set pairs and results folder too
            run = ["granbench", "run", a.case, "--solver", a.solver,
                   *[x for kv in a.overrides for x in ("--set", kv)],
                   *(["--results", str(a.results_dir)] if a.results_dir is not None else [])]
            print(f"error: {t.path}: {state} ({why}); run it first: {shlex.join(run)}", file=sys.stderr)
            return 2
        src = t.path
    elif a.results_dir is not None or a.overrides:
        print("error: --results and --set go with --case (a RESULT.h5 names its file)", file=sys.stderr)
        return 2
    elif len(a.results) == 1:
        src = Path(a.results[0])
    else:
        print(f"error: --csv exports one result; got {len(a.results)}", file=sys.stderr)
        return 2
    why = input_problem(src)
    if why:
        print(f"error: {src}: {why}", file=sys.stderr)
        return 2
    if a.snapshots is not None and Path(a.snapshots).suffix != ".npz":
        print(f"error: --snapshots {a.snapshots}: the snapshot file of an export is .npz", file=sys.stderr)
        return 2
    try:
        outs = [("--csv", a.csv)] + ([("--snapshots", a.snapshots)] if a.snapshots is not None else [])
        for opt, path in outs:
            check_output(path, inputs=(src,), option=opt)
        if a.snapshots is not None and os.path.abspath(a.snapshots) == os.path.abspath(a.csv):
            raise OutputError(a.snapshots, "the same file as --csv", "--snapshots")
        with contextlib.ExitStack() as stack:   # written in private temporary files, renamed at the end
            tmp = [stack.enter_context(replacing(path, inputs=(src,), option=opt)) for opt, path in outs]
            _, _, left_out = export_csv(src, tmp[0], tmp[1] if len(tmp) > 1 else None, who=a.who)
        out, npz = Path(a.csv), (Path(a.snapshots) if a.snapshots is not None else None)
    except OutputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (ResultFormatError, CaseError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:   # disk full, read-only folder, …: said plainly, nothing left behind
        print(f"error: --csv {a.csv}: could not write the export: {os_reason(e)}", file=sys.stderr)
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
    if a.csv is not None:
        return export_csv_main(a)
    if a.snapshots is not None or a.case or a.who is not None or a.results_dir is not None or a.overrides:
        ap.error("--snapshots, --who, --case, --set and --results go with --csv")
    if not a.results:
        ap.error("the following arguments are required: RESULT.h5")
    from granbench.compare.xdmf import is_sidecar, sidecar_path, write_xdmf

    from granbench.cases.results import ResultFormatError, read_result, verify_result
    status = 0
    written = set()
    for p in map(Path, a.results):
        if os.path.abspath(p) in written or is_sidecar(p):
            # a glob expanded before the export (old sidecar name RESULT.xdmf.h5, removed by now)
            print(f"skipped {p}: an XDMF connectivity sidecar, not a result")
            continue
        why = input_problem(p)
        if why:
            print(f"error: {p}: {why}", file=sys.stderr)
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
        try:
            out = write_xdmf(p)   # both files by the output rule (cases.outputs): OutputError names the path
        except OutputError as e:
            print(f"error: {e}", file=sys.stderr)
            status = 2
            continue
        except OSError as e:
            print(f"error: {p}: could not write its XDMF: {os_reason(e)}", file=sys.stderr)
            status = 2
            continue
        except ValueError as e:
            print(f"error: {p}: could not write its XDMF: {e}", file=sys.stderr)
            status = 2
            continue
        written.add(os.path.abspath(p.with_suffix(".xdmf.h5")))   # the old sidecar this export removed
        note = "" if r.completed else " (run did not complete: partial snapshots)"
        if verdict:  # an older writer's file: readable, its data unverifiable
            note += f" (note: {verdict}, not verified)"
        print(f"wrote {out} ({len(r.snapshots)} snapshots; connectivity in {sidecar_path(p).name}){note}")
    return status


if __name__ == "__main__":
    sys.exit(main())
