"""Taichi kernels of the explicit MPM step (P2G, grid update with boundaries, G2P).

All kernels are pure functions of their ndarray arguments (no Taichi fields, no
globals), so they compile once per (dim, transfer, float type) and are reused by every
simulation in the process — tests build many small simulations without recompiling.
State is packed into few arrays because every ndarray argument costs launch time:
  P   (N, NPF(dim))  particles: x, v, C, sigma (in-plane dim x dim), s_yy, V, m, active
  G   (Nn, 1 + 2 dim) grid nodes: mass, momentum -> velocity, old velocity (FLIP)
  prm (N_PARAMS,)    scalars (dt, dx, origin, gravity, material, walls, domain)
  acc (N_ACC,)       accumulators: wall impulses, pressure-bin impulses, health stats

Scheme (documented choice): USL with an APIC (or PIC / FLIP) velocity transfer and the
MLS-MPM force discretisation on quadratic B-splines (Hu et al. 2018):
  P2G   m_i  = sum w_ip m_p
        (mv)_i = sum w_ip [ m_p v_p + (m_p C_p - dt V_p M^-1 sigma_p) (x_i - x_p) ],
        M^-1 = 4 / dx^2 for quadratic B-splines (APIC inertia), the sigma term being the
        internal force -V sigma grad(w) in its MLS form;
  grid  v_i = (mv)_i / m_i + dt g, wall contact, viscous damping (preparation only);
  G2P   v_p = sum w v_i (PIC/APIC) or the FLIP blend, C_p = M^-1 sum w v_i (x_i - x_p)^T,
        x_p += dt sum w v_i, L_p = C_p, stress updated with L_p (update-stress-last),
        V_p *= det(I + dt L_p).
The velocity gradient used by the constitutive law is always the grid gradient C_p, for
every transfer; only the momentum carried back to the grid differs (PIC/FLIP: no affine
momentum term).
"""
import taichi as ti

from mpm.boundary import (BACK, BASE, GATE, LAT_LEFT, LAT_RIGHT, N_WALLS, RETAINING,
                          coulomb_contact)
from mpm.constitutive import DILUTE, ELASTIC, stress_update_3d, stress_update_ps

SLAB = 2              # slab width in cells (>= 2 keeps same-colour slabs apart)
MAX_BINS = 64         # retaining-wall pressure bins at most


def _offsets(prefix, entries):
    """{prefix + name: first slot} of consecutive (name, width) blocks, and their total."""
    out, o = {}, 0
    for name, width in entries:
        out[prefix + name] = o
        o += width
    return out, o


# float parameter vector ``prm``: the ONE ordered list of (name, width); the module
# constants P_<name> (first slot of each block) and N_PARAMS are generated from it,
# contiguous, without gaps. Vector blocks have 3 slots, the first dim of them used.
PARAMS = (
    ("DT", 1), ("DX", 1), ("INV_DX", 1),
    ("ORIGIN", 3),        # grid origin (node 0)
    ("GRAV", 3),          # gravity
    # material
    ("K", 1), ("G", 1), ("SPHI", 1), ("SPSI", 1), ("KC", 1), ("PAPEX", 1), ("PLASTIC", 1),
    ("RHO", 1),           # bulk density of the continuum (reference of the point volume ratio)
    # transfer and damping
    ("DAMP", 1), ("FLIP", 1),
    # walls: on flag (0/1), friction coefficient, geometry
    ("BASE_ON", 1), ("MU_BASE", 1),
    ("BACK_ON", 1), ("MU_BACK", 1),
    ("RET_ON", 1), ("MU_RET", 1), ("RET_X", 1), ("RET_H", 1), ("RET_T", 1),
    ("GATE_ON", 1), ("MU_GATE", 1), ("GATE_X", 1),
    ("LAT_ON", 1), ("MU_LAT", 1), ("LAT_HW", 1),
    ("NBINS", 1),         # retaining-wall pressure bins in use (<= MAX_BINS)
    # domain and grid
    ("LO", 3),            # particles below are removed
    ("HI", 3),            # particles above are removed
    ("NN", 3),            # node counts per axis (as floats)
    ("NSLAB", 1),         # number of x-slabs for the coloured P2G
    # verification only (2-D): prescribed rigid rotation of the grid velocity
    ("ROT_ON", 1), ("ROT_W", 1), ("ROT_CX", 1), ("ROT_CZ", 1),
)
_P, N_PARAMS = _offsets("P_", PARAMS)
globals().update(_P)   # P_DT, P_DX, ..., P_ROT_CZ

