"""Upper bounds on what a case asks of a run, checked before anything is allocated (issue 24).

Three kinds, each enforced in one place:

* **Case validation** (the loader calls these; machine-independent, so a case valid here is
  valid everywhere): the grains of a bodies lattice, counted from its box and spacing before it
  is built (:func:`sample_error`, :data:`MAX_LATTICE_GRAINS`); every length of a case at most
  :data:`MAX_LENGTH_M` (``cases.loader._check_range``); the speed of a body's surface and of the
  release against the solvers' speed limits and the DEM step (:func:`motion_error`).
* **Run resources** (the runner checks these for every target before any worker starts,
  :meth:`cases.runner.Target.check_memory`; ``granbench show`` prints them): the memory estimate
  of cases.derived against :func:`memory_limit` (and a report's results together,
  :func:`results_memory_error`), the DEM thread count numba can start, the number of time
  steps (:func:`steps_estimate`: run + preparation) against ``numerics.<solver>.max_steps``
  (default :data:`DEFAULT_MAX_STEPS`), and the estimated wall time (steps × a per-step cost
  from the grain or point count, :func:`wall_time_estimate`) against
  ``numerics.<solver>.max_hours`` (default :data:`DEFAULT_MAX_HOURS`). Both keys are execution
  resources, outside every hash (cases.schema.EXECUTION_KEYS), like ``max_memory_GB``.
* **Command-line counts** (``--seeds``, sweep points, calibration domains, bench sizes): bounded by
  the commands with the constants here.

Per-step costs: each solver's cost model (its descriptor's ``step_cost``: dem/estimates.py,
mpm/estimates.py, with the measurements they were fitted to). The model is within a factor 1.6
of every run it was fitted to but one (an MPM run on a loaded machine, 1.9× slower than the
model); a machine with more cores is faster, which only makes the limit safer. Nothing a run holds grows with its step count (MPM keeps one dt per output
interval), so the steps enter the time estimate, not the memory one.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from . import bodies, derived, solvers

# ------------------------------------------------------------------ bounds
MAX_LENGTH_M = 1.0e4
"""Every length of a case (unit m: sizes, coordinates, gaps), m: 10 km, far beyond any laboratory or
field case here; it keeps every count derived from lengths (grains, points, nodes) a finite number."""
MIN_SIZE_M = 1.0e-7
"""The least grain diameter and MPM cell size, m (0.1 µm; the smallest grains of the library are
20 µm): smaller ones make the masses and counts underflow or overflow in floating point."""
MAX_LATTICE_GRAINS = 2_000_000
"""Grains of a bodies case's lattice: the loader's t = 0 check builds every grain (measured: 2 million
grains validate in 3.7 s at 0.33 GB peak) and a DEM run needs ≈ 1 kB per grain and 0.44 s per step on 2
cores (a 1 s flow at dt = 5e-5 s: 2.4 hours); the library's largest lattice has 3 322 grains."""
DEFAULT_MAX_STEPS = 1.0e8
"""Time steps of one run (preparation included) unless ``numerics.<solver>.max_steps`` says more: about
80 × the longest run of the library and its calibration (a 16 s calibration flow: 1 280 000 steps;
chute_40 DEM: 240 000 + at most 240 000 of settling), and about a day of a 5 000-grain DEM run."""
DEFAULT_MAX_HOURS = 24.0
"""Estimated wall hours of one run unless ``numerics.<solver>.max_hours`` says more: a day of this
project's 2-core machine (the full-size library runs take 2–10 minutes)."""
REF_DT_S = 1.0e-6
"""A time step of 1 µs, the smallest of the library (sphere_pair): when the run's duration would fit
the step bound at this step, a refusal blames the time step's key; otherwise the duration's."""
MAX_SEEDS = 100
"""``granbench report --seeds``: ensemble members per solver (each a full run; the baselines use 6,
and 100 seeds give a standard deviation to ± 7 %)."""
MAX_SWEEP_POINTS = 10_000
"""``granbench sweep``: points of the grid's Cartesian product (each a run per solver), the bound
one ``start:stop:step`` range already has."""
MAX_JOBS = 256
"""``-j/--jobs``: runs at once (each a worker process with its own memory)."""

