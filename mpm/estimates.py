"""What an MPM run of a case will ask for, before it starts: its time steps, cost per step and speed
bound (the MPM side of :mod:`granbench.cases.limits`, through this package's descriptor,
:mod:`granbench.mpm.descriptor`).

Pure Python over the contract (no Taichi): every process may call it.

Per-step cost (seconds; measured on this project's 2-core machine, one thread): 2-D 0.5–2.8 ms/step
for 900–5 600 points on 9 500–33 000 nodes, 3-D chute_40:paper3d 17.2 ms/step (18 150 points,
189 732 nodes, 6 527 steps in 112 s), modelled as :data:`STEP_S` + (points × :data:`POINT_STEP_S`
+ nodes × :data:`NODE_STEP_S`), × :data:`FACTOR_3D` in 3-D.
"""

from __future__ import annotations

import math

from granbench.cases import derived

STEP_S = 1.0e-4
POINT_STEP_S = 0.25e-6
NODE_STEP_S = 0.02e-6
FACTOR_3D = 2.0


def speed(case) -> float:
    """A speed (m/s) the MPM step will meet: the release speed, a rotating cylinder's wall speed and
    the free-fall speed √(2 g h) over the model's drop h (chute: length × sin θ + sample height;
    bodies: the domain height), the largest, capped at numerics.mpm.max_speed_m_s."""
    g = case.geometry
    v = case.preparation.initial_velocity_m_s if case.preparation.release == "velocity" else 0.0
    for b in case.bodies:
        if b.motion == "rotation" and b.kind == "cylinder":
            v = max(v, abs(b.angular_velocity_rad_s) * b.radius_m)
    h = (g.chute_length_m * math.sin(g.inclination_rad) + g.sample_height_m if g.is_chute
         else g.domain_hi_m[2] - g.domain_lo_m[2])
    return min(max(v, math.sqrt(2.0 * derived.G * h)), case.numerics.mpm.max_speed_m_s)


def steps(case) -> dict | None:
    """run.end_time_s / dt with dt = numerics.mpm.dt_s or the CFL step cfl dx / (c_p + v) at the speed
    of :func:`speed` (at least one step per output time), plus the damped settling (mpm/solver.py: 20 H
    / (cfl dx) steps, H the sample height; bodies: at most the domain height). The dict of
    cases.limits.steps_estimate; None without a continuum block."""
    k, n, out = case.continuum, case.numerics.mpm, case.output
    if k is None:
        return None
    end = case.run.end_time_s
    rows, snaps = derived.output_counts(end, out.timeseries_interval_s, out.snapshot_interval_s)
    cp = derived.p_wave_speed(derived.constrained_modulus(k.youngs_modulus_Pa, k.poisson_ratio),
                              case.material.bulk_density_kg_m3)
    v = speed(case)
    if n.dt_s is not None:
        dt, reason, key, value = n.dt_s, "explicit numerics.mpm.dt_s", "numerics.mpm.dt_s", n.dt_s
    else:
        dt = derived.mpm_cfl_dt(n.cell_size_m, cp, v, n.cfl)
        reason = (f"CFL {n.cfl:g} × cell {n.cell_size_m:g} m / (c_p {cp:.4g} + |v| {v:.3g} m/s); from "
                  f"numerics.mpm.cfl = {n.cfl:g}, numerics.mpm.cell_size_m = {n.cell_size_m:g}, "
                  f"continuum.youngs_modulus_Pa = {k.youngs_modulus_Pa:g}, continuum.poisson_ratio = "
                  f"{k.poisson_ratio:g}")
        key, value = (("continuum.youngs_modulus_Pa", k.youngs_modulus_Pa) if cp > 1.0e4 else
                      ("numerics.mpm.cfl", n.cfl) if n.cfl < 0.01 else
                      ("numerics.mpm.cell_size_m", n.cell_size_m))
    run = max(end / dt, float(rows + snaps))
    prep = 0.0
    if case.preparation.mpm_stress == "settle":
        g = case.geometry
        h = g.sample_height_m if g.is_chute else g.domain_hi_m[2] - g.domain_lo_m[2]
        prep = math.ceil(20.0 * h / (n.cfl * n.cell_size_m))
    what = f"run.end_time_s = {end:g} s" + (" + the damped settling" if prep else "")
    return {"dt": dt, "dt_reason": reason, "run": run, "preparation": prep, "total": run + prep, "what": what,
            "key": key, "value": value}


def step_cost(case) -> tuple[float, str]:
    """(seconds per step, how) of the module docstring's cost model."""
    pts, nodes = derived.mpm_point_and_node_counts(case)
    f = FACTOR_3D if case.numerics.mpm.dim == 3 else 1.0
    per = STEP_S + f * (pts * POINT_STEP_S + nodes * NODE_STEP_S)
    how = (f"{pts:,} points, {nodes:,} nodes: {STEP_S * 1e6:g} µs + {POINT_STEP_S * 1e6:g} µs per point + "
           f"{NODE_STEP_S * 1e6:g} µs per node" + (f", × {f:g} in 3-D" if f != 1.0 else ""))
    return per, how


def speed_bounds(case) -> list[tuple[float, str]]:
    """[(m/s, why)]: the MPM speed limit."""
    v = case.numerics.mpm.max_speed_m_s
    return [(v, f"numerics.mpm.max_speed_m_s = {v:g} m/s (the MPM speed limit)")]