# accumulator vector ``acc``, generated the same way: A_<name> and N_ACC
STATS = ("VMAX", "NAN", "MLOST", "NPLASTIC", "NLOST")   # health statistics, S_<name>
N_STATS = len(STATS)
ACCUMULATORS = (
    ("WALL", N_WALLS * 3),   # per wall (row = wall id, mpm.boundary) impulse x, y, z, N s
    ("PRES", MAX_BINS),      # normal impulses on the retaining wall per height bin, N s
    ("STATS", N_STATS),      # health statistics (offsets S_<name> within the block)
)   # STATS last: MpmSim.reset_impulses zeroes acc[:A_STATS], read_stats acc[A_STATS:]
_A, N_ACC = _offsets("A_", ACCUMULATORS)
globals().update(_A)   # A_WALL, A_PRES, A_STATS
_S = _offsets("S_", [(name, 1) for name in STATS])[0]
globals().update(_S)   # S_VMAX, S_NAN, S_MLOST, S_NPLASTIC, S_NLOST

# transfer modes (compile-time)
T_APIC, T_PIC, T_FLIP = 0, 1, 2


def layout(dim):
    """Column offsets of the packed particle array."""
    d = dim
    off = {"x": 0, "v": d, "C": 2 * d, "sig": 2 * d + d * d, "syy": 2 * d + 2 * d * d}
    off["vol"] = off["syy"] + 1
    off["mass"] = off["vol"] + 1
    off["active"] = off["mass"] + 1
    off["n"] = off["active"] + 1
    return off


def n_grid_cols(dim):
    return 1 + 2 * dim


_LAY = {2: layout(2), 3: layout(3)}   # read at compile time inside the kernels


@ti.func
def _ld_vec(A: ti.template(), p, off: ti.template(), dim: ti.template()):
    return ti.Vector([A[p, off + d] for d in ti.static(range(dim))])


@ti.func
def _st_vec(A: ti.template(), p, off: ti.template(), dim: ti.template(), val):
    for d in ti.static(range(dim)):
        A[p, off + d] = val[d]


@ti.func
def _ld_mat(A: ti.template(), p, off: ti.template(), dim: ti.template()):
    return ti.Matrix([[A[p, off + i * dim + j] for j in ti.static(range(dim))]
                      for i in ti.static(range(dim))])


@ti.func
def _st_mat(A: ti.template(), p, off: ti.template(), dim: ti.template(), val):
    for i in ti.static(range(dim)):
        for j in ti.static(range(dim)):
            A[p, off + i * dim + j] = val[i, j]


@ti.func
def _pvec(prm: ti.template(), off: ti.template(), dim: ti.template()):
    return ti.Vector([prm[off + d] for d in ti.static(range(dim))])


@ti.func
def _weights(xp, o, inv_dx):
    X = (xp - o) * inv_dx
    base = ti.cast(ti.floor(X - 0.5), ti.i32)
    fx = X - ti.cast(base, float)
    w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
    return base, fx, w


@ti.func
def _flat(dim: ti.template(), I, nn):
    r = 0
    if ti.static(dim == 2):
        r = I[0] * nn[1] + I[1]
    else:
        r = (I[0] * nn[1] + I[1]) * nn[2] + I[2]
    return r


@ti.func
def _nn(prm: ti.template(), dim: ti.template()):
    return ti.Vector([ti.cast(prm[P_NN + d] + 0.5, ti.i32) for d in ti.static(range(dim))])


@ti.func
def _clear(dim: ti.template(), G: ti.template()):
    for n in range(G.shape[0]):
        for c in ti.static(range(n_grid_cols(dim))):
            G[n, c] = 0.0