# ------------------------------------------------------------------ case validation
def sample_error(case):
    """None, or (key, value, rule) when a bodies case's t = 0 sample (the lattice) would hold more
    than :data:`MAX_LATTICE_GRAINS` grains, counted without building it (cases.bodies.lattice_count)."""
    p, m = case.preparation, case.material
    if case.geometry.is_chute or p.dem != "lattice":
        return None
    n = bodies.sample_count(case)
    if n <= MAX_LATTICE_GRAINS:
        return None
    poly = p.lattice_sizes == "distribution"
    d = m.d_max_m if poly else m.d50_m
    side = [h - lo for lo, h in zip(p.lattice_lo_m, p.lattice_hi_m)]
    return ("preparation.lattice_hi_m", list(p.lattice_hi_m),
            f"the lattice box from preparation.lattice_lo_m = {list(p.lattice_lo_m)} ({' × '.join(f'{s:.4g}' for s in side)}"
            f" m) at a centre spacing of {d + p.lattice_gap_m:.4g} m (material.{'d_max_m' if poly else 'd50_m'} = "
            f"{d:g} + preparation.lattice_gap_m = {p.lattice_gap_m:g}) holds {n:,} grains; at most "
            f"{MAX_LATTICE_GRAINS:,} are allowed (each is built for the t = 0 check, and a DEM run needs about "
            f"1 kB per grain): a smaller box or a larger spacing")


def _axis_distance(x, centre, axis) -> float:
    """Distance (m) of the point ``x`` from the axis through ``centre`` along ``axis``."""
    a = [float(v) for v in axis]
    na = math.sqrt(sum(v * v for v in a))
    r = [float(xi) - float(ci) for xi, ci in zip(x, centre)]
    s = sum(ri * ai for ri, ai in zip(r, a)) / na
    perp = [ri - s * ai / na for ri, ai in zip(r, a)]
    return math.sqrt(sum(v * v for v in perp))


def _reach(case, b) -> tuple[float, str]:
    """(R, what): the largest distance (m) from body ``b``'s rotation axis of any of its points that
    a grain can touch (an upper bound: a shell's and a blade's axis ends plus their radius, a
    sphere's centre plus its radius, a panel's corners, a plane's part inside the domain box)."""
    c, ax = b.centre, b.axis
    if b.kind in ("cylinder", "blades"):
        p0 = [float(v) for v in b.point_m]
        n = math.sqrt(sum(float(v) ** 2 for v in b.axis))
        p1 = [p + b.length_m * float(a) / n for p, a in zip(p0, b.axis)]
        r = max(_axis_distance(p0, c, ax), _axis_distance(p1, c, ax)) + b.radius_m
        return r, "the shell" if b.kind == "cylinder" else "the blade tips"
    if b.kind == "sphere":
        return _axis_distance(b.point_m, c, ax) + b.radius_m, "the sphere's farthest point"
    if b.kind == "panel":
        p0, u, v = b.point_m, b.edge_u_m, b.edge_v_m
        corners = [[p + i * a + j * w for p, a, w in zip(p0, u, v)] for i in (0, 1) for j in (0, 1)]
        return max(_axis_distance(q, c, ax) for q in corners), "the panel's farthest corner"
    lo, hi = case.geometry.domain_lo_m, case.geometry.domain_hi_m
    corners = [[(hi if (k >> i) & 1 else lo)[i] for i in range(3)] for k in range(8)]
    return max(_axis_distance(q, c, ax) for q in corners), "the plane's farthest point inside the domain box"


