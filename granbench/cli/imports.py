"""``granbench import FILE.csv --name NAME``: bring another code's or an experiment's wall-force
history (and optionally its particle / material-point snapshots) into a granbench result file, as
solver ``external:NAME``, so that compare, reports, sweep tables and baselines measure it with the
same filter and definitions as DEM and MPM.

FILE.csv: ``# key: value`` provenance lines (required: case, code, version, who), then a header
whose columns carry their units in brackets (``time [s]``, ``retaining Fx [N]``,
``retaining normal [kN/m]``, …), then one row per time: README "Importing another code's results"
and cases/external.py give the format. The result goes to
``<results>/external/<case>/<NAME>-<case hash>.h5``. Exit status: 0 imported, 2 bad input (the
message names the file, line, column, key and value) or an import of that name exists (--force)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from granbench.cases.loader import CaseError
from .options import RESULTS_HELP, folder_arg, folder_error

EPILOG = """examples:
  granbench import yade_chute40.csv --name yade
  granbench import flume.csv --name flume-test --case chute_40 --snapshots piv.csv
  granbench import run35.csv --name liggghts --case chute_40:small --set geometry.inclination_deg=35
  granbench export results/chute_40__small/dem-<key>.h5 --csv ours.csv    # our own result, same format

the smallest file:
  # case: chute_40:small
  # code: YADE
  # version: 2023.02a
  # who: A. Researcher
  time [s],retaining normal [kN/m]
  0.0,0.0
  0.005,0.0
  ...
"""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench import", description=__doc__, epilog=EPILOG,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", metavar="FILE.csv", help="the force file (the import format: see above)")
    ap.add_argument("--name", required=True,
                    help="what to call the other code: 1-64 of a-z, 0-9, '_', '-' (e.g. yade, flume-test); "
                         "the result's solver is external:NAME")
    ap.add_argument("--case", default=None, metavar="SPEC",
                    help="the case the data are for, replacing the file's '# case:' line (e.g. chute_40:small)")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help="a case override after the file's '# overrides:', validated like a case file; "
                         "repeatable, e.g. --set geometry.inclination_deg=35")
    ap.add_argument("--snapshots", default=None, metavar="FILE.npz|FILE.csv",
                    help="particle / material-point snapshots in the chute frame (NPZ arrays time_s, "
                         "position_m_<k>, velocity_m_s_<k>, mass_kg_<k>, …; or CSV snapshot_time [s], x [m], …)")
    ap.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)
    ap.add_argument("--force", action="store_true", help="replace an existing import of this name and case")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    from granbench.cases.external import import_external
    from granbench.cases.runner import default_results
    results = Path(a.results) if a.results else default_results()
    bad = folder_error("--results", results)
    if bad:
        print(bad, file=sys.stderr)
        return 2
    try:
        rep = import_external(a.file, a.name, results, case_spec=a.case, overrides=a.overrides,
                              snapshots=a.snapshots, force=a.force)
    except CaseError as e:   # ExternalError, ExternalFormatError: file, line, column, key, value
        print(f"error: {e}", file=sys.stderr)
        return 2
    for w in rep.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"imported {a.file} as {rep.solver} for {rep.case_label} (import hash {rep.case_hash}): {rep.path}")
    print(f"  {rep.rows} rows, {rep.snapshots} snapshot(s)"
          + (f"; not given (NaN): {', '.join(rep.not_given)}" if rep.not_given else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