@ti.func
def _p2g_one(dim: ti.template(), mode: ti.template(), P: ti.template(), G: ti.template(),
             p, dt, dx, inv_dx, o, nnv):
    """Scatter one particle with plain (non-atomic) adds: the caller guarantees that no
    other thread writes the same nodes meanwhile (slab colouring)."""
    L = _LAY[dim]
    xp = _ld_vec(P, p, L["x"], dim)
    base, fx, w = _weights(xp, o, inv_dx)
    mp = P[p, L["mass"]]
    affine = (-dt * P[p, L["vol"]] * 4.0 * inv_dx * inv_dx) * _ld_mat(P, p, L["sig"], dim)
    if ti.static(mode == T_APIC):
        affine += mp * _ld_mat(P, p, L["C"], dim)
    mv = mp * _ld_vec(P, p, L["v"], dim)
    if ti.static(dim == 2):
        for offs in ti.static(ti.grouped(ti.ndrange(3, 3))):
            _scatter(dim, mode, G, offs, base, fx, w, dx, nnv, mp, mv, affine)
    else:
        # 3-D: run-time loop over the 9 (x, y) node columns, z unrolled (unrolling all 27
        # nodes compiles ~4x slower: 90 s instead of ~25 s for the step kernel)
        Wm = ti.Matrix([[w[i][d] for d in ti.static(range(dim))] for i in ti.static(range(3))])
        for i, j in ti.ndrange(3, 3):
            wij = Wm[i, 0] * Wm[j, 1]
            for k in ti.static(range(3)):
                offs = ti.Vector([i, j, k])
                dpos = (ti.cast(offs, float) - fx) * dx
                _add_node(dim, mode, G, _flat(dim, base + offs, nnv), wij * w[k][2], dpos, mp,
                          mv, affine)


@ti.func
def _scatter(dim: ti.template(), mode: ti.template(), G: ti.template(), offs: ti.template(),
             base, fx, w, dx, nnv, mp, mv, affine):
    dpos = (ti.cast(offs, float) - fx) * dx
    weight = 1.0
    for d in ti.static(range(dim)):
        weight *= w[offs[d]][d]
    _add_node(dim, mode, G, _flat(dim, base + offs, nnv), weight, dpos, mp, mv, affine)


@ti.func
def _add_node(dim: ti.template(), mode: ti.template(), G: ti.template(), n, weight, dpos, mp,
              mv, affine):
    G[n, 0] = G[n, 0] + weight * mp
    q = weight * (mv + affine @ dpos)
    for d in ti.static(range(dim)):
        G[n, 1 + d] = G[n, 1 + d] + q[d]
    if ti.static(mode == T_FLIP):
        for d in ti.static(range(dim)):
            G[n, 1 + dim + d] = G[n, 1 + dim + d] + weight * mv[d]


