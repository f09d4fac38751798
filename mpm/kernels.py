"""Taichi kernels of the explicit MPM step (P2G, grid update with boundaries, G2P).

All kernels are pure functions of their ndarray arguments (no Taichi fields, no
globals), so they compile once per (dim, transfer, float type) and are reused by every
simulation in the process — tests build many small simulations without recompiling.
State is packed into few arrays because every ndarray argument costs launch time:
  P   (N, NPF(dim))  particles: x, v, C, sigma (in-plane dim x dim), s_yy, V, m, active
  G   (Nn, 1 + 2 dim) grid nodes: mass, momentum -> velocity, old velocity (FLIP)
  prm (N_PARAMS,)    scalars (dt, dx, origin, gravity, material, walls, domain, bodies)
  acc (N_ACC,)       accumulators: wall impulses, pressure-bin impulses, body impulses,
                     moments and work, health stats
Two step kernels share P2G and G2P: ``step`` (the chute frame and its walls, 2-D or 3-D)
and ``step_bodies`` (a bodies geometry: one rotating cylinder and fixed planes, 2-D plane
strain in x-z; ``_grid_update_bodies``).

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

from granbench.mpm.bodies import MAX_PLANES
from granbench.mpm.boundary import (BACK, BASE, GATE, LAT_LEFT, LAT_RIGHT, N_WALLS, RETAINING,
                          coulomb_contact, moving_wall_contact)
from granbench.mpm.constitutive import (DILUTE, ELASTIC, stress_update_3d, stress_update_mu_i_3d, stress_update_mu_i_ps,
                              stress_update_ps)

SLAB = 2              # slab width in cells (>= 2 keeps same-colour slabs apart)
MAX_BINS = 64         # retaining-wall pressure bins at most
# MAX_PLANES (mpm.bodies): bodies geometry, fixed planes at most (besides the one cylinder)
PLANE_FIELDS = ("PX", "PZ", "NX", "NZ", "MU", "TCX", "TCZ")   # point, unit normal into the
PLANE_W = len(PLANE_FIELDS)                                  # material, friction, torque centre
BODY_SLOTS = 1 + MAX_PLANES   # accumulator rows of the bodies: 0 the cylinder, 1 + q plane q
BODY_FIELDS = ("IX", "IZ", "LY", "WORK")   # impulse x, z (N s), angular impulse about +y (N m s),
BODY_W = len(BODY_FIELDS)                  # work the body did on the material (J)
# Parallel work decomposition (fixed numbers, independent of the thread count, so that
# the results are too). Taichi's CPU backend splits a parallel range-for statically into
# one contiguous chunk per thread, so work is cut into many equal pieces:
BIN_BLOCKS = 64       # particle blocks of the parallel counting sort (one histogram each)
P2G_GROUPS = 64       # per colour: runs of same-colour slabs with about equal point counts
G2P_CHUNKS = 256      # particle chunks of G2P (health statistics reduced per chunk)
GRID_CHUNKS = 256     # node chunks of the parallel grid update
# A thread's contiguous share of the chunk loop visits the chunks in the scattered order
# (CHUNK_STRIDE c) mod CHUNKS (a bijection, CHUNKS a power of two, the stride odd), so that
# the shares stay balanced where the work is concentrated in part of the index range
# (the material in a corner of the grid, the points of a column in index order).
CHUNK_STRIDE = 37


def ibuf_size(n_slabs, n_particles):
    """Length of the int32 work buffer ``I`` of ``step`` (layout: ``_bin``)."""
    return (2 * (n_slabs + 1) + 2 * max(n_particles, 1) + BIN_BLOCKS * n_slabs
            + 2 * (P2G_GROUPS + 1))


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
    # plastic model: 0 Mohr-Coulomb (SPHI .. PAPEX), 1 μ(I) (MUS, MU2, I0, grain diameter,
    # grain density ρs; mpm.constitutive.mu_i_return3)
    ("MODEL", 1), ("MUS", 1), ("MU2", 1), ("I0", 1), ("DGRAIN", 1), ("RHOS", 1),
    # periodic along x: the period (m; 0 = off). The grid's x nodes are then exactly one
    # period (node NN.x is node 0 again) and the point positions are wrapped into it
    ("PERIOD", 1),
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
    # bodies geometry (2-D plane strain, ``step_bodies`` only; all zero for a chute):
    # the cylinder shell (axis along y through CYL_C = (x, z)), radius, friction, its
    # current angular velocity about +y (s(t) omega a_y, rad/s, set per step by MpmSim) and
    # the point its torque is taken about (the body's centre, (x, z))
    ("CYL_ON", 1), ("CYL_C", 3), ("CYL_R", 1), ("CYL_MU", 1), ("CYL_W", 1), ("CYL_TC", 3),
    # fixed planes: how many, then MAX_PLANES records of PLANE_W slots (PL_<field> offsets)
    ("NPLANE", 1), ("PLANE", MAX_PLANES * PLANE_W),
)
_P, N_PARAMS = _offsets("P_", PARAMS)
globals().update(_P)   # P_DT, P_DX, ..., P_ROT_CZ

# accumulator vector ``acc``, generated the same way: A_<name> and N_ACC
STATS = ("VMAX", "NAN", "MLOST", "NPLASTIC", "NLOST")   # health statistics, S_<name>
N_STATS = len(STATS)
ACCUMULATORS = (
    ("WALL", N_WALLS * 3),   # per wall (row = wall id, mpm.boundary) impulse x, y, z, N s
    ("PRES", MAX_BINS),      # normal impulses on the retaining wall per height bin, N s
    ("BODY", BODY_SLOTS * BODY_W),   # bodies geometry: per body slot the BODY_FIELDS (B_<name>)
    ("STATS", N_STATS),      # health statistics (offsets S_<name> within the block)
)   # STATS last: MpmSim.reset_impulses zeroes acc[:A_STATS], read_stats acc[A_STATS:]
_A, N_ACC = _offsets("A_", ACCUMULATORS)
globals().update(_A)   # A_WALL, A_PRES, A_BODY, A_STATS
_S = _offsets("S_", [(name, 1) for name in STATS])[0]
globals().update(_S)   # S_VMAX, S_NAN, S_MLOST, S_NPLASTIC, S_NLOST
globals().update(_offsets("PL_", [(name, 1) for name in PLANE_FIELDS])[0])   # PL_PX, ..., PL_TCZ
globals().update(_offsets("B_", [(name, 1) for name in BODY_FIELDS])[0])     # B_IX, B_IZ, B_LY, B_WORK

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
    """Flat node index of the node (i, [j,] k). A column index outside [0, nn.x) can occur
    only on a periodic grid (elsewhere the padding keeps every stencil inside), where it is
    wrapped by one period."""
    i0 = I[0]
    if i0 < 0:
        i0 += nn[0]
    elif i0 >= nn[0]:
        i0 -= nn[0]
    r = 0
    if ti.static(dim == 2):
        r = i0 * nn[1] + I[1]
    else:
        r = (i0 * nn[1] + I[1]) * nn[2] + I[2]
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
    """Stable counting sort of the active particles into x-slabs of SLAB cells (by the
    first node column of their stencil): within a slab the particles are in ascending
    index order, exactly as a serial counting sort leaves them (the P2G sums, in that
    order, do not depend on the thread count). Parallel: BIN_BLOCKS contiguous particle
    blocks each count their points per slab (one histogram row per block, plain adds),
    one serial exclusive prefix sum in (slab, block) order gives every (block, slab) its
    first output slot, and the blocks scatter their points in index order.
    Also splits the slabs of each colour into P2G_GROUPS runs of about equal point
    counts (``_p2g``).
    I layout: [0, ns] slab starts, [ns+1, 2ns+1] per-slab counts, then the sorted
    particle ids (N), each particle's slab id (N, -1 if inactive), the block histograms /
    offsets (BIN_BLOCKS x ns) and, per colour, the first slab rank of each P2G group
    (P2G_GROUPS + 1)."""
    L = _LAY[dim]
    inv_dx = prm[P_INV_DX]
    ox = prm[P_ORIGIN]
    ns = ti.cast(prm[P_NSLAB] + 0.5, ti.i32)
    periodic = prm[P_PERIOD] > 0.0
    nxp = ti.cast(prm[P_NN] + 0.5, ti.i32)
    np_ = P.shape[0]
    cnt0 = ns + 1
    ord0 = 2 * (ns + 1)
    sid0 = ord0 + np_
    h0 = sid0 + np_
    g0 = h0 + BIN_BLOCKS * ns
    bsz = (np_ + BIN_BLOCKS - 1) // BIN_BLOCKS
    for b in range(BIN_BLOCKS):  # parallel: slab ids and per-block histograms
        for s in range(ns):
            I[h0 + b * ns + s] = 0
        for p in range(b * bsz, ti.min(b * bsz + bsz, np_)):
            s = -1
            if P[p, L["active"]] != 0.0:
                bx = ti.cast(ti.floor((P[p, L["x"]] - ox) * inv_dx - 0.5), ti.i32)
                if periodic and bx < 0:
                    # periodic: a stencil starting at column -1 is the last columns' (wrapped):
                    # the last slab, so that slab 0 keeps its own columns (same-colour slabs
                    # stay apart across the seam; MpmSim makes the slab count even)
                    bx += nxp
                s = ti.min(ti.max(bx // SLAB, 0), ns - 1)
                I[h0 + b * ns + s] = I[h0 + b * ns + s] + 1
            I[sid0 + p] = s
    ti.loop_config(serialize=True)
    for _k in range(1):  # serial: prefix sums (ns x BIN_BLOCKS) and the P2G groups
        acc = 0
        for s in range(ns):
            I[s] = acc
            for b in range(BIN_BLOCKS):
                c = I[h0 + b * ns + s]
                I[h0 + b * ns + s] = acc
                acc += c
            I[cnt0 + s] = acc - I[s]
        I[ns] = acc
        for colour in ti.static(range(2)):
            nk = (ns + 1 - colour) // 2
            tot = 0
            for k in range(nk):
                tot += I[cnt0 + 2 * k + colour]
            gb = g0 + colour * (P2G_GROUPS + 1)
            nxt = 0
            cum = 0
            for k in range(nk):
                # slab rank k goes to group floor(cum NG / tot): monotone in k, so every
                # group is a run of consecutive slabs
                gk = 0
                if tot > 0:
                    gk = ti.min(ti.cast(ti.cast(cum, ti.i64) * P2G_GROUPS // ti.cast(tot, ti.i64),
                                        ti.i32), P2G_GROUPS - 1)
                while nxt <= gk:
                    I[gb + nxt] = k
                    nxt += 1
                cum += I[cnt0 + 2 * k + colour]
            while nxt <= P2G_GROUPS:
                I[gb + nxt] = nk
                nxt += 1
    for b in range(BIN_BLOCKS):  # parallel: scatter in index order
        for p in range(b * bsz, ti.min(b * bsz + bsz, np_)):
            s = I[sid0 + p]
            if s >= 0:
                j = I[h0 + b * ns + s]
                I[ord0 + j] = p
                I[h0 + b * ns + s] = j + 1


@ti.func
def _p2g(dim: ti.template(), mode: ti.template(), P: ti.template(), G: ti.template(),
         prm: ti.template(), I: ti.template()):
    """P2G without atomics: slabs of one colour (even, then odd) touch disjoint node
    columns (a particle whose stencil starts in slab s writes columns
    [s SLAB, s SLAB + SLAB + 1], so slabs s and s + 2 never overlap), and each slab is
    scattered by one thread, its points in sorted order. The slabs of a colour are run in
    P2G_GROUPS groups of consecutive slabs with about equal point counts (the parallel
    loop is split statically by thread): which thread scatters a slab changes nothing in
    the sums."""
    dt = prm[P_DT]
    dx = prm[P_DX]
    inv_dx = prm[P_INV_DX]
    o = _pvec(prm, P_ORIGIN, dim)
    nnv = _nn(prm, dim)
    ns = ti.cast(prm[P_NSLAB] + 0.5, ti.i32)
    ord0 = 2 * (ns + 1)
    g0 = ord0 + 2 * P.shape[0] + BIN_BLOCKS * ns
    _bin(dim, P, prm, I)
    for colour in ti.static(range(2)):
        gb = g0 + colour * (P2G_GROUPS + 1)
        for g in range(P2G_GROUPS):
            for k in range(I[gb + g], I[gb + g + 1]):
                s = 2 * k + colour
                for j in range(I[s], I[s + 1]):
                    _p2g_one(dim, mode, P, G, I[ord0 + j], dt, dx, inv_dx, o, nnv)


@ti.func
def _wall(dim: ti.template(), acc: ti.template(), wid: ti.template(), v, m, nrm, mu,
          accumulate: ti.template()):
    vn = coulomb_contact(v, nrm, mu)
    imp = m * (v - vn)
    if ti.static(accumulate):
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
def _node_velocity(dim: ti.template(), G: ti.template(), prm: ti.template(),
                   acc: ti.template(), accumulate: ti.template(), n, m, dt, dx, o, g,
                   nz, ny, eps, nbins):
    """New velocity of grid node n (mass m > 0): momentum / mass + dt g, the prescribed
    rotation (verification), then the wall contacts in their fixed order. With
    ``accumulate`` the impulses on the walls (and the retaining-wall pressure bins) are
    added to acc; the caller then runs it serially in node order (``_grid_update``)."""
    v = _ld_vec(G, n, 1, dim) / m + dt * g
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
    if prm[P_BASE_ON] != 0.0 and pz <= eps:
        v, _imp = _wall(dim, acc, BASE, v, m, _axis(dim, dim - 1, 1.0), prm[P_MU_BASE], accumulate)
    if prm[P_BACK_ON] != 0.0 and px <= eps:
        v, _imp = _wall(dim, acc, BACK, v, m, _axis(dim, 0, 1.0), prm[P_MU_BACK], accumulate)
    ret_x = prm[P_RET_X]
    ret_h = prm[P_RET_H]
    if (prm[P_RET_ON] != 0.0 and px >= ret_x - eps and px <= ret_x + prm[P_RET_T] + eps
            and pz <= ret_h + eps):
        v, imp = _wall(dim, acc, RETAINING, v, m, _axis(dim, 0, -1.0), prm[P_MU_RET], accumulate)
        if ti.static(accumulate):
            if nbins > 0:
                b = ti.cast(ti.floor(pz / ret_h * nbins), ti.i32)
                b = ti.min(ti.max(b, 0), nbins - 1)
                acc[A_PRES + b] += imp[0]
    if prm[P_GATE_ON] != 0.0 and px >= prm[P_GATE_X] - eps:
        v, _imp = _wall(dim, acc, GATE, v, m, _axis(dim, 0, -1.0), prm[P_MU_GATE], accumulate)
    if ti.static(dim == 3):
        if prm[P_LAT_ON] != 0.0:
            hw = prm[P_LAT_HW]
            py = pos[1]
            if py <= -hw + eps:
                v, _imp = _wall(dim, acc, LAT_LEFT, v, m, _axis(dim, 1, 1.0), prm[P_MU_LAT], accumulate)
            if py >= hw - eps:
                v, _imp = _wall(dim, acc, LAT_RIGHT, v, m, _axis(dim, 1, -1.0), prm[P_MU_LAT], accumulate)
    return v


@ti.func
def _grid_update(dim: ti.template(), mode: ti.template(), G: ti.template(),
                 prm: ti.template(), acc: ti.template()):
    """Grid update in two loops. (1) Serial, in node order, over the nodes that can touch
    a wall (the rows of nodes along z whose x (and y) lie at a wall, and the bottom rows
    over the base, with a cell of slack): their wall impulses and pressure-bin impulses
    are summed into acc in the same order as a serial loop over all nodes would, so a run,
    its repetition, a checkpoint-resumed run and a run with another thread count give
    bitwise equal wall forces (parallel atomic adds would sum in a thread-dependent
    order). Nodes off the walls contribute nothing, so skipping them changes no sum.
    (2) Parallel over all nodes: the same velocity computation (same function, same
    arithmetic), stored. The serial loop only reads the grid, so it runs first."""
    dt = prm[P_DT]
    dx = prm[P_DX]
    o = _pvec(prm, P_ORIGIN, dim)
    g = _pvec(prm, P_GRAV, dim)
    damp = 1.0 / (1.0 + prm[P_DAMP] * dt)
    nbins = ti.cast(prm[P_NBINS] + 0.5, ti.i32)
    eps = 1e-6 * dx
    nnv = _nn(prm, dim)
    nz = nnv[dim - 1]
    ny = 1
    if ti.static(dim == 3):
        ny = nnv[1]
    n_rows = nnv[0] * ny
    # bottom rows over the base (pz <= eps), one cell of slack
    kb = 0
    if prm[P_BASE_ON] != 0.0:
        kb = ti.min(nz, ti.cast(ti.floor((eps + dx - o[dim - 1]) / dx), ti.i32) + 1)
    ti.loop_config(serialize=True)
    for r in range(n_rows):
        px = o[0] + dx * ti.cast(r // ny, float)
        full = 0
        if prm[P_BACK_ON] != 0.0 and px <= eps + dx:
            full = 1
        if (prm[P_RET_ON] != 0.0 and px >= prm[P_RET_X] - eps - dx
                and px <= prm[P_RET_X] + prm[P_RET_T] + eps + dx):
            full = 1
        if prm[P_GATE_ON] != 0.0 and px >= prm[P_GATE_X] - eps - dx:
            full = 1
        if ti.static(dim == 3):
            py = o[1] + dx * ti.cast(r % ny, float)
            hw = prm[P_LAT_HW]
            if prm[P_LAT_ON] != 0.0 and (py <= -hw + eps + dx or py >= hw - eps - dx):
                full = 1
        kmax = kb
        if full != 0:
            kmax = nz
        for k in range(kmax):
            n = r * nz + k
            m = G[n, 0]
            if m > 0.0:
                _v = _node_velocity(dim, G, prm, acc, True, n, m, dt, dx, o, g, nz, ny, eps, nbins)
    nnodes = G.shape[0]
    csz = (nnodes + GRID_CHUNKS - 1) // GRID_CHUNKS
    for cc in range(GRID_CHUNKS):  # parallel
        c = (cc * CHUNK_STRIDE) % GRID_CHUNKS
        for n in range(c * csz, ti.min(c * csz + csz, nnodes)):
            m = G[n, 0]
            if m > 0.0:
                v = _node_velocity(dim, G, prm, acc, False, n, m, dt, dx, o, g, nz, ny, eps, nbins)
                if ti.static(mode == T_FLIP):
                    _st_vec(G, n, 1 + dim, dim, _ld_vec(G, n, 1 + dim, dim) / m)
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
    mu_i = prm[P_MODEL] != 0.0
    mus = prm[P_MUS]
    mu2 = prm[P_MU2]
    i0 = prm[P_I0]
    dg = prm[P_DGRAIN]
    rhos = prm[P_RHOS]
    period = prm[P_PERIOD]
    nnv = _nn(prm, dim)
    np_ = P.shape[0]
    csz = (np_ + G2P_CHUNKS - 1) // G2P_CHUNKS
    # parallel over fixed particle chunks; the health statistics (max speed, NaN and
    # plastic counts) are reduced per chunk and added once per chunk: exact (a max and
    # integer counts), so independent of the order, and no per-point atomics on the
    # one shared cache line of acc
    for cc in range(G2P_CHUNKS):
        c = (cc * CHUNK_STRIDE) % G2P_CHUNKS
        vmax = 0.0
        n_nan = 0
        n_pl = 0
        for p in range(c * csz, ti.min(c * csz + csz, np_)):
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
                if period > 0.0:
                    xn[0] -= period * ti.floor((xn[0] - o[0]) / period)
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
                elif mu_i and plastic != 0:
                    if ti.static(dim == 2):
                        s2, sy, kind = stress_update_mu_i_ps(sig_old, syy_old, new_C, dt, K, Gm,
                                                             mus, mu2, i0, dg, rhos)
                        _st_mat(P, p, L["sig"], dim, s2)
                        P[p, L["syy"]] = sy
                    else:
                        s3, kind = stress_update_mu_i_3d(sig_old, new_C, dt, K, Gm, mus, mu2, i0, dg, rhos)
                        _st_mat(P, p, L["sig"], dim, s3)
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
                    n_pl += 1
                P[p, L["vol"]] = vol_new
                _st_vec(P, p, L["v"], dim, vp)
                _st_mat(P, p, L["C"], dim, new_C)
                _st_vec(P, p, L["x"], dim, xn)
                sp = vp.norm()
                if not (sp == sp):
                    n_nan += 1
                else:
                    vmax = ti.max(vmax, sp)
                out = 0
                for d in ti.static(range(dim)):
                    if xn[d] < lo[d] or xn[d] > hi[d]:
                        out = 1
                if out != 0:
                    P[p, L["active"]] = 0.0
                    acc[A_STATS + S_MLOST] += P[p, L["mass"]]
                    acc[A_STATS + S_NLOST] += 1.0
        if n_pl > 0:
            acc[A_STATS + S_NPLASTIC] += ti.cast(n_pl, float)
        if n_nan > 0:
            acc[A_STATS + S_NAN] += ti.cast(n_nan, float)
        ti.atomic_max(acc[A_STATS + S_VMAX], vmax)


_nd = ti.types.ndarray()


@ti.kernel
def step(dim: ti.template(), mode: ti.template(), P: _nd, G: _nd, prm: _nd, acc: _nd, I: _nd):
    """One full explicit step in one launch: clear grid, P2G, grid update, G2P."""
    _clear(dim, G)
    _p2g(dim, mode, P, G, prm, I)
    _grid_update(dim, mode, G, prm, acc)
    _g2p(dim, mode, P, G, prm, acc)


# ---------------------------------------------------------------- bodies geometry (2-D)
@ti.func
def _body_contact(dim: ti.template(), acc: ti.template(), slot: ti.template(), v, m, rt, nrm,
                  vw, mu, accumulate: ti.template()):
    """Contact of a node (velocity v, mass m) with body ``slot`` moving at vw there
    (:func:`mpm.boundary.moving_wall_contact`); rt = node position - the body's torque
    centre (x, z). With ``accumulate``, adds to the body's accumulator row the impulse by
    the material on the body I = m (v - v') (N s; the force on the body is I / dt), its
    moment about +y (r x I)_y = r_z I_x - r_x I_z (N m s; r = (r_x, 0, r_z)) and the
    work the body does on the material during the step, -I . vw (J). Returns v'."""
    vn = moving_wall_contact(v, vw, nrm, mu)
    if ti.static(accumulate):
        imp = m * (v - vn)
        row = A_BODY + slot * BODY_W
        acc[row + B_IX] += imp[0]
        acc[row + B_IZ] += imp[1]
        acc[row + B_LY] += rt[1] * imp[0] - rt[0] * imp[1]
        acc[row + B_WORK] += -(imp[0] * vw[0] + imp[1] * vw[1])
    return vn


@ti.func
def _body_node_velocity(dim: ti.template(), G: ti.template(), prm: ti.template(),
                        acc: ti.template(), accumulate: ti.template(), n, m, dt, dx, o, g, nz,
                        eps):
    """New velocity of grid node n (mass m > 0) in a bodies geometry (2-D, x-z): momentum /
    mass + dt g, then the cylinder, then the fixed planes in their order.

    Cylinder (inside contact): a node at distance rho = |x - c| >= R (on or beyond the
    shell; eps = 1e-6 dx of slack, as the chute walls) takes the contact with the inward
    normal n = -(x - c)/rho and the wall velocity of the rotating shell continued to the
    node, v_w = W y_hat x (x - c) = W (r_z, -r_x), W = s(t) omega a_y (prm CYL_W). Nodes
    inside the shell are free. A plane q: nodes with (x - p).n <= eps, v_w = 0."""
    v = _ld_vec(G, n, 1, dim) / m + dt * g
    i = n // nz
    k = n % nz
    pos = o + dx * ti.Vector([ti.cast(i, float), ti.cast(k, float)])
    if prm[P_CYL_ON] != 0.0:
        r = pos - _pvec(prm, P_CYL_C, dim)
        rho = r.norm()
        if rho >= prm[P_CYL_R] - eps:
            nrm = -r / rho
            w = prm[P_CYL_W]
            vw = w * ti.Vector([r[1], -r[0]])
            v = _body_contact(dim, acc, 0, v, m, pos - _pvec(prm, P_CYL_TC, dim), nrm, vw,
                              prm[P_CYL_MU], accumulate)
    nplane = ti.cast(prm[P_NPLANE] + 0.5, ti.i32)
    for q in ti.static(range(MAX_PLANES)):
        if q < nplane:
            b = P_PLANE + q * PLANE_W
            pp = ti.Vector([prm[b + PL_PX], prm[b + PL_PZ]])
            nrm = ti.Vector([prm[b + PL_NX], prm[b + PL_NZ]])
            if (pos - pp).dot(nrm) <= eps:
                tc = ti.Vector([prm[b + PL_TCX], prm[b + PL_TCZ]])
                v = _body_contact(dim, acc, 1 + q, v, m, pos - tc, nrm, 0.0 * nrm,
                                  prm[b + PL_MU], accumulate)
    return v


@ti.func
def _grid_update_bodies(dim: ti.template(), mode: ti.template(), G: ti.template(),
                        prm: ti.template(), acc: ti.template()):
    """Grid update of a bodies geometry, in two loops as ``_grid_update``: (1) serial, in
    node order, over every node with mass, adding the body impulses, moments and work to
    acc (the same sums in the same order for any thread count, repetition or resumed
    run; nodes off the bodies add nothing; a 2-D grid has few nodes, so the whole grid is
    walked); (2) parallel over all nodes: the same velocity computation, stored, then
    the FLIP old velocity and the viscous damping (preparation only) as for the chute."""
    dt = prm[P_DT]
    dx = prm[P_DX]
    o = _pvec(prm, P_ORIGIN, dim)
    g = _pvec(prm, P_GRAV, dim)
    damp = 1.0 / (1.0 + prm[P_DAMP] * dt)
    eps = 1e-6 * dx
    nnv = _nn(prm, dim)
    nz = nnv[dim - 1]
    nnodes = G.shape[0]
    ti.loop_config(serialize=True)
    for n in range(nnodes):
        m = G[n, 0]
        if m > 0.0:
            _v = _body_node_velocity(dim, G, prm, acc, True, n, m, dt, dx, o, g, nz, eps)
    csz = (nnodes + GRID_CHUNKS - 1) // GRID_CHUNKS
    for cc in range(GRID_CHUNKS):  # parallel
        c = (cc * CHUNK_STRIDE) % GRID_CHUNKS
        for n in range(c * csz, ti.min(c * csz + csz, nnodes)):
            m = G[n, 0]
            if m > 0.0:
                v = _body_node_velocity(dim, G, prm, acc, False, n, m, dt, dx, o, g, nz, eps)
                if ti.static(mode == T_FLIP):
                    _st_vec(G, n, 1 + dim, dim, _ld_vec(G, n, 1 + dim, dim) / m)
                _st_vec(G, n, 1, dim, v * damp)


@ti.kernel
def step_bodies(dim: ti.template(), mode: ti.template(), P: _nd, G: _nd, prm: _nd, acc: _nd,
                I: _nd):
    """One explicit step of a bodies geometry (2-D plane strain in x-z only): the chute's
    clear, P2G and G2P around the bodies' grid update ``_grid_update_bodies``."""
    _clear(dim, G)
    _p2g(dim, mode, P, G, prm, I)
    _grid_update_bodies(dim, mode, G, prm, acc)
    _g2p(dim, mode, P, G, prm, acc)
