"""``granbench export RESULT.h5 …``: write an XDMF 3 description, RESULT.xdmf,
beside each result file so that ParaView (or meshio) opens its snapshots as a
time series of moving points with their fields: one grid per snapshot, with its
own Time, Polyvertex topology, Geometry (that snapshot's position_m) and point
attributes (position_m, velocity_m_s, mass_kg, volume_m3 and, where present,
radius_m, angular_velocity_rad_s, stress_Pa, id, colour). No copy of the data: DataItems point into the .h5; only the
Polyvertex connectivity 0…N−1 goes to a small sidecar RESULT.xdmf.h5 (see
compare/xdmf.py). Exit status: 0 written, 2 a file missing or unreadable."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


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
               "Keep RESULT.xdmf and RESULT.xdmf.h5 in the folder of RESULT.h5 (relative references).")
    ap.add_argument("results", nargs="+", metavar="RESULT.h5", help="result file(s) written by a solver run")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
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
