"""Compiled step driver: runs many velocity-Verlet steps without returning to Python.

Per step two parallel regions: the pair forces (:func:`dem.pairs.pair_forces`), then the per-grain
accumulation (primitives, gravity) fused with the kick and the next drift
(:func:`dem.accumulate.gather`). The driver returns to Python when the neighbour list must be
rebuilt (largest displacement > skin/2), when an overlap exceeds the bound, or when all steps are
done. Its arguments are the records of :mod:`dem.records`.
"""

from __future__ import annotations

from numba import njit

from .accumulate import HALF_KICK, KICK_DRIFT, gather
from .bodies import update_poses
from .integrate import kick_drift
from .pairs import pair_forces

DONE, NEED_REBUILD, OVERLAP = 0, 1, 2


@njit(cache=True)
def advance(nsteps, drifted, t0, grains, pairs, walls, motion, law, sums, step):
    """Advance up to ``nsteps`` steps from the time ``t0`` (s) of the last completed step.

    ``drifted``: the first half kick and drift of the current step are already done (a previous
    call stopped for a rebuild). Returns ``(steps_completed, status, max_overlap)``; with status
    NEED_REBUILD the next step is drifted and awaits its forces: rebuild, then call again with
    ``drifted=True``. With DONE velocities are at full steps and forces current. Moving primitives
    take their pose at each step's force time t0 + (k + 1) dt (:func:`dem.bodies.update_poses`).
    ``step`` (:class:`dem.records.Step`): dt, half skin, overlap bound, periodic lengths, gravity.
    """
    dt = step.dt
    if not drifted:
        kick_drift(grains, dt, sums.chunk_disp)
    omax = 0.0
    for k in range(nsteps):
        dmax = 0.0
        for c in range(sums.chunk_disp.shape[0]):
            if sums.chunk_disp[c] > dmax or sums.chunk_disp[c] != sums.chunk_disp[c]:
                dmax = sums.chunk_disp[c]
        if not dmax <= step.half_skin:
            return k, NEED_REBUILD, omax
        if step.any_moving:
            update_poses(t0 + (k + 1) * dt, motion, walls)
        if pairs.i.shape[0] > 0:
            pair_forces(grains, pairs, law, dt, dt, sums.chunk_ovl, (step.period_x, step.period_y))
            for c in range(sums.chunk_ovl.shape[0]):
                if sums.chunk_ovl[c] > omax:
                    omax = sums.chunk_ovl[c]
        mode = KICK_DRIFT if k < nsteps - 1 else HALF_KICK
        gather(grains, pairs, walls, law, sums, step.gravity, dt, dt, dt, mode)
        for c in range(sums.wall_ovl.shape[0]):
            if sums.wall_ovl[c] > omax:
                omax = sums.wall_ovl[c]
        if omax > step.ovl_bound:
            return k + 1, OVERLAP, omax
    return nsteps, DONE, omax
