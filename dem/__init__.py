"""granbench DEM solver: linear spring-dashpot spheres with Coulomb friction (numba).

Imports ``cases`` only (never mpm/ or compare/). Entry point: :func:`dem.solver.run`.
"""

__version__ = "0.1.0"
