"""``granbench sweep``: the runner's sweep (cases.sweep) with compare's measures in its table."""

from __future__ import annotations

import sys

from cases import sweep

from .metrics import run_metrics


def sweep_metrics(path) -> dict:
    """The sweep table's columns from compare's definitions (see compare.metrics)."""
    m = run_metrics(path)
    return {"peak_force_kN_m": m["peak_kN_m"], "t_peak_s": m["t_peak_s"], "static_force_kN_m": m["static_kN_m"],
            "arrival_time_s": m["arrival_s"], "front_max_m": m["runout_m"],
            "dead_zone_length_m": m.get("deadzone_length_m", float("nan")),
            "dead_zone_area_m2": m.get("deadzone_area_m2", float("nan"))}


def main(argv=None) -> int:
    return sweep.main(argv, metrics_fn=sweep_metrics)


if __name__ == "__main__":
    sys.exit(main())