def _speed_bounds(case) -> list[tuple[float, str]]:
    """[(bound m/s, why)] of the solvers that run the case (each one's descriptor: its speed limit, and
    for DEM the speed at which a surface moves further than the allowed overlap within one step)."""
    out = []
    for s in case.run.solvers:
        d = solvers.descriptor(s)
        if d.speed_bounds is not None:
            out.extend(d.speed_bounds(case))
    return out


def motion_error(case):
    """None, or (key, value, rule) for the first prescribed motion that cannot run: a body whose
    surface speed |V| + |ω| R, or a release velocity, exceeds :func:`_speed_bounds`."""
    bounds = _speed_bounds(case)
    if not bounds:
        return None
    lim, why = min(bounds, key=lambda x: x[0])
    p = case.preparation
    if p.release == "velocity" and p.initial_velocity_m_s > lim:
        return ("preparation.initial_velocity_m_s", p.initial_velocity_m_s,
                f"must not exceed {lim:.4g} m/s: {why}")
    for i, b in enumerate(case.bodies):
        if b.motion == "rotation":
            w = abs(b.angular_velocity_rad_s)
            r, what = _reach(case, b)
            speed = w * r
            key, value, how = (f"bodies[{i}].angular_velocity_rad_s", b.angular_velocity_rad_s,
                               f"|ω| R = {w:.4g} rad/s × {r:.4g} m, R the distance of {what} from the rotation axis")
        elif b.motion == "translation":
            speed = math.sqrt(sum(v * v for v in b.velocity_m_s))
            key, value, how = f"bodies[{i}].velocity_m_s", list(b.velocity_m_s), "|V|"
        else:
            continue
        if not speed <= lim:
            return (key, value, f"body {b.name!r} would move its surface at up to {speed:.4g} m/s ({how}); at most "
                    f"{lim:.4g} m/s: {why}")
    return None


# ------------------------------------------------------------------ memory (the runner's limit of cases.derived's estimate)
MEMORY_FRACTION = 0.5   # of this machine's memory, the default limit of a run's estimate


def machine_memory() -> tuple[float, str]:
    """(bytes, what) of the memory this process can have: the physical memory
    (``os.sysconf``), or the cgroup's ``memory.max`` where that is lower."""
    total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    what = "physical memory"
    try:
        raw = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if raw != "max" and 0 < float(raw) < total:
            total, what = float(raw), "the cgroup memory limit"
    except (OSError, ValueError):
        pass
    return total, what


def memory_limit(case, solver: str, max_memory_GB: float | None = None) -> tuple[float, str]:
    """(bytes, where it comes from) of the memory a run may need: ``max_memory_GB`` (the
    command line's ``--max-memory``), else the case's ``numerics.<solver>.max_memory_GB``, else
    :data:`MEMORY_FRACTION` of :func:`machine_memory`."""
    if max_memory_GB is not None:
        return max_memory_GB * 1e9, f"--max-memory {max_memory_GB:g}"
    own = getattr(case.numerics, solver).max_memory_GB
    if own is not None:
        return own * 1e9, f"numerics.{solver}.max_memory_GB = {own:g}"
    total, what = machine_memory()
    return MEMORY_FRACTION * total, f"{MEMORY_FRACTION:g} × {total / 1e9:.3g} GB {what}"


def memory_error(case, solver: str, max_memory_GB: float | None = None) -> str | None:
    """Why a run of ``case`` by ``solver`` is refused for memory, or None if its estimate
    (:func:`cases.derived.memory_estimate`) fits under :func:`memory_limit`."""
    est = derived.memory_estimate(case, solver)
    limit, how = memory_limit(case, solver, max_memory_GB)
    if est["total"] <= limit:
        return None
    return (f"{solver}: estimated memory {derived.describe_memory(est)} exceeds the limit {limit / 1e9:.3g} GB "
            f"({how}); raise it with numerics.{solver}.max_memory_GB in the case (or --set "
            f"numerics.{solver}.max_memory_GB=GB) or granbench run --max-memory GB")


