"""Derived quantities: pure functions of case values, SI units throughout.

Each function states its formula and, where it is not textbook-obvious, its
source. Both solvers and the compare module take these from here, so that a
formula exists once.

The formulas live by concern in :mod:`cases.mechanics` (gravity, masses, continuum, incline),
:mod:`cases.contact_law` (the DEM contact law and time step), :mod:`cases.estimates_memory`
(memory estimates) and :mod:`cases.derived_summary` (``granbench show``); this module re-exports
every one of their names, so ``cases.derived.<name>`` stays the one way to reach them.
"""

from __future__ import annotations

from .mechanics import (  # noqa: F401 (re-exported)
    G, bulk_density, bulk_modulus, constrained_modulus, effective_mass, estimated_particle_count, k0_elastic,
    k0_jaky, mc_triaxial_stress_ratio, mean_cubed_diameter, mpm_cfl_dt, p_wave_speed, particle_mass_range,
    rankine_ka, rankine_kp, rolling_acceleration, shear_modulus, sliding_acceleration, slip_time_on_flat,
    sphere_mass)
from .contact_law import (  # noqa: F401 (re-exported)
    HERTZ_TC_FACTOR, MIN_RESTITUTION_CLAMPED, _clamped_phase, _omegas, contact_duration,
    contact_duration_clamped, contact_parameters, damping_ratio_from_restitution, dashpot_coefficient,
    dem_critical_dt, dem_time_step, hertz_clamped_restitution, hertz_contact_duration, hertz_effective_moduli,
    hertz_normal_damping, rayleigh_time_step, restitution_clamped, restitution_overlap, tsuji_beta,
    viscoelastic_normal, viscoelastic_tangential)
from .estimates_memory import (  # noqa: F401 (re-exported)
    DEM_GRAIN_BYTES, DEM_PAIR_BYTES, DEM_PAIRS_PER_GRAIN, DEM_SNAPSHOT_BYTES, DEM_WALL_SPRING_BYTES,
    MPM_SNAPSHOT_BYTES, PROCESS_BASE_BYTES, TIMESERIES_ROW_FLOATS, _outputs_bytes, dem_grain_count,
    dem_memory_estimate, describe_memory, memory_estimate, mpm_memory_estimate, mpm_point_and_node_counts,
    output_counts)
from .derived_summary import contact_summary, summary  # noqa: F401 (re-exported)
