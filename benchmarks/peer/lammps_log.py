"""Running LAMMPS and reading its log: the "Loop time" lines (particle-steps/s) and the thermo tables
of :mod:`benchmarks.peer.lammps_chute`'s input (moved out of it: it held the generator and writer too).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

LOOP_RE = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms", re.M)
HEADER_ALIASES = {"Step": "step", "Atoms": "atoms", "KinEng": "ke", "c_rot": "rot", "v_ke_sphere": "ke_sphere"}


def parse_log(text: str) -> dict:
    """The thermo tables and "Loop time" lines of a LAMMPS log.

    Returns {"thermo": {column: np.ndarray} over all runs (a row repeated at the seam of two runs
    is kept once), "runs": [{"loop_s", "procs", "steps", "atoms", "particle_steps_per_s",
    "thermo": {column: array} of that run}], "version": the first line's "LAMMPS (…)"}.
    Columns are renamed: Step → step, Atoms → atoms, KinEng → ke, c_rot → rot, v_ke_sphere →
    ke_sphere; others keep LAMMPS's header."""
    lines = text.splitlines()
    runs, cur, names = [], None, None
    version = next((ln.strip() for ln in lines if ln.startswith("LAMMPS (")), None)
    for ln in lines:
        s = ln.split()
        if s and s[0] == "Step" and cur is None:
            names = [HEADER_ALIASES.get(c, c) for c in s]
            cur = []
            continue
        if cur is not None:
            m = LOOP_RE.match(ln)
            if m:
                t, p, st, na = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
                arr = np.array(cur, float).reshape(-1, len(names)) if cur else np.zeros((0, len(names)))
                runs.append({"loop_s": t, "procs": p, "steps": st, "atoms": na,
                             "particle_steps_per_s": na * st / t if t > 0 else float("nan"),
                             "thermo": {c: arr[:, k] for k, c in enumerate(names)}})
                cur = None
                continue
            try:
                row = [float(v) for v in s]
            except ValueError:
                continue            # a warning line inside the table
            if len(row) == len(names):
                cur.append(row)
    thermo = {}
    if runs:
        cols = list(runs[0]["thermo"])
        allrows = np.concatenate([np.stack([r["thermo"][c] for c in cols], axis=1) for r in runs])
        _, first = np.unique(allrows[:, cols.index("step")], return_index=True)
        allrows = allrows[np.sort(first)]
        thermo = {c: allrows[:, k] for k, c in enumerate(cols)}
    return {"thermo": thermo, "runs": runs, "version": version}


def find_lmp() -> str | None:
    """The LAMMPS executable on PATH (Debian: ``lmp``; other builds: lmp_serial, lmp_mpi)."""
    for name in ("lmp", "lmp_serial", "lmp_mpi"):
        p = shutil.which(name)
        if p:
            return p
    return None


def run_lammps(folder, ranks: int = 1, lmp: str | None = None, mpirun: str | None = None,
               timeout: float | None = None, log_name: str = "log.lammps") -> dict:
    """Run ``in.chute`` in ``folder`` with ``ranks`` MPI ranks (``mpirun -np ranks``; 1 rank runs the
    executable directly) and parse its log (:func:`parse_log`). Returns that dict plus "command",
    "log" (path) and "wall_s". Raises FileNotFoundError when no LAMMPS (or, for ranks > 1, no
    mpirun) is on PATH and RuntimeError when LAMMPS fails."""
    import time
    folder = Path(folder)
    lmp = lmp or find_lmp()
    if lmp is None:
        raise FileNotFoundError("no LAMMPS executable on PATH (lmp, lmp_serial, lmp_mpi); Debian: apt-get install lammps")
    cmd = [lmp, "-in", "in.chute", "-log", log_name, "-screen", "none", "-nocite"]
    env = dict(os.environ)
    if int(ranks) > 1:
        mpirun = mpirun or shutil.which("mpirun")
        if mpirun is None:
            raise FileNotFoundError("ranks > 1 needs mpirun on PATH")
        cmd = [mpirun, "-np", str(int(ranks)), "--bind-to", "core"] + cmd
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")          # Open MPI refuses root without these
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    log = folder / log_name
    text = log.read_text() if log.exists() else ""
    if proc.returncode != 0 or "ERROR" in text:
        tail = "\n".join((text or proc.stdout + proc.stderr).splitlines()[-15:])
        raise RuntimeError(f"LAMMPS failed (rc {proc.returncode}): {' '.join(cmd)}\n{tail}")
    out = parse_log(text)
    out.update(command=" ".join(cmd), log=str(log), wall_s=wall)
    return out


def steady_ke(thermo: dict, start: int, stop: int | None = None, column: str = "ke_sphere") -> dict:
    """Mean, std and the drift of ``column`` over steps [start, stop] of a thermo table: {"mean",
    "std", "n", "first_half", "second_half", "window": (start, stop)} (the halves' means show
    whether the window is steady)."""
    st = thermo["step"]
    stop = int(st.max()) if stop is None else int(stop)
    sel = (st >= start) & (st <= stop)
    v = thermo[column][sel]
    if len(v) < 2:
        raise ValueError(f"fewer than 2 thermo rows in steps {start}–{stop}")
    h = len(v) // 2
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(len(v)),
            "first_half": float(v[:h].mean()), "second_half": float(v[h:].mean()), "window": (int(start), stop)}