def results_memory_error(targets, what: str, max_memory_GB: float | None = None) -> str | None:
    """Why reading the results of ``targets`` together would not fit (None: it fits): a report holds
    every result it analyses whole (compare.metrics.RunAnalysis keeps its Result: snapshots and time
    series), so ``granbench report --seeds N`` needs the sum of their output estimates
    (:func:`cases.derived.memory_estimate` "snapshots" + "timeseries") plus one process base, under
    :func:`memory_limit`. ``what`` names the request in the message (e.g. "--seeds 100")."""
    targets = list(targets)
    if not targets:
        return None
    total, parts = derived.PROCESS_BASE_BYTES, {}
    for t in targets:
        est = derived.memory_estimate(t.case, t.solver)
        parts[t.solver] = parts.get(t.solver, 0.0) + est["snapshots"] + est["timeseries"]
        total += est["snapshots"] + est["timeseries"]
    limit, how = memory_limit(targets[0].case, targets[0].solver, max_memory_GB)
    if total <= limit:
        return None
    split = ", ".join(f"{s} {b / 1e9:.3g} GB" for s, b in sorted(parts.items()))
    return (f"{what}: the {len(targets)} results to analyse hold an estimated {total / 1e9:.3g} GB together ({split}: "
            f"every snapshot and time series is read whole) above the limit {limit / 1e9:.3g} GB ({how}): fewer "
            "ensemble members, or longer output intervals")



# ------------------------------------------------------------------ steps and wall time
def steps_estimate(case, solver: str) -> dict | None:
    """Time steps of a run of ``case`` by ``solver``: {"dt" (s), "dt_reason", "run", "preparation",
    "total" (steps, floats), "what" (text), "key", "value" (what set dt)}; None where the step cannot
    be computed (a configured dt above its stability bound: the solver refuses it, naming it) or the
    solver's descriptor gives no estimate. The solver's own ``steps`` (dem/estimates.py: the run and
    at most the settling time over dt; mpm/estimates.py: the run at the CFL step and the damped
    settling)."""
    d = solvers.descriptor(solver)
    if d.steps is None:
        return None
    try:
        return d.steps(case)
    except (ValueError, ArithmeticError):
        return None


def wall_time_estimate(case, solver: str, steps: dict | None = None) -> dict | None:
    """Estimated wall time of a run: {"seconds", "per_step" (s), "how" (text)} from
    :func:`steps_estimate` and the solver's per-step cost model (its descriptor's ``step_cost``);
    None without steps or a cost model."""
    steps = steps if steps is not None else steps_estimate(case, solver)
    d = solvers.descriptor(solver)
    if steps is None or d.step_cost is None:
        return None
    per, how = d.step_cost(case)
    return {"seconds": steps["total"] * per, "per_step": per, "how": how}


