"""Peer workloads: other DEM codes run on a workload we generate, so that a rate and a physical
answer of ours can be set beside theirs (issue 26 item 4). Plain Python + numpy; nothing here
imports a solver: the peer code is run as an external program when it is on PATH.

``lammps_chute``: LAMMPS's granular chute benchmark (its ``bench/in.chute``) in LAMMPS's own units.
"""
