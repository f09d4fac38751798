"""Memory estimates of a run, from the case before anything is allocated (``granbench show``
prints them; the runner refuses a target above its limit): the DEM grain count, the MPM point and
node counts, the bytes each part holds and the one-line description. Re-exported by
:mod:`cases.derived`.
"""

from __future__ import annotations

import math

from . import bodies
from .mechanics import estimated_particle_count


# ------------------------------------------------------------------ memory
# What a run holds in memory, estimated from the case before anything is allocated (granbench
# show prints it; the runner refuses a target above its limit). Figures:
#  * DEM, per grain: the loop state of dem.system.System (System.nbytes(); benchmarks/README.md,
#    dem-bed N = 5 000–80 000: 694–705 B/grain = particle arrays 177 B + CSR offsets 16 B + one
#    tangential spring per wall 24 B × 5 walls + Verlet pairs 4.4/grain × 88 B), with this case's
#    wall count, the solver's own per-grain arrays (true mass, volume, id: 24 B) and the pair list
#    twice (a rebuild holds the old and the new one); pairs scale with the skin as ((1 + f)/1.2)³
#    about the measured f = skin_fraction = 0.2. RSS growth measured there: 0.78 kB/grain.
#  * MPM, per material point: the packed point array of mpm.sim.MpmSim (2d + 2d² + 4 floats),
#    held three times (Taichi array, the host copy of export_state and its columns), the slab
#    index (2 int32) and the point ids (int64); per grid node 1 + 2d floats; nodes per axis
#    ceil(extent/dx) + 7 (pad 3 each side), extent as in mpm/model_setup.py (_geometry).
#  * snapshots: reading a result back (cases.results.read_result, the reports) loads every
#    snapshot: (end_time / snapshot_interval + 1) × points × the row of cases.results.SNAPSHOT_FIELDS
#    the solver writes (DEM 104 B: position, velocity, ω, mass, volume, radius, id; MPM 144 B:
#    position, velocity, stress 3×3, mass, volume, id), and the time series likewise.
#  * a process base of 0.25 GB (interpreter, numpy, numba/Taichi runtime: dem-bed peak RSS
#    163 MiB at N = 5 000; an MPM worker 128 MiB before its first step).
PROCESS_BASE_BYTES = 0.25e9
DEM_GRAIN_BYTES = 185 + 16 + 24          # particle arrays (material index included) + CSR offsets + solver arrays
DEM_WALL_SPRING_BYTES = 24               # per grain and wall
DEM_PAIRS_PER_GRAIN = 4.4                # at skin_fraction 0.2 (dem-bed)
DEM_PAIR_BYTES = 88
DEM_SNAPSHOT_BYTES = 104
MPM_SNAPSHOT_BYTES = 144
TIMESERIES_ROW_FLOATS = 48               # scalars + per-wall force vectors and components


def output_counts(end_time: float, timeseries_interval: float, snapshot_interval: float) -> tuple[int, int]:
    """(time-series rows, snapshots) of a run: one at t = 0 and one per (started) interval."""
    return (math.ceil(end_time / timeseries_interval - 1e-9) + 1,
            math.ceil(end_time / snapshot_interval - 1e-9) + 1)


def _outputs_bytes(case, points: int, snapshot_row: int) -> tuple[float, float]:
    rows, snaps = output_counts(case.run.end_time_s, case.output.timeseries_interval_s,
                                case.output.snapshot_interval_s)
    return float(snaps) * points * snapshot_row, float(rows) * 8 * (TIMESERIES_ROW_FLOATS
                                                                    + case.output.wall_pressure_bins)


def dem_grain_count(case) -> int:
    """Grains of the DEM sample: the sample mass ρs (1 − n) V over the mean grain mass
    ρs π ⟨d³⟩ / 6 of the size distribution (what dem.packing.draw_diameters draws to), or the
    single sphere (and its fixed target) of ``preparation.dem = single_sphere``."""
    if case.preparation.dem == "single_sphere":
        return 2
    if not case.geometry.is_chute:
        return bodies.sample_count(case)   # counted, not built
    m = case.material
    return estimated_particle_count(case.geometry.sample_volume_m3, m.porosity, m.d_min_m, m.d_max_m,
                                    m.size_distribution)


def dem_memory_estimate(case) -> dict:
    """Bytes a DEM run of ``case`` holds: {"total", "grains", "state", "pairs", "snapshots",
    "timeseries", "base"} (counts for "grains"); figures above."""
    n = dem_grain_count(case)
    if case.geometry.is_chute:
        walls = 5 + (1 if case.geometry.retaining_wall else 0)   # base, 2 lateral, gate, back (+ retaining)
    else:
        walls = len(bodies.primitives(case))
    f = case.numerics.dem.skin_fraction
    pairs = DEM_PAIRS_PER_GRAIN * ((1.0 + f) / 1.2) ** 3
    roll = case.contact.rolling_model
    # rolling resistance: a rolling couple per pair (24 B), type C also a rolling spring per pair and per
    # grain and wall (24 B each: dem.system)
    spring = 2 if roll == "elastic_plastic" else 1
    state = float(n) * (DEM_GRAIN_BYTES + spring * DEM_WALL_SPRING_BYTES * walls)
    pair_bytes = 2.0 * n * pairs * (DEM_PAIR_BYTES + {"none": 0, "constant_torque": 24}.get(roll, 48))
    snaps, ts = _outputs_bytes(case, n, DEM_SNAPSHOT_BYTES)
    total = PROCESS_BASE_BYTES + state + pair_bytes + snaps + ts
    return {"total": total, "grains": n, "state": state, "pairs": pair_bytes, "snapshots": snaps,
            "timeseries": ts, "base": PROCESS_BASE_BYTES}