@ti.func
def _bin(dim: ti.template(), P: ti.template(), prm: ti.template(), I: ti.template()):
    """Counting sort of the active particles into x-slabs of SLAB cells (by the first node
    column of their stencil); serial and therefore deterministic.
    I layout: [0, ns] slab starts, [ns+1, 2ns+1] counts, then the sorted particle ids
    (N), then each particle's slab id (N, -1 if inactive)."""
    L = _LAY[dim]
    inv_dx = prm[P_INV_DX]
    ox = prm[P_ORIGIN]
    ns = ti.cast(prm[P_NSLAB] + 0.5, ti.i32)
    np_ = P.shape[0]
    cnt0 = ns + 1
    ord0 = 2 * (ns + 1)
    sid0 = ord0 + np_
    for p in range(np_):  # parallel: slab id of every particle
        s = -1
        if P[p, L["active"]] != 0.0:
            bx = ti.cast(ti.floor((P[p, L["x"]] - ox) * inv_dx - 0.5), ti.i32)
            s = ti.min(ti.max(bx // SLAB, 0), ns - 1)
        I[sid0 + p] = s
    ti.loop_config(serialize=True)
    for _k in range(1):
        for s in range(ns + 1):
            I[cnt0 + s] = 0
        for p in range(np_):
            s = I[sid0 + p]
            if s >= 0:
                I[cnt0 + s] = I[cnt0 + s] + 1
        acc = 0
        for s in range(ns):
            I[s] = acc
            acc += I[cnt0 + s]
            I[cnt0 + s] = 0
        I[ns] = acc
        for p in range(np_):
            s = I[sid0 + p]
            if s >= 0:
                c = I[cnt0 + s]
                I[ord0 + I[s] + c] = p
                I[cnt0 + s] = c + 1


@ti.func
def _p2g(dim: ti.template(), mode: ti.template(), P: ti.template(), G: ti.template(),
         prm: ti.template(), I: ti.template()):
    """P2G without atomics: slabs of one colour (even, then odd) touch disjoint node
    columns (a particle whose stencil starts in slab s writes columns
    [s SLAB, s SLAB + SLAB + 1], so slabs s and s + 2 never overlap), and each slab is
    scattered by one thread."""
    dt = prm[P_DT]
    dx = prm[P_DX]
    inv_dx = prm[P_INV_DX]
    o = _pvec(prm, P_ORIGIN, dim)
    nnv = _nn(prm, dim)
    ns = ti.cast(prm[P_NSLAB] + 0.5, ti.i32)
    ord0 = 2 * (ns + 1)
    _bin(dim, P, prm, I)
    for colour in ti.static(range(2)):
        for k in range((ns + 1 - colour) // 2):
            s = 2 * k + colour
            for j in range(I[s], I[s + 1]):
                _p2g_one(dim, mode, P, G, I[ord0 + j], dt, dx, inv_dx, o, nnv)


@ti.func
def _wall(dim: ti.template(), acc: ti.template(), wid: ti.template(), v, m, nrm, mu):
    vn = coulomb_contact(v, nrm, mu)
    imp = m * (v - vn)
    acc[A_WALL + wid * 3 + 0] += imp[0]
    acc[A_WALL + wid * 3 + 2] += imp[dim - 1]
    if ti.static(dim == 3):
        acc[A_WALL + wid * 3 + 1] += imp[1]
    return vn, imp


@ti.func
def _axis(dim: ti.template(), a: ti.template(), sgn):
    nrm = ti.Vector([0.0 for _ in ti.static(range(dim))])
    nrm[a] = sgn
    return nrm


@ti.func
def _grid_update(dim: ti.template(), mode: ti.template(), G: ti.template(),
                 prm: ti.template(), acc: ti.template()):
    dt = prm[P_DT]
    dx = prm[P_DX]
    o = _pvec(prm, P_ORIGIN, dim)
    g = _pvec(prm, P_GRAV, dim)
    damp = 1.0 / (1.0 + prm[P_DAMP] * dt)
    base_on = prm[P_BASE_ON]
    back_on = prm[P_BACK_ON]
    ret_on = prm[P_RET_ON]
    gate_on = prm[P_GATE_ON]
    lat_on = prm[P_LAT_ON]
    ret_x = prm[P_RET_X]
    ret_h = prm[P_RET_H]
    ret_t = prm[P_RET_T]
    gate_x = prm[P_GATE_X]
    hw = prm[P_LAT_HW]
    nbins = ti.cast(prm[P_NBINS] + 0.5, ti.i32)
    eps = 1e-6 * dx
    nnv = _nn(prm, dim)
    nz = nnv[dim - 1]
    ny = 1
    if ti.static(dim == 3):
        ny = nnv[1]
    # serial: the wall impulses are summed into acc in node order, so that a run and
    # the same run resumed from a checkpoint (or repeated) give bitwise equal wall forces
    # (parallel atomic adds sum in a thread-dependent order)
    ti.loop_config(serialize=True)
    for n in range(G.shape[0]):
        m = G[n, 0]
        if m > 0.0:
            v = _ld_vec(G, n, 1, dim) / m + dt * g
            if ti.static(mode == T_FLIP):
                _st_vec(G, n, 1 + dim, dim, _ld_vec(G, n, 1 + dim, dim) / m)
            k = n % nz
            pos = ti.Vector([0.0 for _ in ti.static(range(dim))])
            if ti.static(dim == 2):
                i = n // nz
                pos = o + dx * ti.Vector([ti.cast(i, float), ti.cast(k, float)])
            else:
                j = (n // nz) % ny
                i = n // (nz * ny)
                pos = o + dx * ti.Vector([ti.cast(i, float), ti.cast(j, float), ti.cast(k, float)])
            px = pos[0]
            pz = pos[dim - 1]
            if ti.static(dim == 2):
                if prm[P_ROT_ON] != 0.0:
                    # verification only: grid velocity prescribed as a rigid rotation
                    # about (cx, cz) with rate w about +y: v = (w (z - cz), -w (x - cx))
                    wr = prm[P_ROT_W]
                    v = ti.Vector([wr * (pz - prm[P_ROT_CZ]), -wr * (px - prm[P_ROT_CX])])
            if base_on != 0.0 and pz <= eps:
                v, _imp = _wall(dim, acc, BASE, v, m, _axis(dim, dim - 1, 1.0), prm[P_MU_BASE])
            if back_on != 0.0 and px <= eps:
                v, _imp = _wall(dim, acc, BACK, v, m, _axis(dim, 0, 1.0), prm[P_MU_BACK])
            if ret_on != 0.0 and px >= ret_x - eps and px <= ret_x + ret_t + eps and pz <= ret_h + eps:
                v, imp = _wall(dim, acc, RETAINING, v, m, _axis(dim, 0, -1.0), prm[P_MU_RET])
                if nbins > 0:
                    b = ti.cast(ti.floor(pz / ret_h * nbins), ti.i32)
                    b = ti.min(ti.max(b, 0), nbins - 1)
                    acc[A_PRES + b] += imp[0]
            if gate_on != 0.0 and px >= gate_x - eps:
                v, _imp = _wall(dim, acc, GATE, v, m, _axis(dim, 0, -1.0), prm[P_MU_GATE])
            if ti.static(dim == 3):
                if lat_on != 0.0:
                    py = pos[1]
                    if py <= -hw + eps:
                        v, _imp = _wall(dim, acc, LAT_LEFT, v, m, _axis(dim, 1, 1.0), prm[P_MU_LAT])
                    if py >= hw - eps:
                        v, _imp = _wall(dim, acc, LAT_RIGHT, v, m, _axis(dim, 1, -1.0), prm[P_MU_LAT])
            # viscous damping (preparation only) after the contacts, so that a resting
            # node's wall reaction (the static load) is not reduced by it
            _st_vec(G, n, 1, dim, v * damp)


@ti.func
def _g2p(dim: ti.template(), mode: ti.template(), P: ti.template(), G: ti.template(),
         prm: ti.template(), acc: ti.template()):
    L = _LAY[dim]
    dt = prm[P_DT]
    dx = prm[P_DX]
    inv_dx = prm[P_INV_DX]
    o = _pvec(prm, P_ORIGIN, dim)
    lo = _pvec(prm, P_LO, dim)
    hi = _pvec(prm, P_HI, dim)
    K = prm[P_K]
    Gm = prm[P_G]
    sphi = prm[P_SPHI]
    spsi = prm[P_SPSI]
    kc = prm[P_KC]
    papex = prm[P_PAPEX]
    plastic = ti.cast(prm[P_PLASTIC], ti.i32)
    blend = prm[P_FLIP]
    rho0 = prm[P_RHO]
    nnv = _nn(prm, dim)
    for p in range(P.shape[0]):
        if P[p, L["active"]] != 0.0:
            xp = _ld_vec(P, p, L["x"], dim)
            base, fx, w = _weights(xp, o, inv_dx)
            new_v = ti.Vector([0.0 for _ in ti.static(range(dim))])
            dv = ti.Vector([0.0 for _ in ti.static(range(dim))])
            new_C = ti.Matrix([[0.0 for _ in ti.static(range(dim))] for _ in ti.static(range(dim))])
            if ti.static(dim == 2):
                for offs in ti.static(ti.grouped(ti.ndrange(3, 3))):
                    dpos = (ti.cast(offs, float) - fx) * dx
                    weight = w[offs[0]][0] * w[offs[1]][1]
                    n = _flat(dim, base + offs, nnv)
                    gv = _ld_vec(G, n, 1, dim)
                    new_v += weight * gv
                    new_C += (4.0 * inv_dx * inv_dx * weight) * gv.outer_product(dpos)
                    if ti.static(mode == T_FLIP):
                        dv += weight * (gv - _ld_vec(G, n, 1 + dim, dim))
            else:
                Wm = ti.Matrix([[w[i][d] for d in ti.static(range(dim))] for i in ti.static(range(3))])
                for i, j in ti.ndrange(3, 3):
                    wij = Wm[i, 0] * Wm[j, 1]
                    for k in ti.static(range(3)):
                        offs = ti.Vector([i, j, k])
                        dpos = (ti.cast(offs, float) - fx) * dx
                        weight = wij * w[k][2]
                        n = _flat(dim, base + offs, nnv)
                        gv = _ld_vec(G, n, 1, dim)
                        new_v += weight * gv
                        new_C += (4.0 * inv_dx * inv_dx * weight) * gv.outer_product(dpos)
                        if ti.static(mode == T_FLIP):
                            dv += weight * (gv - _ld_vec(G, n, 1 + dim, dim))
            vp = new_v
            if ti.static(mode == T_FLIP):
                vp = blend * (_ld_vec(P, p, L["v"], dim) + dv) + (1.0 - blend) * new_v
            xn = xp + dt * new_v
            kind = ELASTIC
            F = ti.Matrix.identity(float, dim) + dt * new_C
            vol_new = P[p, L["vol"]] * F.determinant()
            # Disconnected (dilute) points: a cohesionless point whose stress is exactly
            # zero (at the tension cut-off apex) and whose volume exceeds its mass over the
            # bulk density (J = V rho / m > 1: grains apart, looser than the packing the
            # continuum describes) carries no stress until it is compressed back to J <= 1.
            # Without this, a point that has separated and expanded (J >> 1) builds stress
            # from the first compressive strain increment, with a force V sigma that is J
            # times that of a packed point of the same mass: its wave speed is c_p sqrt(J)
            # and the CFL step set from c_p is unstable (impact_block blew up this way).
            sig_old = _ld_mat(P, p, L["sig"], dim)
            syy_old = 0.0
            if ti.static(dim == 2):
                syy_old = P[p, L["syy"]]
            dilute = 0
            if plastic != 0 and kc == 0.0 and vol_new * rho0 > P[p, L["mass"]]:
                if sig_old.norm_sqr() == 0.0 and syy_old == 0.0:
                    dilute = 1
            if dilute != 0:
                kind = DILUTE
            elif ti.static(dim == 2):
                s2, sy, kind = stress_update_ps(sig_old, syy_old,
                                                new_C, dt, K, Gm, sphi, spsi, kc, papex, plastic)
                _st_mat(P, p, L["sig"], dim, s2)
                P[p, L["syy"]] = sy
            else:
                s3, kind = stress_update_3d(sig_old, new_C, dt, K, Gm,
                                            sphi, spsi, kc, papex, plastic)
                _st_mat(P, p, L["sig"], dim, s3)
            if kind != ELASTIC:   # a return (PLANE .. APEX) or a DILUTE point
                acc[A_STATS + S_NPLASTIC] += 1.0
            P[p, L["vol"]] = vol_new
            _st_vec(P, p, L["v"], dim, vp)
            _st_mat(P, p, L["C"], dim, new_C)
            _st_vec(P, p, L["x"], dim, xn)
            sp = vp.norm()
            if not (sp == sp):
                acc[A_STATS + S_NAN] += 1.0
            else:
                ti.atomic_max(acc[A_STATS + S_VMAX], sp)
            out = 0
            for d in ti.static(range(dim)):
                if xn[d] < lo[d] or xn[d] > hi[d]:
                    out = 1
            if out != 0:
                P[p, L["active"]] = 0.0
                acc[A_STATS + S_MLOST] += P[p, L["mass"]]
                acc[A_STATS + S_NLOST] += 1.0


_nd = ti.types.ndarray()


@ti.kernel
def step(dim: ti.template(), mode: ti.template(), P: _nd, G: _nd, prm: _nd, acc: _nd, I: _nd):
    """One full explicit step in one launch: clear grid, P2G, grid update, G2P."""
    _clear(dim, G)
    _p2g(dim, mode, P, G, prm, I)
    _grid_update(dim, mode, G, prm, acc)
    _g2p(dim, mode, P, G, prm, acc)
