"""LAMMPS's granular chute benchmark as a peer workload: our own generator, writer, runner and parser.

LAMMPS's ``bench/in.chute`` (read for this; no LAMMPS file is copied here) runs 32 000 monodisperse
spheres (912 of them a frozen rough base, type 2, 31 088 flowing, type 1) in a 40 × 20 box,
periodic in x and y (``boundary p p fs``), with ``pair_style gran/hooke/history 200000.0 NULL
50.0 NULL 0.5 0`` (kn = 2e5, kt = 2/7 kn, γn = 50, γt = γn/2 but zeroed by dampflag 0, μ = 0.5),
``timestep 0.0001``, ``fix gravity 1.0 chute 26.0``, ``fix freeze`` on the base, ``fix
nve/sphere`` on the rest, ``neighbor 0.1 bin``, ``neigh_modify every 1 delay 0``, ``neigh_modify
exclude group bottom bottom``, ``comm_modify vel yes``, ``newton off``. Its ``data.chute`` is a
snapshot of a flow already under way (box z 0–37.3, KE 784 139 in total at step 0); we do not
have it and do not need it: :func:`generate` builds a workload of the same size and character
from rest, deterministically from a seed.

Units: LAMMPS ``lj`` units with d = 1 (diameter), m = 1 (mass: density 6/π), g = 1; the time unit
is τ = √(d/g). Read with d = 1 m, m = 1 kg, g = 1 m/s² they are SI (τ = 1 s), which is what
:func:`to_granbench_arrays` does.

    python -m granbench.benchmarks.peer.lammps_chute write  --folder /tmp/chute [--steps 20000,10000]
    python -m granbench.benchmarks.peer.lammps_chute run    --folder /tmp/chute --ranks 1 --repeat 3
    python -m granbench.benchmarks.peer.lammps_chute parse  /tmp/chute/log.lammps
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# running LAMMPS and reading its log (moved to lammps_log; re-exported for the callers)
from .lammps_log import HEADER_ALIASES, LOOP_RE, find_lmp, parse_log, run_lammps, steady_ke  # noqa: F401

# ---------------------------------------------------------------- LAMMPS's physics (bench/in.chute)
KN = 2.0e5                     # normal stiffness, lj force/distance (pair_style's first argument)
KT = KN * 2.0 / 7.0            # tangential stiffness: NULL → 2/7 kn
GAMMA_N = 50.0                 # normal damping γn, 1/τ: F_damp = m_eff γn v_n
GAMMA_T = 0.0                  # γt = γn/2 (NULL), but dampflag 0 sets it to zero
MU = 0.5                       # Coulomb friction coefficient
DT = 1.0e-4                    # time step, τ
GRAVITY = 1.0                  # |g|, lj acceleration
ANGLE_DEG = 26.0               # fix gravity … chute 26.0: g = (sin θ, 0, −cos θ)
SKIN = 0.1                     # neighbor 0.1 bin
DENSITY = 6.0 / math.pi        # so that m = ρ π d³/6 = 1 for d = 1

# The published data.chute: 40 × 20 base area, 32 000 atoms of which 912 frozen (LAMMPS's logs).
PUBLISHED = {"lx": 40.0, "ly": 20.0, "atoms": 32000, "bottom": 912, "active": 31088}


@dataclass(frozen=True)
class Workload:
    """A chute workload in lj units: ``pos`` (N, 3) centres, ``diameter`` (N,), ``frozen`` (N,) bool
    (the rough base, LAMMPS type 2), ``box_lo``/``box_hi`` (3,) box bounds (x, y periodic; z from 0,
    shrink-wrapped above by LAMMPS), ``density`` (mass per unit volume, m = ρπd³/6), ``params``:
    the generator's arguments (seed included), for the record."""
    pos: np.ndarray
    diameter: np.ndarray
    frozen: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    density: float = DENSITY
    params: dict = field(default_factory=dict)
    vel: np.ndarray | None = None      # (N, 3) initial velocities (lj); None = at rest

    @property
    def n(self) -> int:
        return int(len(self.pos))

    @property
    def n_flow(self) -> int:
        return int((~self.frozen).sum())

    @property
    def mass(self) -> np.ndarray:
        return self.density * math.pi * self.diameter ** 3 / 6.0


