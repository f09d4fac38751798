"""The MPM model of a case before preparation: the grid, the material points and the SimConfig
(walls, their friction, the continuum's material keywords) of a chute case, and of a bodies case
(:mod:`mpm.bodies`: the drum's cylinder and planes, the bed); the geometry the memory estimate
counts (cases.derived.mpm_point_and_node_counts). Re-exported by :mod:`mpm.solver`.
"""
from __future__ import annotations

import numpy as np

from granbench.cases import derived, walls
from granbench.mpm import bodies as mb


def material_config(case) -> dict:
    """The SimConfig keywords of the case's continuum (``continuum.model``): elasticity, then
    Mohr-Coulomb (phi, psi, cohesion) or μ(I) (μs, μ2, I0, d and the grain density ρs of
    material.grain_density_kg_m3, which the inertial number uses)."""
    c = case.continuum
    kw = dict(E=c.youngs_modulus_Pa, nu=c.poisson_ratio, plastic=True, model=c.model)
    if c.model == "mu_i":
        return dict(kw, mu_s=c.mu_s, mu_2=c.mu_2, I0=c.I0, grain_diameter=c.grain_diameter_m,
                    grain_density=case.material.grain_density_kg_m3)
    return dict(kw, phi=c.friction_angle_rad, psi=c.dilatancy_angle_rad, cohesion=c.cohesion_Pa)



def _geometry(case):
    g, n = case.geometry, case.numerics.mpm
    dim, dx = n.dim, n.cell_size_m
    width = n.slice_width_m or g.chute_width_m
    H = g.sample_height_m
    z_top = 2.0 * max(H, g.wall_height_m or 0.0)
    if dim == 2:
        lo = (-dx, -dx)
        hi = (g.chute_length_m, z_top)
        box = ((0.0, 0.0), (g.gate_x_m, H))
    else:
        lo = (-dx, -0.5 * width - dx, -dx)
        hi = (g.chute_length_m, 0.5 * width + dx, z_top)
        box = ((0.0, -0.5 * width, 0.0), (g.gate_x_m, 0.5 * width, H))
    return dim, dx, width, lo, hi, box



def _mu(wall_name: str, material) -> float:
    """The Coulomb coefficient (1) of a chute wall for MPM, from the one wall registry."""
    return walls.wall(wall_name).friction_of(material, "mpm")



def _vec(v3, dim):
    v3 = np.asarray(v3, float)
    return tuple(v3[[0, 2]]) if dim == 2 else tuple(v3)



def build(case):
    """SimConfig, points and initial state for a case (before preparation)."""
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box

    if not case.geometry.is_chute:
        return build_bodies(case, mb.plan(case))
    g, m, c, n = case.geometry, case.material, case.continuum, case.numerics.mpm
    dim, dx, width, lo, hi, box = _geometry(case)
    rho = derived.bulk_density(m.grain_density_kg_m3, m.porosity)
    if n.shape != "quadratic_bspline":
        raise ValueError(f"numerics.mpm.shape {n.shape!r} is not implemented")
    lateral_mu = None
    if dim == 3:
        lateral_mu = 0.0 if n.lateral_boundary == "smooth" else _mu("lateral_left", m)
    elif n.lateral_boundary != "smooth":
        raise ValueError("numerics.mpm.lateral_boundary = 'frictional' needs dim = 3 "
                         "(a plane-strain slice has no lateral walls to rub against)")
    cfg = SimConfig(
        dim=dim, dx=dx, lo=lo, hi=hi, pad=3, gravity=_vec((0.0, 0.0, -derived.G), dim),
        density=rho, **material_config(case),
        transfer=n.transfer, flip_blend=n.flip_blend,
        mu_base=_mu("base", m), mu_back=_mu("back", m),
        mu_retaining=_mu("retaining", m) if g.retaining_wall else None,
        # without a retaining wall (mu_retaining None: the wall is off) its position is never read
        retaining_x=g.wall_x_m if g.retaining_wall else 0.0, retaining_h=g.wall_height_m if g.retaining_wall else 0.0,
        retaining_thickness=2.0 * dx,
        mu_gate=_mu("gate", m), gate_x=g.gate_x_m,
        mu_lateral=lateral_mu, lateral_half_width=0.5 * width,
        pressure_bins=case.output.wall_pressure_bins if g.retaining_wall else 0,
        thickness=width if dim == 2 else 1.0,
    )
    x, vol = fill_box(box[0], box[1], dx, n.particles_per_cell, thickness=width, dim=dim)
    sim = MpmSim(cfg, len(x))
    sim.set_particles(x, vol)
    M = derived.constrained_modulus(c.youngs_modulus_Pa, c.poisson_ratio)
    cp = derived.p_wave_speed(M, rho)
    info = {"rho": rho, "c_p": cp, "width": width, "n_points": len(x), "grid_nodes": sim.nn.tolist()}
    return sim, info