def time_limits(case, solver: str) -> tuple[float, str, float, str]:
    """(max steps, where from, max hours, where from): ``numerics.<solver>.max_steps`` /
    ``max_hours`` of the case, else :data:`DEFAULT_MAX_STEPS` / :data:`DEFAULT_MAX_HOURS`."""
    own = getattr(case.numerics, solver)
    s, h = own.max_steps, own.max_hours
    return (s if s is not None else DEFAULT_MAX_STEPS,
            f"numerics.{solver}.max_steps = {s:g}" if s is not None else "the default",
            h if h is not None else DEFAULT_MAX_HOURS,
            f"numerics.{solver}.max_hours = {h:g}" if h is not None else "the default")


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return f"{seconds} s"
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= size * (2 if unit == "days" else 1):
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def run_time_error(case, solver: str):
    """None, or (key, value, rule) when a run of ``case`` by ``solver`` needs more time steps than
    ``numerics.<solver>.max_steps`` allows, or an estimated wall time above ``max_hours``; ``key`` is
    the one to blame (the time step's source, or run.end_time_s when the duration alone is too long)
    or None for the wall time. Checked by the runner before any worker starts."""
    st = steps_estimate(case, solver)
    if st is None:
        return None
    max_steps, s_how, max_hours, h_how = time_limits(case, solver)
    if not st["total"] <= max_steps:
        dur = st["total"] * st["dt"]
        key, value = (st["key"], st["value"]) if dur / REF_DT_S <= max_steps else ("run.end_time_s", case.run.end_time_s)
        return (key, value, f"{solver}: {st['total']:.4g} time steps ({st['what']} at dt = {st['dt']:.4g} s: "
                f"{st['dt_reason']}) exceed the limit of {max_steps:.4g} steps ({s_how}); a run this long cannot "
                f"finish: fix the time step or the duration, or raise the limit deliberately with "
                f"numerics.{solver}.max_steps in the case (--set numerics.{solver}.max_steps={_up(st['total'])})")
    wt = wall_time_estimate(case, solver, st)
    if wt is not None and not wt["seconds"] <= max_hours * 3600.0:
        return (None, None, f"{solver}: estimated wall time {_duration(wt['seconds'])} ({st['total']:.4g} steps at "
                f"dt = {st['dt']:.4g} s × {wt['per_step'] * 1e3:.3g} ms per step for {wt['how']}) exceeds the limit "
                f"of {max_hours:g} h ({h_how}); raise it deliberately with numerics.{solver}.max_hours in the case "
                f"(--set numerics.{solver}.max_hours={_up(wt['seconds'] / 3600.0)})")
    return None


def threads_error(case, solver: str):
    """None, or (key, value, rule) when ``numerics.<solver>.threads`` asks for more threads than the
    solver can start on this machine (its descriptor's ``threads_error``; DEM: numba refuses more than
    the cores inside the worker, Taichi runs any thread count)."""
    d = solvers.descriptor(solver)
    return None if d.threads_error is None else d.threads_error(case)


def _up(x: float) -> str:
    """A round number above ``x`` (2 significant digits), for the message's example."""
    if not math.isfinite(x) or x <= 0:
        return "N"
    e = math.floor(math.log10(x)) - 1
    return f"{math.ceil(x / 10 ** e) * 10 ** e:.3g}"


def describe_run_estimate(case, solver: str) -> list[str]:
    """Lines for ``granbench show``: the steps and wall-time estimate of a solver's run and its limits."""
    st = steps_estimate(case, solver)
    if st is None:
        return [f"  {solver}: no estimate (the configured time step is refused by the solver, or it gives none)"]
    max_steps, s_how, max_hours, h_how = time_limits(case, solver)
    wt = wall_time_estimate(case, solver, st) or {"seconds": math.nan, "per_step": math.nan, "how": "no cost model"}
    prep = f" + {st['preparation']:.4g} of preparation (at most)" if st["preparation"] else ""
    ok_s = "within" if st["total"] <= max_steps else "ABOVE"
    ok_h = "within" if wt["seconds"] <= max_hours * 3600.0 else "ABOVE"
    return [f"  {solver}: dt {st['dt']:.4g} s; {st['run']:.4g} steps of the run{prep} = {st['total']:.4g} steps, "
            f"{ok_s} the limit {max_steps:.4g} ({s_how}; numerics.{solver}.max_steps)",
            f"       ≈ {_duration(wt['seconds'])} wall ({wt['per_step'] * 1e3:.3g} ms per step, {wt['how']}), "
            f"{ok_h} the limit {max_hours:g} h ({h_how}; numerics.{solver}.max_hours)"]


def print_run_estimate(case) -> None:
    """Print the run estimate of every solver of the case (``granbench show``)."""
    print("\nrun time (estimate; granbench run refuses a solver above its limits)")
    for solver in case.run.solvers:
        for line in describe_run_estimate(case, solver):
            print(line)
