"""Synthetic result files of the bodies cases with known answers (tests, building a report before
the solvers exist). Written through :class:`cases.results.ResultWriter`, so they are ordinary
result files (``extra.synthetic = True``; the report says SYNTHETIC).

- **drum** (:func:`write_drum`): a bed in the drum's cross-section — a square lattice of grains
  (DEM, spacing d, replicated along the drum length) or of material points (MPM, spacing
  cell/ppc, one plane-strain layer) whose free surface is a layer of grains (points) spaced d
  along a straight line; the interior stays one d (perpendicular) below it, so the highest top of
  every surface column is a surface grain and the planted angle is recovered exactly. The bed is
  flat and at rest until the drum starts, then turns rigidly with the drum (φ = ω ∫s dt) until its
  surface reaches the planted angle θ, where it stays (steady avalanching, positions frozen). The
  drive torque is the moment balance of that bed, −M g (x_cm − x_c) (compare/bodies.py), at every
  row, plus white noise and a slow 2 Hz avalanche ripple; torque vector −D ŷ, force (0, 0, −M g),
  power ω s(t) D.
- **mixer** (:func:`write_mixer`): a bed of grains on a square lattice in the vessel, at rest;
  the blades' drive torque s(t) D_ss (1 + noise) plus a blade-passing ripple, the vessel's axial
  reaction torque the same with other noise. Colours: x > 0 → 1 at t = 0; after the blades start
  each grain takes a random colour (probability p) with probability q(t) = 1 − exp(−(t − t0)/τ)
  (a fixed random draw per grain): Lacey's M goes from 0 to ≈ 1 − (1 − q)².
- **sphere pairs** (:func:`write_sphere_pair`): each free sphere falls from rest at the case's drop
  height, bounces with its pair's e_n (compare.bodies.pair_restitution) after a contact of the
  case's t_c (gap = −δ sin(πτ/t_c), δ = v_in t_c/π), in exact ballistic flights, until a flight
  would last less than 4 rows; then it rests. Apex heights h_k = e_n^(2k) h_0 exactly.
"""

from __future__ import annotations

import math

import numpy as np

from granbench.cases.solvers import descriptor
from granbench.cases import load_case
from granbench.cases.bodies import reference_direction, rotate, sample, speed_factor, travel, unit
from granbench.cases.derived import G, sphere_mass
from granbench.cases.results import ResultWriter, body_column

from . import bodies as B



def _discrete(solver: str) -> bool:
    """Whether the registered ``solver``'s points are grains (its descriptor's kind), not material points."""
    return descriptor(solver).kind == "discrete"

def _writer(path, case, solver, width, dt):
    return ResultWriter(path, case=case, solver=solver, solver_version=f"synthetic-{solver}-bodies-1",
                        numerics={"synthetic": True, "solver": solver}, dt=dt, dt_reason="synthetic",
                        channel_width_m=width, extra={"synthetic": True})


# ------------------------------------------------------------------ drum
def bed_section(R: float, spacing: float, r: float, b: float):
    """(h, v) (n,) m of a flat bed in a circle of radius R about the origin: surface grains at
    v = b − r every ``spacing`` along h, interior lattice sites (spacing) at least ``spacing`` below
    them; all centres within R − r of the origin. ``r`` = grain radius (0 for material points)."""
    k = np.arange(-int(R / spacing) - 1, int(R / spacing) + 2)
    H, V = np.meshgrid(k * spacing, k * spacing, indexing="ij")
    H, V = H.ravel(), V.ravel()
    inside = np.hypot(H, V) <= R - r
    interior = inside & (V <= b - r - spacing + 1e-12)
    hs = k * spacing + 0.5 * spacing
    vs = np.full(len(hs), b - r)
    ok = np.hypot(hs, vs) <= R - r
    return np.concatenate([H[interior], hs[ok]]), np.concatenate([V[interior], vs[ok]])


def _fill_level(R, spacing, r, per_point, target):
    """The surface height b whose bed holds ``target`` (count or mass; ``per_point`` each)."""
    lo, hi = -R, R
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        n = len(bed_section(R, spacing, r, mid)[0]) * per_point
        lo, hi = (mid, hi) if n < target else (lo, mid)
    return hi


