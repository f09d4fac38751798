"""What the MPM model can run, asked before a worker starts (its descriptor's ``check``,
mpm/descriptor.py; the hook: granbench/cases/runner/capability.py).

Pure Python of the contract (no Taichi): every valid chute case runs; a bodies case runs when
:func:`mpm.bodies.plan` accepts it (one cylinder about ±y in plane strain, fixed planes).
"""
from __future__ import annotations

from granbench.mpm import bodies as mb


def check(case) -> None:
    """None if the MPM model can run the validated ``case``; ValueError naming every body and
    setting it cannot represent otherwise (:func:`mpm.bodies.plan`'s message)."""
    if not case.geometry.is_chute:
        mb.plan(case)