def mpm_point_and_node_counts(case) -> tuple[int, int]:
    """(material points, grid nodes) of the MPM model: the sample box filled with
    ``particles_per_cell`` points per cell per direction (mpm.sim.fill_box), and the grid over
    the chute up to twice the sample or wall height, padded by 3 cells (mpm/model_setup.py)."""
    g, n = case.geometry, case.numerics.mpm
    dx, dim = n.cell_size_m, n.dim
    h = dx / n.particles_per_cell
    if not g.is_chute:
        # the DEM sample's mass as a bulk bed (volume N π d³/6 / (1 − n)) over the model thickness (a
        # cylinder's length, 2-D) or in 3-D; the grid spans the domain box (x, z; and y in 3-D), padded
        m = case.material
        bulk = dem_grain_count(case) * math.pi * m.d50_m ** 3 / 6.0 / (1.0 - m.porosity)
        lo, hi = g.domain_lo_m, g.domain_hi_m
        if dim == 2:
            thick = n.slice_width_m or next((b.length_m for b in case.bodies if b.kind == "cylinder"), hi[1] - lo[1])
            points = max(int(round(bulk / thick / h ** 2)), 1)
            extents = [hi[0] - lo[0], hi[2] - lo[2]]
        else:
            points = max(int(round(bulk / h ** 3)), 1)
            extents = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
        nodes = 1
        for e in extents:
            nodes *= math.ceil(e / dx) + 2 * 3 + 1
        return points, nodes
    width = n.slice_width_m or g.chute_width_m
    sides = [g.gate_x_m, g.sample_height_m] + ([width] if dim == 3 else [])
    points = 1
    for side in sides:
        points *= max(int(round(side / h)), 1)
    z_top = 2.0 * max(g.sample_height_m, g.wall_height_m or 0.0)
    extents = [g.chute_length_m + dx, z_top + dx] + ([width + 2.0 * dx] if dim == 3 else [])
    nodes = 1
    for e in extents:
        nodes *= math.ceil(e / dx) + 2 * 3 + 1
    return points, nodes


def mpm_memory_estimate(case) -> dict:
    """Bytes an MPM run of ``case`` holds: {"total", "points", "nodes", "state", "grid",
    "snapshots", "timeseries", "base"} (counts for "points" and "nodes"); figures above."""
    n = case.numerics.mpm
    dim = n.dim
    fb = 8 if n.precision == "f64" else 4
    points, nodes = mpm_point_and_node_counts(case)
    state = float(points) * (3 * (2 * dim + 2 * dim * dim + 4) * fb + 2 * 4 + 8)
    grid = float(nodes) * (1 + 2 * dim) * fb
    snaps, ts = _outputs_bytes(case, points, MPM_SNAPSHOT_BYTES)
    total = PROCESS_BASE_BYTES + state + grid + snaps + ts
    return {"total": total, "points": points, "nodes": nodes, "state": state, "grid": grid,
            "snapshots": snaps, "timeseries": ts, "base": PROCESS_BASE_BYTES}


def memory_estimate(case, solver: str) -> dict:
    """The memory estimate of a run of ``case`` by ``solver``: its descriptor's ``memory``
    (:func:`dem_memory_estimate`, :func:`mpm_memory_estimate`); a solver without one: the process
    base alone."""
    from . import solvers
    d = solvers.descriptor(solver)
    if d.memory is None:
        return {"total": PROCESS_BASE_BYTES, "snapshots": 0.0, "timeseries": 0.0, "base": PROCESS_BASE_BYTES,
                "state": 0.0, "unknown": True}
    return d.memory(case)


def describe_memory(est: dict) -> str:
    """One line: total and its parts, e.g. "1.2 GB (1 064 grains: state 0.3 GB, …)"."""
    gb = lambda b: f"{b / 1e9:.3g} GB"  # noqa: E731
    if est.get("unknown"):
        return f"{gb(est['total'])} (the process alone: the solver gives no estimate)"
    if "grains" in est:
        head = f"{est['grains']:,} grains: state {gb(est['state'])}, pairs {gb(est['pairs'])}"
    else:
        head = f"{est['points']:,} points, {est['nodes']:,} grid nodes: points {gb(est['state'])}, grid {gb(est['grid'])}"
    return (f"{gb(est['total'])} ({head}, snapshots {gb(est['snapshots'])}, time series {gb(est['timeseries'])}, "
            f"process {gb(est['base'])})")