def generate(seed: int = 0, lx: float = 40.0, ly: float = 20.0, base_nx: int = 38, base_ny: int = 24,
             base_roughness: float = 0.3, base_jitter: float = 0.1, nx: int = 38, ny: int = 19,
             n_flow: int = 31088, dz: float = 0.85, stagger: bool = True, jitter: float = 0.02,
             d: float = 1.0, surface_velocity: float = 0.0) -> Workload:
    """A deterministic chute workload from rest (lj units, d = 1 unless ``d`` says otherwise).

    Base (frozen, like LAMMPS's type-2 group): ``base_nx`` × ``base_ny`` sites of a triangular
    lattice (rows along x, every other row shifted by half a spacing; ``base_ny`` even so that the
    shift is periodic in y), each moved in x and y by up to ±``base_jitter`` d and lifted to a
    centre height 0.5 d + U(0, ``base_roughness``) d: a rough, bumpy floor. The defaults give 912
    base spheres on 40 × 20 (1.14 per d², LAMMPS's 912 exactly; a slice one diameter thick of a
    random close packing has 0.64/(π/6) = 1.22 per d³). Base spheres may overlap one another by
    up to about 0.2 d: they are frozen and LAMMPS excludes base–base pairs (``neigh_modify exclude
    group bottom bottom``), so those overlaps carry no force. The holes of the lattice are smaller
    than a flowing sphere (circumradius ≈ 0.6 d < 1 d), so nothing falls through.

    Flowing spheres: a lattice of ``nx`` × ``ny`` per layer (spacings lx/nx, ly/ny, both > d by
    default: 1.053 d), layers ``dz`` apart from just above the base's highest bump, every other
    layer shifted by half a spacing in x and y when ``stagger`` (a body-centred stacking, so that
    layers can be closer than d: the nearest neighbour in the next layer is √((lx/2nx)² +
    (ly/2ny)² + dz²) = 1.143 d away at the defaults), filled layer by layer until ``n_flow`` are
    placed (the top layer is partial), each centre moved by up to ±``jitter`` d per coordinate.
    With the defaults no two flowing spheres touch (smallest gap: in-layer 0.053 d − 2 × 0.02 d,
    between layers 0.143 d − 2√3 × 0.02 d, both > 0) and none touches the base. The solid fraction
    of the lattice is 722 π/6 / (40 × 20 × 0.85) = 0.556, the density of a dense chute flow, and
    its height (≈ 37.5 d with the base) is that of LAMMPS's data.chute (box z 37.3), so the start
    does not collapse much; all spheres start at rest and the flow accelerates down the slope (+x).

    ``surface_velocity`` u_s > 0 starts the flowing spheres with a Bagnold profile along +x,
    u(z) = u_s (1 − (1 − ζ)^{3/2}), ζ = (z − z_base)/(z_top − z_base), instead of at rest (mean
    KE per sphere ≈ 0.45 u_s²/2; u_s ≈ 10.5 gives the 25 per flowing sphere of LAMMPS's data.chute
    snapshot). Measured: from rest (u_s = 0) the default lattice slides, then jams at 26° (KE per
    sphere peaks near 2 at step 27 500 and falls to 0.27 by step 39 000, benchmarks/peer/README.md).

    The default counts give LAMMPS's published size: 32 000 atoms, 912 frozen, 31 088 flowing."""
    if base_ny % 2:
        raise ValueError(f"base_ny={base_ny} must be even (the half-spacing row shift must be periodic in y)")
    ax, ay = lx / nx, ly / ny
    between = math.sqrt((ax / 2) ** 2 + (ay / 2) ** 2 + dz ** 2) - 2 * math.sqrt(3) * jitter if stagger \
        else dz - 2 * jitter
    if min(ax, ay) - 2 * jitter <= d or between <= d:
        raise ValueError(f"flowing lattice spacings ({ax:.4g}, {ay:.4g}, dz {dz:.4g}, stagger {stagger}) "
                         f"less the jitter must exceed d={d}: spheres would overlap at the start")
    per_layer = nx * ny
    n_layers = -(-int(n_flow) // per_layer)
    rng = np.random.default_rng(seed)
    # base
    bx, by = lx / base_nx, ly / base_ny
    i, j = np.meshgrid(np.arange(base_nx), np.arange(base_ny), indexing="xy")
    x = (i + 0.5 * (j % 2) + 0.25) * bx
    y = (j + 0.5) * by
    base = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    base[:, :2] += rng.uniform(-base_jitter, base_jitter, (len(base), 2)) * d
    base[:, 0] %= lx
    base[:, 1] %= ly
    base[:, 2] = 0.5 * d + rng.uniform(0.0, base_roughness, len(base)) * d
    # flowing
    z0 = 0.5 * d + base_roughness * d + d + 0.05 * d
    k, j, i = np.meshgrid(np.arange(n_layers), np.arange(ny), np.arange(nx), indexing="ij")
    shift = 0.5 * (k.ravel() % 2) if stagger else 0.0
    flow = np.stack([(i.ravel() + 0.5 + shift) * ax, (j.ravel() + 0.5 + shift) * ay, z0 + k.ravel() * dz],
                    axis=1)[:int(n_flow)]
    flow += rng.uniform(-jitter, jitter, flow.shape) * d
    flow[:, 0] %= lx
    flow[:, 1] %= ly
    pos = np.concatenate([base, flow])
    frozen = np.zeros(len(pos), bool)
    frozen[:len(base)] = True
    diameter = np.full(len(pos), float(d))
    top = float(pos[:, 2].max()) + d
    vel = None
    if surface_velocity:
        zb, zt = float(base[:, 2].max()), float(flow[:, 2].max())
        zeta = np.clip((pos[:, 2] - zb) / (zt - zb), 0.0, 1.0)
        vel = np.zeros_like(pos)
        vel[:, 0] = np.where(frozen, 0.0, surface_velocity * (1.0 - (1.0 - zeta) ** 1.5))
    params = dict(seed=seed, lx=lx, ly=ly, base_nx=base_nx, base_ny=base_ny, base_roughness=base_roughness,
                  base_jitter=base_jitter, nx=nx, ny=ny, n_flow=int(n_flow), dz=dz, stagger=stagger, jitter=jitter,
                  d=d, surface_velocity=surface_velocity)
    return Workload(pos=pos, diameter=diameter, frozen=frozen, box_lo=np.array([0.0, 0.0, 0.0]),
                    box_hi=np.array([lx, ly, top]), density=DENSITY / d ** 3,
                    params=params, vel=vel)


def tiny(seed: int = 0, surface_velocity: float = 0.0) -> Workload:
    """A small workload of the same character (for tests): 8 × 4 base area, 32 base spheres, 160 flowing."""
    return generate(seed=seed, lx=8.0, ly=4.0, base_nx=8, base_ny=4, nx=7, ny=3, n_flow=160,
                    surface_velocity=surface_velocity)


# ---------------------------------------------------------------- LAMMPS input
def _steps_list(steps) -> list[int]:
    if isinstance(steps, (int, np.integer)):
        return [int(steps)]
    out = [int(s) for s in steps]
    if not out or min(out) < 0:
        raise ValueError(f"steps must be a non-negative count or a list of them, not {steps!r}")
    return out


def write_lammps(workload: Workload, folder, steps=30000, thermo_every: int = 100,
                 limit_damping: bool = False) -> dict:
    """Write ``data.chute`` and ``in.chute`` (our text) into ``folder``; returns their paths.

    ``steps``: one count, or a list of counts run one after the other (``run`` commands), each
    ending in its own "Loop time" line: e.g. (20000, 10000, 10000) = a start-up then two timed
    windows. The physics is bench/in.chute's (module docstring); ``limit_damping=True`` appends
    LAMMPS's ``limit_damping`` keyword (normal force clamped at zero, as our law does) — off by
    default, as in the benchmark.

    Thermo: ``step atoms ke c_rot v_ke_sphere`` every ``thermo_every`` steps with ``thermo_modify
    norm no``: ``ke`` is then LAMMPS's total *translational* kinetic energy ½Σmv² (thermo.cpp
    computes it from the temperature compute as T·dof/2, so the dof cancel; the mean flow is
    included, the frozen base contributes 0); lj units would otherwise default to norm yes, which
    divides by all atoms, base included. ``c_rot`` is the rotational energy (compute
    erotate/sphere, total), ``v_ke_sphere`` = ke / (number of flowing spheres)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    w = workload
    types = np.where(w.frozen, 2, 1)
    lo, hi = w.box_lo, w.box_hi
    lines = [f"LAMMPS data file: granular chute peer workload (granbench benchmarks/peer/lammps_chute.py, "
             f"params {json.dumps(w.params, sort_keys=True)})", "",
             f"{w.n} atoms", "2 atom types", "",
             f"{lo[0]:.10g} {hi[0]:.10g} xlo xhi", f"{lo[1]:.10g} {hi[1]:.10g} ylo yhi",
             f"{lo[2]:.10g} {hi[2]:.10g} zlo zhi", "", "Atoms # sphere", ""]
    for k in range(w.n):
        x, y, z = w.pos[k]
        lines.append(f"{k + 1} {types[k]} {w.diameter[k]:.10g} {w.density:.17g} {x:.17g} {y:.17g} {z:.17g}")
    if w.vel is not None:                  # atom_style sphere: atom-ID vx vy vz wx wy wz
        lines += ["", "Velocities", ""]
        lines += [f"{k + 1} {w.vel[k, 0]:.17g} {w.vel[k, 1]:.17g} {w.vel[k, 2]:.17g} 0 0 0" for k in range(w.n)]
    data = folder / "data.chute"
    data.write_text("\n".join(lines) + "\n")
    runs = _steps_list(steps)
    pair = f"gran/hooke/history {KN:.1f} NULL {GAMMA_N:.1f} NULL {MU} 0" + (" limit_damping" if limit_damping else "")
    script = f"""# granular chute flow, after LAMMPS's bench/in.chute (written by granbench benchmarks/peer/lammps_chute.py)
# {w.n} spheres, {int(w.frozen.sum())} of them a frozen rough base (type 2), {w.n_flow} flowing (type 1)
units           lj
atom_style      sphere
boundary        p p fs
newton          off
comm_modify     vel yes

read_data       data.chute

pair_style      {pair}
pair_coeff      * *

neighbor        {SKIN} bin
neigh_modify    every 1 delay 0

timestep        {DT}

group           bottom type 2
group           active subtract all bottom
neigh_modify    exclude group bottom bottom

fix             1 all gravity {GRAVITY} chute {ANGLE_DEG}
fix             2 bottom freeze
fix             3 active nve/sphere

compute         rot all erotate/sphere
variable        ke_sphere equal ke/{w.n_flow}
thermo_style    custom step atoms ke c_rot v_ke_sphere
thermo_modify   norm no flush yes
thermo          {int(thermo_every)}

""" + "".join(f"run             {s}\n" for s in runs)
    inp = folder / "in.chute"
    inp.write_text(script)
    meta = {"n": w.n, "n_flow": w.n_flow, "n_frozen": int(w.frozen.sum()), "runs": runs,
            "thermo_every": int(thermo_every), "limit_damping": bool(limit_damping), "params": w.params}
    (folder / "workload.json").write_text(json.dumps(meta, indent=1) + "\n")
    return {"data": data, "input": inp, "meta": folder / "workload.json"}


def read_data_counts(path) -> dict:
    """Atoms and their types read back from a LAMMPS data file of atom_style sphere
    (atom-ID atom-type diameter density x y z): {"atoms", "types", "per_type", "box"}."""
    text = Path(path).read_text().splitlines()
    header, box, atoms, in_atoms = {}, {}, [], False
    for ln in text[1:]:
        s = ln.split("#")[0].strip()
        if not s:
            continue
        if s == "Atoms":
            in_atoms = True
            continue
        if in_atoms:
            if s[0].isalpha():
                break
            atoms.append(s.split())
            continue
        m = re.fullmatch(r"(\d+)\s+(atoms|atom types)", s)
        if m:
            header[m.group(2)] = int(m.group(1))
        m = re.fullmatch(r"(\S+)\s+(\S+)\s+([xyz])lo\s+[xyz]hi", s)
        if m:
            box[m.group(3)] = (float(m.group(1)), float(m.group(2)))
    types = np.array([int(a[1]) for a in atoms])
    return {"atoms": header.get("atoms"), "types": header.get("atom types"), "rows": len(atoms),
            "per_type": {int(t): int((types == t).sum()) for t in np.unique(types)},
            "ids": sorted(int(a[0]) for a in atoms), "box": box,
            "xyz": np.array([[float(v) for v in a[4:7]] for a in atoms])}


# ---------------------------------------------------------------- our law's parameters
def to_granbench_arrays(workload: Workload, length_m: float = 1.0) -> dict:
    """The workload as plain arrays for our DEM, with d = 1 read as ``length_m`` metres, m = 1 as 1 kg
    (× length_m³ at the same density) and g = 1 as 1 m/s² (SI with τ = 1 s when length_m = 1).

    Returns pos (N, 3) m, radius (N,) m, mass (N,) kg, frozen (N,) bool, lx, ly (periodic lengths, m),
    z_floor (m), gravity (3,) m/s² (the tilt is in the gravity vector, flow along +x), dt (s), skin (m),
    and the contact constants of our linear law (dem/README.md "Physics and conventions"):
    F_n = k_n δ + c_n δ̇ with c_n = gn √(m_eff k_n); F_t = −k_s ξ − c_t v_t with c_t = gt √(m_eff k_s);
    |F_t| ≤ μ F_n. LAMMPS's dashpot is c_n = γn m_eff, so gn = γn √(m_eff / k_n) depends on m_eff:
    grain–grain m_eff = m/2 (``gn_pair``), grain–base m_eff = m (LAMMPS uses the mobile grain's mass
    against a frozen one; ``gn_base``). ``beta_pair``/``beta_base`` = gn/2 (the c_n = 2β√(m_eff k_n)
    form); gt = 0 (dampflag 0). ``restitution_*``: exp(−πζ/√(1−ζ²)), ζ = γn/(2√(k_n/m_eff)), the
    restitution of LAMMPS's unclamped law (with our clamp at zero it is higher; see
    cases.derived.restitution_clamped)."""
    w = workload
    L = float(length_m)
    m = w.mass * L ** 3                       # same density in kg/m³ when length is scaled
    g = GRAVITY * L                           # keeps τ = √(d/g) = 1 s
    th = math.radians(ANGLE_DEG)
    kn = KN * L ** 3                          # keeps kn d/(m g) the same (m ∝ L³, g ∝ L, d ∝ L)
    ks = KT * L ** 3
    m1 = float(DENSITY * math.pi / 6.0 * L ** 3)
    out = {"pos": w.pos * L, "vel": (np.zeros_like(w.pos) if w.vel is None else w.vel) * L, "radius": w.diameter * L / 2.0, "mass": m, "frozen": w.frozen.copy(),
           "lx": float(w.box_hi[0] - w.box_lo[0]) * L, "ly": float(w.box_hi[1] - w.box_lo[1]) * L,
           "z_floor": float(w.box_lo[2]) * L,
           "gravity": np.array([g * math.sin(th), 0.0, -g * math.cos(th)]),
           "dt": DT, "skin": SKIN * L, "kn": kn, "ks": ks, "mu": MU, "gt": 0.0,
           "angle_deg": ANGLE_DEG, "gamma_n": GAMMA_N}
    for name, meff in (("pair", m1 / 2.0), ("base", m1)):
        gn = GAMMA_N * meff / math.sqrt(meff * kn)
        zeta = GAMMA_N / (2.0 * math.sqrt(kn / meff))
        out[f"gn_{name}"] = gn
        out[f"beta_{name}"] = gn / 2.0
        out[f"m_eff_{name}"] = meff
        out[f"restitution_{name}"] = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta ** 2))
        out[f"contact_time_{name}"] = math.pi / math.sqrt(kn / meff - (GAMMA_N / 2.0) ** 2)
    return out


# ---------------------------------------------------------------- command line
def _parse_steps(text: str) -> list[int]:
    try:
        out = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        out = []
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: a comma-separated list of step counts ≥ 0")
    return out


def _report(res: dict, n_flow: int, start: int, stop: int | None, log=print) -> dict:
    runs = res["runs"]
    for k, r in enumerate(runs):
        log(f"  run {k}: {r['steps']} steps, {r['atoms']} atoms, {r['procs']} procs, loop {r['loop_s']:.3f} s, "
            f"{r['particle_steps_per_s']:.4g} particle-steps/s")
    ke = None
    th = res["thermo"]
    if th and int(((th["step"] >= start) & (th["step"] <= (stop if stop is not None else th["step"].max()))).sum()) >= 2:
        ke = steady_ke(th, start, stop)
        log(f"  KE per flowing sphere (translational, lj), steps {ke['window'][0]}–{ke['window'][1]}: "
            f"mean {ke['mean']:.5g}, std {ke['std']:.3g} over {ke['n']} rows; halves {ke['first_half']:.5g} → "
            f"{ke['second_half']:.5g}")
    return {"runs": [{k: v for k, v in r.items() if k != "thermo"} for r in runs], "steady_ke": ke}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m granbench.benchmarks.peer.lammps_chute",
                                 description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p):
        p.add_argument("--folder", required=True, help="where data.chute, in.chute and the logs go")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--steps", type=_parse_steps, default=[20000, 10000],
                       help="run segments, comma-separated: a start-up then timed windows (default 20000,10000)")
        p.add_argument("--thermo", type=int, default=100, help="thermo output every N steps (default 100)")
        p.add_argument("--tiny", action="store_true", help="the small test workload (192 spheres) instead")
        p.add_argument("--surface-velocity", type=float, default=0.0,
                       help="start with a Bagnold profile of this surface velocity along +x (default 0: at rest)")
        p.add_argument("--limit-damping", action="store_true",
                       help="add LAMMPS's limit_damping (normal force clamped at zero, like our law)")
    pw = sub.add_parser("write", help="write data.chute and in.chute")
    common(pw)
    pr = sub.add_parser("run", help="write, run LAMMPS --repeat times, print rates and the steady KE")
    common(pr)
    pr.add_argument("--ranks", type=int, default=1, help="MPI ranks (mpirun -np; default 1)")
    pr.add_argument("--repeat", type=int, default=1, help="independent LAMMPS runs (default 1)")
    pr.add_argument("--ke-from", type=int, default=None,
                    help="first step of the KE window (default: the end of the first segment; "
                         "half of it if there is one segment)")
    pr.add_argument("--ke-to", type=int, default=None, help="last step of the KE window (default: the end)")
    pr.add_argument("--json", action="store_true", help="also print the results as JSON")
    pp = sub.add_parser("parse", help="parse an existing LAMMPS log")
    pp.add_argument("log")
    pp.add_argument("--ke-from", type=int, default=0)
    pp.add_argument("--ke-to", type=int, default=None)
    a = ap.parse_args(argv)

    if a.cmd == "parse":
        res = parse_log(Path(a.log).read_text())
        print(res["version"])
        _report(res, 0, a.ke_from, a.ke_to)
        return 0
    w = tiny(a.seed, a.surface_velocity) if a.tiny else generate(seed=a.seed, surface_velocity=a.surface_velocity)
    paths = write_lammps(w, a.folder, a.steps, a.thermo, limit_damping=a.limit_damping)
    print(f"workload: {w.n} spheres ({w.n_flow} flowing, {int(w.frozen.sum())} frozen base), box "
          f"{w.box_hi[0]:g} × {w.box_hi[1]:g}, segments {a.steps}; wrote {paths['data']} and {paths['input']}")
    if a.cmd == "write":
        return 0
    # KE window: after the start-up segment, or the second half of a single segment
    start = a.ke_from if a.ke_from is not None else (a.steps[0] if len(a.steps) > 1 else a.steps[0] // 2)
    all_res, rates = [], []
    for rep in range(a.repeat):
        res = run_lammps(a.folder, ranks=a.ranks, log_name=f"log.{a.ranks}r.{rep}.lammps")
        print(f"repeat {rep} ({res['version']}; {res['command']}; wall {res['wall_s']:.1f} s):")
        r = _report(res, w.n_flow, start, a.ke_to)
        rates.append([x["particle_steps_per_s"] for x in r["runs"][1:]] or [r["runs"][0]["particle_steps_per_s"]])
        all_res.append(r)
    flat = [x for rr in rates for x in rr]
    print(f"particle-steps/s over the timed windows ({len(flat)}): median {statistics.median(flat):.4g}, "
          f"min {min(flat):.4g}, max {max(flat):.4g}")
    kes = [r["steady_ke"]["mean"] for r in all_res if r["steady_ke"]]
    if kes:
        print(f"steady KE per flowing sphere, steps {start}–{a.ke_to or 'end'}: "
              + ", ".join(f"{k:.5g}" for k in kes)
              + (f" (spread {100 * (max(kes) - min(kes)) / statistics.mean(kes):.2f} % of the mean)" if len(kes) > 1 else ""))
    if a.json:
        print(json.dumps({"ranks": a.ranks, "repeats": all_res, "rates": flat}, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