def write_drum(path, solver: str = "dem", spec: str = "drum:small", *, angle_deg: float | None = None,
               noise: float = 0.15, ripple: float = 0.05, seed: int = 0):
    """A synthetic drum result (module docstring); returns (path, truth) with truth keys
    angle_deg, drive_torque_Nm (the planted plateau), bed_mass_kg, points, froude."""
    case = load_case(spec)
    drum = next(b for b in case.bodies if b.kind == "cylinder" and b.motion == "rotation")
    m, out = case.material, case.output
    R, L, w = float(drum.radius_m), float(drum.length_m), float(drum.angular_velocity_rad_s)
    axis, c = unit(drum.axis), np.asarray(drum.centre, float)
    d, r = m.d50_m, 0.5 * m.d50_m
    angle_deg = (25.0 if _discrete(solver) else 22.0) if angle_deg is None else angle_deg
    th = math.radians(angle_deg)
    rng = np.random.default_rng(seed)
    n_case = len(sample(case).pos)
    m_grain = sphere_mass(d, m.grain_density_kg_m3)
    ys = np.arange(0.0002 + r, L - r + 1e-12, d) if _discrete(solver) else np.array([0.5 * L])
    if _discrete(solver):
        b = _fill_level(R, d, r, len(ys), n_case)
        h, v = bed_section(R, d, r, b)
        mass1 = m_grain
    else:
        sp = case.numerics.mpm.cell_size_m / case.numerics.mpm.particles_per_cell
        mass1 = m.bulk_density_kg_m3 * sp * sp * L          # a plane-strain point of thickness L
        b = _fill_level(R, sp, 0.0, mass1, n_case * m_grain)
        h, v = bed_section(R, sp, 0.0, b)
    hh, vv = B.section_axes(axis)
    flat = np.concatenate([c + np.outer(h, hh) + np.outer(v, vv) + y * axis for y in ys])
    n = len(flat)
    mass = np.full(n, mass1)
    colour = ((flat - c) @ hh > 0).astype(np.int64)
    g_vec = case.geometry.gravity

    def phi(t):
        return min(th, w * travel(t, drum.start_time_s, drum.ramp_time_s))

    def state(t):
        pos = rotate(flat, c, axis, phi(t))
        s = speed_factor(t, drum.start_time_s, drum.ramp_time_s)
        vel = s * w * np.cross(axis, pos - c)
        return pos, vel

    steady_pos = rotate(flat, c, axis, th)
    D_ss = B.moment_balance_torque(steady_pos, mass, c, axis, g_vec)
    width = L
    dt = 5e-5
    wr = _writer(path, case, solver, width, dt)
    t_rows = np.arange(0.0, case.run.end_time_s + 1e-9, out.timeseries_interval_s)
    M = float(mass.sum())
    for t in t_rows:
        pos, vel = state(t)
        s = speed_factor(t, drum.start_time_s, drum.ramp_time_s)
        D = B.moment_balance_torque(pos, mass, c, axis, g_vec)
        if t > 0:
            D += s * D_ss * (noise * rng.normal() + ripple * math.sin(2 * math.pi * 2.0 * t))
        row = {"time_s": t, "kinetic_energy_J": float(0.5 * np.sum(mass * np.sum(vel ** 2, axis=1))),
               "front_x_m": float(pos[:, 0].max()), "mass_lost_kg": 0.0}
        if _discrete(solver):
            row["kinetic_energy_rot_J"] = 0.0
        row[body_column(drum.name, "torque_Nm")] = -D * axis + (rng.normal(0, 0.02 * abs(D_ss), 3) * (1 - np.abs(axis))
                                                                if t > 0 else 0.0)
        row[body_column(drum.name, "force_N")] = np.array([0.0, 0.0, -M * G]) if t > 0 else np.zeros(3)
        row[body_column(drum.name, "power_W")] = w * s * D
        wr.append_timeseries(**row)
    for t in np.arange(0.0, case.run.end_time_s + 1e-9, out.snapshot_interval_s):
        pos, vel = state(t)
        f = {"position_m": pos, "velocity_m_s": vel, "mass_kg": mass,
             "volume_m3": mass / (m.grain_density_kg_m3 if _discrete(solver) else m.bulk_density_kg_m3),
             "id": np.arange(n)}
        if _discrete(solver):
            f.update(radius_m=np.full(n, r), angular_velocity_rad_s=np.zeros((n, 3)), colour=colour)
        else:
            depth = np.clip(b - (pos - c) @ np.array([0, 0, 1.0]), 0, None)
            f["stress_Pa"] = -np.einsum("i,jk->ijk", m.bulk_density_kg_m3 * G * depth, np.eye(3))
        wr.write_snapshot(float(t), **f)
    p = wr.close(completed=True, steps=int(round(case.run.end_time_s / dt)))
    return p, {"angle_deg": angle_deg, "drive_torque_Nm": D_ss, "bed_mass_kg": M, "points": n,
               "froude": w * w * R / G}