def build_bodies(case, plan):
    """SimConfig, points and state of a bodies case (2-D, :mod:`mpm.bodies`) before preparation;
    the cylinder is held at rest (``bodies_at_rest``) until :func:`release`."""
    from granbench.mpm.sim import CylinderWall, MpmSim, PlaneWall, SimConfig

    m, c, n = case.material, case.continuum, case.numerics.mpm
    if n.shape != "quadratic_bspline":
        raise ValueError(f"numerics.mpm.shape {n.shape!r} is not implemented")
    if n.lateral_boundary != "smooth":
        raise ValueError("numerics.mpm.lateral_boundary = 'frictional' needs dim = 3 "
                         "(a plane-strain slice has no lateral walls to rub against)")
    dx = n.cell_size_m
    w = mb.thickness(case, plan)
    lo, hi = mb.grid_box(case)
    rho = derived.bulk_density(m.grain_density_kg_m3, m.porosity)
    cb = case.bodies[plan.cylinder]
    xz = lambda v: (float(v[0]), float(v[2]))   # noqa: E731 — lab (x, y, z) → the model's (x, z)
    omega = 0.0
    if cb.motion == "rotation":
        omega = float(cb.angular_velocity_rad_s) * float(np.sign(cb.axis[1]))
    cyl = CylinderWall(centre=xz(cb.point_m), radius=float(cb.radius_m), mu=float(cb.friction), omega=omega,
                       start=float(cb.start_time_s), ramp=float(cb.ramp_time_s), torque_centre=xz(cb.centre))
    planes = tuple(PlaneWall(point=xz(case.bodies[i].point_m), normal=xz(case.bodies[i].normal),
                             mu=float(case.bodies[i].friction), torque_centre=xz(case.bodies[i].centre))
                   for i in plan.planes)
    pad = 3
    cfg = SimConfig(
        dim=2, dx=dx, lo=lo, hi=hi, pad=pad, gravity=_vec(case.geometry.gravity, 2),
        density=rho, **material_config(case),
        transfer=n.transfer, flip_blend=n.flip_blend, mu_base=None, thickness=w,
        cylinder=cyl, planes=planes, bodies_at_rest=True,
    )
    origin = np.asarray(lo, float) - pad * dx            # node 0 of MpmSim's grid
    bed = mb.bed(case, plan, origin, dx, n.particles_per_cell, w)
    sim = MpmSim(cfg, len(bed.x))
    sim.set_particles(bed.x, bed.vol)
    M = derived.constrained_modulus(c.youngs_modulus_Pa, c.poisson_ratio)
    cp = derived.p_wave_speed(M, rho)
    slots = {plan.cylinder: 0}
    slots.update({i: 1 + q for q, i in enumerate(plan.planes)})
    info = {"rho": rho, "c_p": cp, "width": w, "n_points": len(bed.x), "grid_nodes": sim.nn.tolist(),
            "bed": bed, "plan": plan, "slots": slots, "y_mid": mb.mid_plane_y(case, plan),
            "wall_speed": abs(omega) * float(cb.radius_m)}
    return sim, info

