"""μ(I) calibration, the case side: the periodic inclined flows of a chute case's grains, and the
calibrated variants written back into a case file (issue 14, item 4).

Imports nothing of the project but the contract (cases/*); the measurement and the fit live in
:mod:`compare.calibration`, the command in :mod:`granbench.cli.calibrate`. It lives in granbench/cli, not
beside the contract in cases/*.py, on purpose: every cases/*.py file is part of every result's key
(cases.runner.sources.contract_files: what a run executes), and no run executes this module, so an
edit here must not make every result of the project stale.

The flow case (:func:`flow_case_text`) is a bodies case (``geometry.kind = "bodies"``) with

* the chute's grains: the same ``[material]`` (density, d50, d_min, d_max, size distribution; the
  chute-wall frictions are dropped, each body has its own) and the same ``[contact]`` block verbatim;
* ``geometry.periodic_x`` over a length L (default 16 d50) and ``geometry.inclination_deg`` = θ, set
  per flow by an override ``geometry.inclination_deg=θ`` (a runner target per angle, as ``granbench
  sweep`` makes them: cached by the key of the case's physics + numerics);
* a width W across y (default 4 d50) between two frictionless planes y = 0 and y = W (a frictionless
  side wall carries no shear along x, so the flow is a slice of a wide layer, with some layering
  next to the walls; W = 4 d50 keeps the grain count down);
* a rough base: a plane z = 0 (friction = the chute's grain–base friction) covered by one hexagonal
  layer of glued grains (``preparation.lattice_fixed_below_m``). The lattice is spaced for d_max and
  every grain — glued or free — gets its diameter drawn from the chute's size distribution with the
  case's seed (``preparation.lattice_sizes = "distribution"``): the tops of the glued layer then lie
  at random heights (z = d_max/2 + r_i, spread (d_max − d_min)/2) over a pattern of holes that small
  grains fall into, so the base is neither a flat nor a regular plane, and the free grains are
  polydisperse, which keeps the sheared layer from crystallising (a monodisperse d50 lattice does);
* the free grains: the lattice above the glued layer, up to a box height chosen so that the layer,
  once compacted to a solid fraction of about 0.58, is ``depth_d50`` (default 12) d50 deep above the
  base roughness; released at rest at t = 0 (it collapses from the loose lattice, then accelerates
  down the incline and either stops, reaches a steady uniform flow, or keeps accelerating).

Cost (chute_40, measured on this project's 2-core machine): 1 032 grains (44 glued), a layer
12.1–14.1 d50 deep once flowing; the chute contact (k_n = 4e5 N/m on 9.4 mm grains) sets
dt = 1.25e-5 s, so a 12 s flow is 960 000 steps: ≈ 130 s alone on one thread (7.6e6
particle-steps/s), 250–470 s when two run side by side on a machine shared with other work
(the 6 default flows: 15 min with -j 2, 21 min with the machine loaded by other runs).
Over the window (the last third, 8–12 s) the mean velocity of its halves agrees within 2–5 % at
23–31° (steady by compare.calibration's criterion), but the kinetic energy still rises 8–15 %
across it: a slow approach (about +1 %/s in velocity); --end-time 20 is the stricter choice.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from granbench.cases.bodies import lattice_count
from granbench.cases.loader import CaseError, NO_VALUE, read_toml

FLOW_SUFFIX = "_muI_flow"
MARK_BEGIN = "# >>> granbench calibrate: μ(I) variants (generated; replaced by the next --write) >>>"
MARK_END = "# <<< granbench calibrate: μ(I) variants <<<"
VARIANTS = ("mu_i", "small_mu_i")


@dataclass(frozen=True)
class FlowGeometry:
    """Sizes of the periodic flow cell in units of d50, and the run schedule (s)."""

    length_d50: float = 16.0          # periodic length along x
    width_d50: float = 5.0            # between the frictionless side walls
    depth_d50: float = 12.0           # target flowing depth above the base roughness
    end_time_s: float = 12.0          # simulated time after release (steady by ≈ 6 s at 27°)
    snapshot_interval_s: float = 0.05
    timeseries_interval_s: float = 0.01
    packing_fraction: float = 0.58    # the solid fraction assumed to size the box (checked afterwards)


def _fmt(v) -> str:
    """A TOML value (floats with repr precision, so the file reads back exactly)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"non-finite value {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_fmt(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _table(name: str, d: dict) -> str:
    lines = [f"[{name}]"] + [f"{k} = {_fmt(v)}" for k, v in d.items() if v is not None]
    return "\n".join(lines) + "\n"


