"""What a DEM run of a case will ask for, before it starts: its time steps, cost per step, speed
bounds and thread count (the DEM side of :mod:`granbench.cases.limits`, through this package's
descriptor, :mod:`granbench.dem.descriptor`).

Pure Python over the contract (no numba): every process may call it.

Per-step cost (seconds; measured on this project's 2-core machine, benchmarks/README.md and the
regression results' ``wall_seconds`` / ``steps``): 0.20–0.36 µs per grain-step (chute_40 full 5 005
grains 1.05 ms/step = 4.79e6 particle-steps/s; chute_40:small 1 064 grains 0.20 ms; drum:small 833
grains 0.30 ms; mixer 3 198 grains 0.80 ms), modelled as :data:`STEP_S` + n × :data:`GRAIN_STEP_S`
(× :data:`ROLLING_FACTOR` with rolling resistance, its measured cost).
"""

from __future__ import annotations

import os

from granbench.cases import derived

STEP_S = 1.0e-5
GRAIN_STEP_S = 0.22e-6
ROLLING_FACTOR = 1.22


def dt_source(case, reason: str) -> tuple[str, object, str]:
    """(key, value, inputs): the key (and its value) taken to have set the DEM step, and every key
    the step follows from, with values (the reason text is cases.derived.dem_time_step's)."""
    nd, c, m = case.numerics.dem, case.contact, case.material
    if nd.dt_s is not None:
        return "numerics.dem.dt_s", nd.dt_s, f"numerics.dem.dt_s = {nd.dt_s:g}"
    grain = f"material.d_min_m = {m.d_min_m:g}, material.grain_density_kg_m3 = {m.grain_density_kg_m3:g}"
    if c.model == "hertz_mindlin":
        key, value = "contact.youngs_modulus_Pa", c.youngs_modulus_Pa
        inputs = f"contact.youngs_modulus_Pa = {c.youngs_modulus_Pa:g}, {grain}"
    elif c.form == "visco-elastic":
        key, value = "contact.contact_time_s", c.contact_time_s
        inputs = f"contact.contact_time_s = {c.contact_time_s:g}"
    else:
        key, value = ("contact.ks_N_m", c.ks_N_m) if "tangential" in reason else ("contact.kn_N_m", c.kn_N_m)
        inputs = f"contact.kn_N_m = {c.kn_N_m:g}, contact.ks_N_m = {c.ks_N_m:g}, {grain}"
    inputs += f", numerics.dem.dt_safety = {nd.dt_safety:g}"
    if nd.dt_safety < 0.01:
        key, value = "numerics.dem.dt_safety", nd.dt_safety
    return key, value, inputs


def time_step(case) -> float:
    """The DEM step (s) of the case: cases.derived.dem_time_step (ValueError if refused)."""
    nd = case.numerics.dem
    dt, _, _ = derived.dem_time_step(case.material, case.contact, nd.dt_safety, nd.dt_s, case.grain_materials)
    return dt


def steps(case) -> dict:
    """run.end_time_s / dt, plus at most preparation.settle_max_time_s / dt of settling
    (random_settle; a cached packing skips it). The dict of cases.limits.steps_estimate; ValueError
    where the step is refused."""
    end = case.run.end_time_s
    nd = case.numerics.dem
    dt, reason, _ = derived.dem_time_step(case.material, case.contact, nd.dt_safety, nd.dt_s, case.grain_materials)
    run = end / dt
    p = case.preparation
    prep = p.settle_max_time_s / dt if p.dem == "random_settle" else 0.0
    what = f"run.end_time_s = {end:g} s" + (
        f" + at most preparation.settle_max_time_s = {p.settle_max_time_s:g} s of settling" if prep else "")
    key, value, inputs = dt_source(case, reason)
    return {"dt": dt, "dt_reason": f"{reason}; from {inputs}", "run": run, "preparation": prep,
            "total": run + prep, "what": what, "key": key, "value": value}


def step_cost(case) -> tuple[float, str]:
    """(seconds per step, how) of the module docstring's cost model."""
    n = derived.dem_grain_count(case)
    roll = ROLLING_FACTOR if case.contact.rolling_model != "none" else 1.0
    per = STEP_S + n * GRAIN_STEP_S * roll
    how = f"{n:,} grains: {STEP_S * 1e6:g} µs + {GRAIN_STEP_S * 1e6:g} µs per grain" + (
        f" × {roll:g} (rolling resistance)" if roll != 1.0 else "")
    return per, how


def speed_bounds(case) -> list[tuple[float, str]]:
    """[(m/s, why)]: the DEM speed limit, and the speed at which a surface moves further than the
    allowed overlap within one time step."""
    nd = case.numerics.dem
    out = [(nd.max_speed_m_s, f"numerics.dem.max_speed_m_s = {nd.max_speed_m_s:g} m/s (the DEM speed limit: the "
            "grains it drives would pass it and stop the run)")]
    try:
        dt = time_step(case)
    except (ValueError, ArithmeticError):
        dt = None
    if dt:
        f, d = nd.max_overlap_fraction, case.material.d_min_m
        out.append((f * d / dt, f"faster, it would move more than numerics.dem.max_overlap_fraction {f:g} × "
                    f"material.d_min_m {d:g} m within one DEM step of {dt:.4g} s (a grain overlapped beyond the "
                    "allowed overlap before any force acts)"))
    return out


def threads_error(case):
    """None, or (key, value, rule) when ``numerics.dem.threads`` asks for more threads than numba can
    start on this machine (its cores, or $NUMBA_NUM_THREADS if set): numba refuses that inside the
    worker."""
    n = case.numerics.dem.threads
    if not n:
        return None
    most = int(os.environ.get("NUMBA_NUM_THREADS") or 0) or (os.cpu_count() or 1)
    if n <= most:
        return None
    return ("numerics.dem.threads", n, f"more threads than numba can start here ({most}: "
            + ("$NUMBA_NUM_THREADS" if os.environ.get("NUMBA_NUM_THREADS") else "this machine's cores")
            + "); 0 takes every core (results are bitwise the same for any thread count)")