# ------------------------------------------------------------------ mixer
def write_mixer(path, spec: str = "mixer:small", *, torque_Nm: float = 1.5e-3, noise: float = 0.3,
                ripple: float = 0.1, tau_mix_s: float = 0.4, seed: int = 0):
    """A synthetic mixer result (DEM; module docstring); returns (path, truth) with truth keys
    drive_torque_Nm, lacey_start (0), lacey_end_expected, points."""
    case = load_case(spec)
    vessel = next(b for b in case.bodies if b.kind == "cylinder")
    blades = next(b for b in case.bodies if b.kind == "blades")
    m, out = case.material, case.output
    d, r = m.d50_m, 0.5 * m.d50_m
    R = float(vessel.radius_m)
    rng = np.random.default_rng(seed)
    n_case = len(sample(case).pos)
    k = np.arange(-int(R / d) - 1, int(R / d) + 2)
    X, Y = np.meshgrid((k + 0.5) * d, (k + 0.5) * d, indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    ok = np.hypot(X, Y) <= R - r
    layer = np.column_stack([X[ok], Y[ok]])
    nz = int(math.ceil(n_case / len(layer)))
    pos = np.concatenate([np.column_stack([layer, np.full(len(layer), r + 0.0005 + j * d)]) for j in range(nz)])
    n = len(pos)
    mass = np.full(n, sphere_mass(d, m.grain_density_kg_m3))
    c0 = (pos[:, 0] > 0).astype(np.int64)
    p_all = float(c0.mean())
    u = rng.random(n)
    c_rand = (rng.random(n) < p_all).astype(np.int64)
    w = float(blades.angular_velocity_rad_s)
    a = unit(blades.axis)
    t0 = blades.start_time_s

    def q(t):
        return 0.0 if t <= t0 else 1.0 - math.exp(-(t - t0) / tau_mix_s)

    wr = _writer(path, case, "dem", 2 * R, 5e-5)
    f_blade = blades.count * w / (2 * math.pi)          # blade-passing frequency (Hz)
    M = float(mass.sum())
    for t in np.arange(0.0, case.run.end_time_s + 1e-9, out.timeseries_interval_s):
        s = speed_factor(t, blades.start_time_s, blades.ramp_time_s)
        D = s * torque_Nm * (1.0 + noise * rng.normal() + ripple * math.sin(2 * math.pi * f_blade * t))
        Dv = s * torque_Nm * (1.0 + 0.5 * noise * rng.normal())
        vel = 0.3 * s * w * np.cross(a, pos)
        row = {"time_s": t, "kinetic_energy_J": float(0.5 * np.sum(mass * np.sum(vel ** 2, axis=1))),
               "kinetic_energy_rot_J": 0.0, "front_x_m": float(pos[:, 0].max()), "mass_lost_kg": 0.0}
        row[body_column(blades.name, "torque_Nm")] = -D * a
        row[body_column(blades.name, "force_N")] = rng.normal(0, 0.01 * M * G, 3) * s
        row[body_column(blades.name, "power_W")] = w * s * D
        row[body_column(vessel.name, "torque_Nm")] = Dv * unit(vessel.axis)
        row[body_column(vessel.name, "force_N")] = np.array([0.0, 0.0, -M * G]) if t > 0 else np.zeros(3)
        row[body_column(vessel.name, "power_W")] = 0.0
        wr.append_timeseries(**row)
    for t in np.arange(0.0, case.run.end_time_s + 1e-9, out.snapshot_interval_s):
        s = speed_factor(t, blades.start_time_s, blades.ramp_time_s)
        colour = np.where(u < q(t), c_rand, c0)
        wr.write_snapshot(float(t), position_m=pos, velocity_m_s=0.3 * s * w * np.cross(a, pos), mass_kg=mass,
                          volume_m3=mass / m.grain_density_kg_m3, radius_m=np.full(n, r),
                          angular_velocity_rad_s=np.zeros((n, 3)), id=np.arange(n), colour=colour)
    p = wr.close(completed=True, steps=int(round(case.run.end_time_s / 5e-5)))
    qe = q(case.run.end_time_s)
    return p, {"drive_torque_Nm": torque_Nm, "lacey_start": 0.0, "lacey_end_expected": 1 - (1 - qe) ** 2,
               "points": n, "blade_axis": tuple(a), "e1": tuple(reference_direction(a))}


# ------------------------------------------------------------------ sphere pairs
def bounce_history(t, h0: float, e: float, t_c: float, g: float = G):
    """(gap (rows,) m, vz (rows,) m/s, apexes) of a sphere dropped from rest at gap h0 (module
    docstring); rows at the times ``t`` (uniform)."""
    t = np.asarray(t, float)
    dt = float(t[1] - t[0])
    gap, vz = np.empty(len(t)), np.zeros(len(t))
    rest = g * t_c * t_c / (math.pi ** 2)          # a static overlap of the contact spring, m
    gap[:] = -rest
    t_land = math.sqrt(2 * h0 / g)
    m = t < t_land
    gap[m], vz[m] = h0 - 0.5 * g * t[m] ** 2, -g * t[m]
    now, v_in, apexes = t_land, g * t_land, [h0]
    while True:
        v_out = e * v_in
        T = 2 * v_out / g
        if T < 4 * dt or now + t_c + T > t[-1]:
            break
        m = (t >= now) & (t < now + t_c)
        tau = t[m] - now
        gap[m] = -(v_in * t_c / math.pi) * np.sin(math.pi * tau / t_c)
        cs = np.cos(math.pi * tau / t_c)
        vz[m] = -v_in * cs * np.where(cs >= 0, 1.0, e)     # leaves at e·v_in (the position is the sine)
        now += t_c
        m = (t >= now) & (t < now + T)
        tau = t[m] - now
        gap[m], vz[m] = v_out * tau - 0.5 * g * tau ** 2, v_out - g * tau
        apexes.append(v_out ** 2 / (2 * g))
        now += T
        v_in = v_out
    m = t >= now
    if now < t[-1]:
        gap[m], vz[m] = -rest, 0.0
    return gap, vz, np.array(apexes)


def write_sphere_pair(path, spec: str = "sphere_pair", *, seed: int = 0):
    """A synthetic sphere-pair result (DEM); returns (path, truth) with truth keys e_n (per pair),
    apexes (per pair, m)."""
    case = load_case(spec)
    p, m, out = case.preparation, case.material, case.output
    r = 0.5 * m.d50_m
    t_c = case.contact.contact_time_s or 1e-4
    t = np.arange(0.0, case.run.end_time_s + 1e-12, out.timeseries_interval_s)
    k = p.pairs
    es = [B.pair_restitution(case, j) for j in range(k)]
    hist = [bounce_history(t, p.drop_height_m, e, t_c) for e in es]
    x = np.arange(k) * (p.pair_spacing_m or 0.0)
    mass1 = sphere_mass(m.d50_m, m.grain_density_kg_m3)
    wr = _writer(path, case, "dem", m.d50_m, 1e-6)
    for i, ti in enumerate(t):
        tp = np.column_stack([x, np.zeros(k), [hh[0][i] + 2 * r for hh in hist]])
        tv = np.column_stack([np.zeros(k), np.zeros(k), [hh[1][i] for hh in hist]])
        wr.append_timeseries(time_s=ti, kinetic_energy_J=float(0.5 * mass1 * np.sum(tv[:, 2] ** 2)),
                             kinetic_energy_rot_J=0.0, front_x_m=float(x.max() + 0.0), mass_lost_kg=0.0,
                             tracked_position_m=tp, tracked_velocity_m_s=tv)
    for ts in np.arange(0.0, case.run.end_time_s + 1e-12, out.snapshot_interval_s):
        i = int(round(ts / out.timeseries_interval_s))
        pos = np.zeros((2 * k, 3))
        vel = np.zeros((2 * k, 3))
        pos[0::2, 0] = x
        pos[1::2, 0] = x
        pos[1::2, 2] = [hh[0][i] + 2 * r for hh in hist]
        vel[1::2, 2] = [hh[1][i] for hh in hist]
        wr.write_snapshot(float(ts), position_m=pos, velocity_m_s=vel, mass_kg=np.full(2 * k, mass1),
                          volume_m3=np.full(2 * k, mass1 / m.grain_density_kg_m3), radius_m=np.full(2 * k, r),
                          angular_velocity_rad_s=np.zeros((2 * k, 3)), id=np.arange(2 * k),
                          colour=np.full(2 * k, -1))
    path = wr.close(completed=True, steps=int(round(case.run.end_time_s / 1e-6)))
    return path, {"e_n": es, "apexes": [hh[2] for hh in hist], "t_c": t_c}
