"""The one wall registry of the chute frame (DESIGN.md §2), shared by both solvers and compare.

Each wall has a name, a stable integer id, its outward normal (from the grains INTO
the wall: the direction of the force the grains exert on it when pressing), the
tangent along which the tangential force component is reported, and which
friction coefficient of ``case.material`` it uses.

The force a result file stores for a wall is the force BY the grains ON the wall,
in N, in the chute frame; the normal component is F·n (compression > 0) and the
tangential component F·t.

Friction per wall (both solvers take each wall's coefficient from :meth:`WallSpec.friction_of`; a
solver that models a wall without friction says so in its descriptor, ``frictionless_walls``; the
DEM builds its planes from these normals; the MPM node contact restates each normal in its
compiled wall code, mpm/kernels.py, and takes only the ids and coefficients from here):

=================  ==========================  =================================================
wall               friction                    note
=================  ==========================  =================================================
base               material.friction_base
lateral_left/right material.friction_lateral   MPM 2-D: plane strain, no wall to rub against
retaining          material.friction_wall
gate               0 (frictionless)            preparation only: removed at release
back               DEM 0, MPM friction_wall    documented difference, docs/DECISIONS.md
=================  ==========================  =================================================

The back wall (x = 0, behind the sample) is a solver difference kept on purpose
for now: the DEM sample is settled against a smooth back wall and its packing
cache and baselines rest on it; the MPM sample has always used the rigid-wall
coefficient. After release both samples move away from it at once and neither
solver records a back-wall force above noise in the library cases; changing
either would change every stored result, so it is written down here and in
docs/DECISIONS.md instead of being hidden in two solvers.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WallSpec:
    """One wall of the chute frame.

    ``normal_out``: unit vector from the grains into the wall; ``tangent``: the
    direction of the reported tangential component; ``friction``: the name of the
    ``case.material`` attribute holding its Coulomb coefficient, or None for a frictionless
    wall; ``reported``: whether result files carry its force.
    """

    name: str
    id: int
    normal_out: tuple
    tangent: tuple
    friction: str | None
    reported: bool
    doc: str

    def friction_of(self, material, solver: str | None = None) -> float:
        """The Coulomb coefficient (1) this wall has for ``solver`` (a registered solver's name; 0 for
        a wall its descriptor lists in ``frictionless_walls``; None or an imported result: the
        material's coefficient)."""
        if self.friction is None:
            return 0.0
        if solver is not None:
            from .solvers import find
            d = find(solver)
            if d is not None and self.name in d.frictionless_walls:
                return 0.0
        return float(getattr(material, self.friction))


CHUTE_WALLS: tuple[WallSpec, ...] = (
    WallSpec("base", 0, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0), "friction_base", True,
             "chute base z = 0; tangential > 0: drag down the chute"),
    WallSpec("lateral_left", 1, (0.0, -1.0, 0.0), (1.0, 0.0, 0.0), "friction_lateral", True,
             "lateral wall y = -W/2"),
    WallSpec("lateral_right", 2, (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), "friction_lateral", True,
             "lateral wall y = +W/2"),
    WallSpec("retaining", 3, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), "friction_wall", True,
             "retaining wall x = x_wall (panel up to its height); tangential > 0: drag up the wall"),
    WallSpec("gate", 4, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), None, False,
             "gate x = gate_x, holds the sample during preparation, removed at release"),
    WallSpec("back", 5, (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), "friction_wall", False,
             "back wall x = 0 behind the sample (DEM models it frictionless: see the module docstring)"),
)

BY_NAME: dict[str, WallSpec] = {w.name: w for w in CHUTE_WALLS}
REPORTED: tuple[str, ...] = tuple(w.name for w in CHUTE_WALLS if w.reported)


def wall(name: str) -> WallSpec:
    """The registry entry of wall ``name`` (KeyError names the known walls)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown wall {name!r}; known: {', '.join(BY_NAME)}") from None
