"""Synthetic result files with known answers, for compare's tests and for
building a report before the solvers exist. Written through the shared
:class:`cases.results.ResultWriter`, so they are ordinary result files.

The force history is a known shape (``pulse``): zero before the arrival time
t_a, then a static part S(1 − e^(−s/τ_s)) plus an impact pulse P(s/τ)e^(1 − s/τ),
s = t − t_a, plus Gaussian noise. The points: a sample box whose points slide
with accelerations growing towards the front (the mass elongates), and which,
once past the wall, are placed — at rest — in a wedge against the wall with a
slope ``deposit_slope_deg`` (a known dead zone).
"""

from __future__ import annotations

import math

import numpy as np

from granbench.cases.solvers import descriptor
from granbench.cases import load_case
from granbench.cases.results import ResultWriter
from granbench.cases.walls import REPORTED



def _discrete(solver: str) -> bool:
    """Whether the registered ``solver``'s points are grains (its descriptor's kind), not material points."""
    return descriptor(solver).kind == "discrete"

def pulse(t, t_arrival: float, peak_part: float, static: float, tau: float = 0.04, tau_s: float = 0.03):
    """The known force shape (kN/m): S(1 − e^(−s/τ_s)) + P (s/τ) e^(1 − s/τ), s = max(t − t_a, 0)."""
    s = np.clip(np.asarray(t, float) - t_arrival, 0.0, None)
    return static * (1.0 - np.exp(-s / tau_s)) + peak_part * (s / tau) * np.exp(1.0 - s / tau)


def write_synthetic(path, solver: str = "dem", spec: str = "chute_40:small", *, accel_m_s2: float = 3.0,
                    stretch: float = 0.6, peak_part_kN_m: float = 0.6, static_kN_m: float = 0.25,
                    noise_kN_m: float = 0.02, deposit_slope_deg: float = 30.0, seed: int = 0,
                    spacing_m: float | None = None, end_time_s: float | None = None, dt_s: float = 1e-5):
    """Write a synthetic result file and return (path, truth dict)."""
    case = load_case(spec)
    g, m, out = case.geometry, case.material, case.output
    rng = np.random.default_rng(seed)
    rho = m.bulk_density_kg_m3
    if _discrete(solver):
        width = g.chute_width_m
        sp = spacing_m or m.d50_m
        ny = max(1, int(round(width / sp)))
        ys = (np.arange(ny) + 0.5) / ny * width - width / 2
    else:
        width = case.numerics.mpm.slice_width_m or g.chute_width_m
        sp = spacing_m or case.numerics.mpm.cell_size_m / case.numerics.mpm.particles_per_cell * 2
        ys = np.array([0.0])
    nx, nz = int(round(g.gate_x_m / sp)), int(round(g.sample_height_m / sp))
    X, Y, Z = np.meshgrid((np.arange(nx) + 0.5) * sp, ys, (np.arange(nz) + 0.5) * sp, indexing="ij")
    p0 = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    n = len(p0)
    mass = np.full(n, rho * g.gate_x_m * g.sample_height_m * width / n)
    vol = mass / (m.grain_density_kg_m3 if _discrete(solver) else rho)
    a_i = accel_m_s2 * (1.0 + stretch * p0[:, 0] / g.gate_x_m)
    x_wall = g.wall_x_m
    # arrival: the front point reaches the wall
    i_front = int(np.argmax(p0[:, 0] + 0 * a_i))
    t_arr = math.sqrt(2 * (x_wall - p0[i_front, 0]) / a_i[i_front])
    tan_b = math.tan(math.radians(deposit_slope_deg))
    u = rng.random(n)
    cell_area = g.gate_x_m * g.sample_height_m / n   # x–z area per point
    end = end_time_s or case.run.end_time_s
    truth = {"t_arrival": t_arr, "peak_part": peak_part_kN_m, "static": static_kN_m, "width": width,
             "deposit_slope_deg": deposit_slope_deg}

    def state(t):
        xv = p0[:, 0] + 0.5 * a_i * t * t
        v = np.zeros((n, 3))
        pos = p0.copy()
        moving = xv < x_wall
        pos[moving, 0] = xv[moving]
        v[moving, 0] = a_i[moving] * t
        passed = np.nonzero(~moving)[0]
        if len(passed):
            order = passed[np.argsort(-p0[passed, 0], kind="stable")]    # first to arrive first
            rank = np.arange(1, len(order) + 1)
            H = np.sqrt(2 * rank * cell_area * tan_b)
            z = u[order] * H
            pos[order, 0] = x_wall - (H - z) / tan_b - 0.5 * sp * rng.random(len(order))
            pos[order, 2] = z + 0.5 * sp
            if _discrete(solver):
                v[order] = rng.normal(0, 0.005, (len(order), 3))
        return pos, v, moving

    edges = np.linspace(0.0, g.wall_height_m, out.wall_pressure_bins + 1)
    zc = 0.5 * (edges[1:] + edges[:-1])
    numerics = {"synthetic": True, "solver": solver}
    w = ResultWriter(path, case=case, solver=solver, solver_version=f"synthetic-{solver}-1", numerics=numerics,
                     dt=dt_s, dt_reason="synthetic", channel_width_m=width, wall_pressure_edges_m=edges,
                     extra={"synthetic": True})
    t_rows = np.arange(0.0, end + 1e-9, out.timeseries_interval_s)
    F = pulse(t_rows, t_arr, peak_part_kN_m, static_kN_m) + np.where(
        t_rows > t_arr, rng.normal(0, noise_kN_m, len(t_rows)), 0.0)
    for t, f in zip(t_rows, F):
        pos, v, moving = state(t)
        row = {"time_s": t, "kinetic_energy_J": float(0.5 * np.sum(mass * np.sum(v * v, axis=1))),
               "front_x_m": float(pos[:, 0].max()), "mass_lost_kg": 0.0}
        for wall in REPORTED:
            row[f"force_{wall}_N"] = np.zeros(3)
        row["force_retaining_N"] = np.array([f * 1e3 * width, 0.0, 0.1 * f * 1e3 * width])
        row["force_base_N"] = np.array([0.3, 0.0, -1.0]) * mass.sum() * 9.81 * math.cos(g.inclination_rad)
        H = g.wall_height_m
        shape = np.clip(1 - zc / (0.6 * H), 0, None)
        shape = shape / max(np.sum(shape * np.diff(edges)), 1e-12)
        row["wall_pressure_Pa"] = f * 1e3 * shape
        w.append_timeseries(**row)
    for t in np.arange(0.0, end + 1e-9, out.snapshot_interval_s):
        pos, v, _ = state(t)
        fields = {"position_m": pos, "velocity_m_s": v, "mass_kg": mass, "volume_m3": vol, "id": np.arange(n)}
        if _discrete(solver):
            fields["radius_m"] = np.full(n, sp / 2)
        else:
            fields["stress_Pa"] = np.tile(-np.eye(3) * 100.0, (n, 1, 1))
        w.write_snapshot(float(t), **fields)
    steps = int(round(end / dt_s))
    p = w.close(completed=True, steps=steps)
    return p, truth