def flow_name(case, geo: "FlowGeometry | None" = None) -> str:
    """The flow case's name, and so its results folder: ``grains_<hash>_muI_flow``, the hash of
    what the flows depend on — the material, the contact block and the flow geometry — so that
    cases with the same grains (chute_30 and chute_40) share their calibration runs."""
    import hashlib
    import json
    geo = FlowGeometry() if geo is None else geo
    key = json.dumps({"material": dataclasses.asdict(case.material), "contact": dataclasses.asdict(case.contact),
                      "flow": dataclasses.asdict(geo)}, sort_keys=True, default=str)
    return f"grains_{hashlib.sha256(key.encode()).hexdigest()[:10]}{FLOW_SUFFIX}"


def flow_tables(case, geo: FlowGeometry = FlowGeometry()) -> dict:
    """The flow case of ``case`` (a chute case) as a dict of TOML tables (module docstring);
    ``geometry.inclination_deg`` is a placeholder (20°) that each flow's override sets."""
    m, c = case.material, case.contact
    if not case.geometry.is_chute:
        raise CaseError(case.source, "geometry.kind", case.geometry.kind, "granbench calibrate needs a chute case "
                        "(its grains are calibrated; a bodies case has no chute base)")
    d50, dmax = m.d50_m, m.d_max_m
    L, W = geo.length_d50 * d50, geo.width_d50 * d50
    gap = 0.02 * dmax                                       # surface gap of the loose lattice
    a = dmax + gap
    dz = a * math.sqrt(2.0 / 3.0)
    # solid per lattice layer = sites per layer (counted on the real lattice: narrow boxes hold fewer
    # rows than the ideal density says) × the mean grain volume (π/6) E[d³] of the distribution
    if m.size_distribution == "uniform_volume":
        # number density ∝ d⁻³ on [d_min, d_max]: E[d³] = ln(dmax/dmin) / ((dmin⁻² − dmax⁻²)/2)
        ed3 = (math.log(dmax / m.d_min_m) / (0.5 * (m.d_min_m ** -2 - dmax ** -2))) if dmax > m.d_min_m else dmax ** 3
    else:
        ed3 = (dmax ** 4 - m.d_min_m ** 4) / (4.0 * (dmax - m.d_min_m)) if dmax > m.d_min_m else dmax ** 3
    two = lattice_count([0.0, 0.0, 0.0], [L, W, dmax + dz + 1e-9], dmax, gap)   # two layers (A and B), counted
    if two == 0:    # a cell narrower than a grain (granbench calibrate refuses it first, naming the option)
        raise CaseError(case.source, None, NO_VALUE, f"the flow cell {L:.4g} × {W:.4g} m holds no grain of d_max = "
                        f"{dmax:g} m: make it longer and wider")
    solid_per_layer = 0.5 * two * (math.pi / 6.0) * ed3
    layers = max(2, math.ceil(geo.depth_d50 * d50 * L * W * geo.packing_fraction / solid_per_layer))
    lat_hi_z = dmax + layers * dz + 1e-9                    # the glued layer + `layers` free ones
    dom_hi_z = max(4.0 * lat_hi_z, lat_hi_z + 20 * dmax)    # grains thrown above it would be lost: never
    fixed_below = 0.5 * dmax + 0.5 * dz                     # the first layer only (its centres at d_max/2)
    mat = dict(grain_density_kg_m3=m.grain_density_kg_m3, porosity=m.porosity, d50_m=d50, d_min_m=m.d_min_m,
               d_max_m=dmax, size_distribution=m.size_distribution)
    # the whole contact block, every key the case has (a contact model or rolling resistance included)
    contact = {f.name: getattr(c, f.name) for f in dataclasses.fields(c) if getattr(c, f.name) is not None}
    mu_base = m.friction_base if m.friction_base is not None else c.friction
    nd = case.numerics.dem
    return {
        "geometry": dict(kind="bodies", domain_lo_m=[0.0, 0.0, -dmax], domain_hi_m=[L, W, dom_hi_z],
                         periodic_x=True, inclination_deg=20.0),
        "bodies": [dict(name="base", kind="plane", point_m=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0],
                        friction=float(mu_base)),
                   dict(name="side_lo", kind="plane", point_m=[0.0, 0.0, 0.0], normal=[0.0, 1.0, 0.0], friction=0.0),
                   dict(name="side_hi", kind="plane", point_m=[0.0, W, 0.0], normal=[0.0, -1.0, 0.0], friction=0.0)],
        "material": mat,
        "contact": contact,
        "preparation": dict(dem="lattice", lattice_lo_m=[0.0, 0.0, 0.0], lattice_hi_m=[L, W, lat_hi_z],
                            lattice_gap_m=gap, lattice_sizes="distribution", lattice_fixed_below_m=fixed_below,
                            release="gate"),
        "output": dict(timeseries_interval_s=geo.timeseries_interval_s, snapshot_interval_s=geo.snapshot_interval_s),
        "run": dict(end_time_s=geo.end_time_s, seed=case.run.seed, solvers=["dem"],
                    solver_notes="a periodic inclined flow for the μ(I) calibration: the MPM model has no "
                                 "periodic boundaries"),
        "numerics.dem": dict(dt_safety=nd.dt_safety, dt_s=nd.dt_s, skin_fraction=nd.skin_fraction,
                             max_overlap_fraction=nd.max_overlap_fraction, max_speed_m_s=nd.max_speed_m_s,
                             # the chute case's run limits, if it sets them (none: left out of the text)
                             max_memory_GB=nd.max_memory_GB, max_steps=nd.max_steps, max_hours=nd.max_hours),
        "reference": dict(citation="granbench calibrate: steady inclined flows of a chute case's grains (its material "
                                   "and contact block; every chute case with these grains shares these flows)",
                          measured="nothing: generated for the μ(I) calibration (compare.calibration)"),
    }


def flow_case_text(case, geo: FlowGeometry = FlowGeometry()) -> str:
    """The TOML text of the flow case (deterministic: the same chute case gives the same text)."""
    t = flow_tables(case, geo)
    out = ["# Generated by `granbench calibrate` (granbench/cli/calibration_cases.py): a chute case's grains (the",
           "# material and contact block its name hashes) in a periodic inclined flow over a rough base of glued",
           "# grains; one run per angle (override geometry.inclination_deg). Regenerated on every calibrate;",
           "# edits here are overwritten.",
           f'name = {_fmt(flow_name(case, geo))}',
           f'description = {_fmt("Periodic inclined flow of a chute case grains over a rough base (μ(I) calibration)")}',
           ""]
    for k in ("geometry",):
        out.append(_table(k, t[k]))
    for b in t["bodies"]:
        out.append(_table("[bodies]", b))   # → [[bodies]]
    for k in ("material", "contact", "preparation", "output", "run", "numerics.dem", "reference"):
        out.append(_table(k, t[k]))
    return "\n".join(out)


def write_flow_case(case, folder: Path, geo: FlowGeometry = FlowGeometry()) -> Path:
    """Write the flow case file into ``folder`` (only if its text changed, so its targets' keys and
    the file's time stay put) and return its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{flow_name(case, geo)}.toml"
    text = flow_case_text(case, geo)
    if not path.exists() or path.read_text() != text:
        tmp = path.with_suffix(".toml.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def angle_override(theta_deg: float) -> str:
    return f"geometry.inclination_deg={float(theta_deg)!r}"


# ------------------------------------------------------------------ writing the calibrated variants
def variant_block(case, raw: dict, fit: dict, provenance: dict) -> str:
    """The marker-delimited block of ``[variants.mu_i]`` and ``[variants.small_mu_i]``.

    ``raw``: the case file's TOML (for the base continuum's E, ν and the ``small`` variant's tables);
    ``fit``: μs, μ2, I0 (and their standard errors ``*_err``); ``provenance``: date, angles, case hash,
    result files — written as comment lines above the tables."""
    cont = raw.get("continuum")
    if not isinstance(cont, dict) or "youngs_modulus_Pa" not in cont or "poisson_ratio" not in cont:
        raise CaseError(case.source, "continuum", NO_VALUE, "the calibrated μ(I) variants take the base continuum's "
                        "youngs_modulus_Pa and poisson_ratio: the file's [continuum] table must give them")
    mu_i = {"model": "mu_i", "youngs_modulus_Pa": float(cont["youngs_modulus_Pa"]),
            "poisson_ratio": float(cont["poisson_ratio"]), "mu_s": float(fit["mu_s"]), "mu_2": float(fit["mu_2"]),
            "I0": float(fit["I0"]), "grain_diameter_m": float(raw["material"]["d50_m"])}
    lines = [MARK_BEGIN]
    lines += [f"# {ln}" for ln in provenance_lines(fit, provenance)]
    lines += ["[variants.mu_i]",
              f"description = {_fmt('μ(I) continuum calibrated from DEM inclined flows of these grains (granbench calibrate)')}",
              f"continuum = {_fmt(mu_i)}", ""]
    small = raw.get("variants", {}).get("small")
    if isinstance(small, dict):
        tables = {k: v for k, v in small.items() if k not in ("description", "continuum")}
        lines += ["[variants.small_mu_i]",
                  f"description = {_fmt('The small variant with the calibrated μ(I) continuum (granbench calibrate)')}"]
        lines += [f"{k} = {_fmt(v)}" for k, v in tables.items()]
        lines += [f"continuum = {_fmt(mu_i)}"]
    else:
        lines += ["# (no [variants.small] in this file: no small_mu_i variant)"]
    lines.append(MARK_END)
    return "\n".join(lines) + "\n"


def provenance_lines(fit: dict, prov: dict) -> list[str]:
    return [f"written {prov.get('date') or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')} by "
            f"granbench calibrate {prov.get('case', '')} (case hash {prov.get('case_hash', '')})",
            f"fit μ(I) = μs + (μ2 − μs)/(I0/I + 1): μs = {fit['mu_s']:.4f} ± {fit.get('mu_s_err', float('nan')):.4f}, "
            f"μ2 = {fit['mu_2']:.4f} ± {fit.get('mu_2_err', float('nan')):.4f}, "
            f"I0 = {fit['I0']:.4f} ± {fit.get('I0_err', float('nan')):.4f} ({fit.get('err_kind', 'standard errors')})",
            f"inclinations used: {', '.join(f'{a:g}' for a in prov.get('angles_used', []))} deg; left out: "
            + ("; ".join(f"{k} deg ({str(v).split(':')[0]})" for k, v in (prov.get("angles_left_out") or {}).items())
               or "none"),
            f"data: {prov.get('data', '')}"]


_VARIANT_HEADER = re.compile(r"^\s*\[\s*variants\s*\.\s*\"?([A-Za-z0-9_\-]+)\"?\s*[\].]", re.M)
_VARIANT_INLINE = re.compile(r"^\s*\"?([A-Za-z0-9_\-]+)\"?\s*=", re.M)


def replace_block(text: str, block: str, file) -> str:
    """``text`` with the marked block replaced by ``block`` (or ``block`` appended after one blank line):
    every byte outside the markers stays as it was. Refuses (CaseError) a file whose variants
    ``mu_i``/``small_mu_i`` are defined outside the markers (written by hand), a begin marker without
    its end, and a result that is not valid TOML."""
    b, e = text.find(MARK_BEGIN), text.find(MARK_END)
    if (b < 0) != (e < 0) or (b >= 0 and e < b) or text.count(MARK_BEGIN) > 1 or text.count(MARK_END) > 1:
        raise CaseError(file, None, NO_VALUE, "the calibrated-variant markers are broken (one without the other, "
                        "or repeated): fix the file by hand before granbench calibrate --write")
    if b >= 0:
        end = e + len(MARK_END)
        if text[end:end + 1] == "\n":
            end += 1
        outside = text[:b] + text[end:]
    else:
        outside = text
    try:
        raw = tomllib.loads(outside)
    except tomllib.TOMLDecodeError as err:
        raise CaseError(file, None, NO_VALUE, f"malformed TOML outside the calibrated block: {err}") from None
    for v in VARIANTS:
        if v in raw.get("variants", {}):
            raise CaseError(file, f"variants.{v}", NO_VALUE, "defined outside granbench calibrate's markers (by hand): "
                            "refusing to overwrite it; rename or remove it first")
    if b >= 0:
        new = text[:b] + block + text[end:]
    else:
        sep = "" if text.endswith("\n\n") else ("\n" if text.endswith("\n") else "\n\n")
        new = text + sep + block
    try:
        tomllib.loads(new)
    except tomllib.TOMLDecodeError as err:   # e.g. a [variants.mu_i.x] table of the user's after our block
        raise CaseError(file, None, NO_VALUE, f"the file with the calibrated block would not be valid TOML ({err}); "
                        "nothing written") from None
    return new


def write_variants(case, fit: dict, provenance: dict, path: Path | None = None) -> Path:
    """Write the calibrated variants into the case's file (``path``: default ``case.source``): the
    marked block is replaced (or appended), the rest of the file kept byte for byte. Refuses a file
    that is not writable, with a clear CaseError, before anything is written."""
    path = Path(path or case.source)
    if not path.is_file():
        raise CaseError(path, None, NO_VALUE, "no such case file to write the calibrated variants into")
    if not os.access(path, os.W_OK) or not os.access(path.parent, os.W_OK):
        raise CaseError(path, None, NO_VALUE, "not writable: cannot write the calibrated variants (copy the case "
                        "to a writable file and give that path)")
    text = path.read_bytes().decode("utf-8")
    raw = read_toml(path)
    new = replace_block(text, variant_block(case, raw, fit, provenance), path)
    tmp = path.with_name(path.name + ".calibrate.tmp")
    tmp.write_bytes(new.encode("utf-8"))
    os.replace(tmp, path)
    return path
