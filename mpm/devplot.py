"""Developer figure of one MPM result file: wall-force history and snapshots.

    python -m mpm.devplot RESULT.h5 OUT.png [--times 0 0.2 0.4 ...]

Reads the file through ``cases.results.read_result`` only (what compare would see).
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def make_figure(result_path, png_path, times=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from cases.results import read_result

    r = read_result(result_path, allow_incomplete=True)
    ts = r.timeseries
    t = ts["time_s"]
    w = r.channel_width_m
    case = r.case
    geo = case["geometry"]
    theta = math.radians(geo["inclination_deg"])
    snaps = r.snapshots
    mass0 = snaps[0]["mass_kg"].sum()
    weight = mass0 * 9.81
    if times is None:
        times = np.linspace(0.0, t[-1], 8)
    chosen = []
    for tt in times:
        k = int(np.argmin([abs(s.time_s - tt) for s in snaps]))
        if k not in chosen:
            chosen.append(k)
    ncol = 4
    nrow_s = int(math.ceil(len(chosen) / ncol))
    fig = plt.figure(figsize=(16, 4.2 + 2.6 * nrow_s))
    gs = fig.add_gridspec(1 + nrow_s, ncol, height_ratios=[1.6] + [1.0] * nrow_s)
    ax = fig.add_subplot(gs[0, :2])
    Fn = ts["force_retaining_normal_N"]
    Ft = ts["force_retaining_tangential_N"]
    ax.plot(t, Fn / w / 1e3, label="retaining wall, normal")
    ax.plot(t, Ft / w / 1e3, label="retaining wall, tangential (up the wall > 0)", lw=0.8)
    i = int(np.argmax(Fn))
    ax.plot(t[i], Fn[i] / w / 1e3, "ko", ms=4)
    ax.annotate(f"peak {Fn[i] / w / 1e3:.3f} kN/m at {t[i]:.3f} s", (t[i], Fn[i] / w / 1e3),
                textcoords="offset points", xytext=(12, -28),
                arrowprops=dict(arrowstyle="-", lw=0.5))
    ax.axhline(weight * math.sin(theta) / w / 1e3, color="gray", ls=":", lw=0.8,
               label="W sin θ / width")
    ax.set_xlabel("time since release t (s)")
    ax.set_ylabel("force per unit width (kN/m)")
    ax.set_title(f"MPM {case['name']}{':' + r.attrs.get('case_variant', '') if r.attrs.get('case_variant') else ''}"
                 f" — wall force (interval means over {case['output']['timeseries_interval_s']:g} s)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax2 = fig.add_subplot(gs[0, 2:])
    ax2.plot(t, ts["force_base_normal_N"], label="base, normal")
    ax2.plot(t, ts["force_base_tangential_N"], label="base, tangential (down-chute drag > 0)")
    ax2.axhline(weight * math.cos(theta), color="gray", ls=":", lw=0.8, label="W cos θ")
    ax2.set_xlabel("time since release t (s)")
    ax2.set_ylabel("force on the base (N)")
    ax3 = ax2.twinx()
    ax3.plot(t, ts["kinetic_energy_J"], color="C3", lw=0.8, label="kinetic energy")
    ax3.set_ylabel("kinetic energy (J)", color="C3")
    ax2.legend(fontsize=8, loc="center right")
    ax2.grid(alpha=0.3)
    ax2.set_title(f"base force and kinetic energy (model width {w:g} m, mass {mass0:.3f} kg)")
    vmax = max(np.linalg.norm(snaps[k]["velocity_m_s"], axis=1).max() for k in chosen) or 1.0
    L = geo["chute_length_m"]
    zt = 1.1 * max(geo["sample_height_m"], geo.get("wall_height_m") or 0.0)
    sc = None
    for j, k in enumerate(chosen):
        a = fig.add_subplot(gs[1 + j // ncol, j % ncol])
        s = snaps[k]
        x, z = s["position_m"][:, 0], s["position_m"][:, 2]
        sp = np.linalg.norm(s["velocity_m_s"], axis=1)
        sc = a.scatter(x, z, c=sp, s=1.0, cmap="viridis", vmin=0, vmax=vmax, rasterized=True)
        a.axhline(0.0, color="k", lw=1)
        if geo.get("retaining_wall"):
            a.plot([geo["wall_x_m"]] * 2, [0, geo["wall_height_m"]], color="k", lw=2)
        a.set_xlim(-0.02, L)
        a.set_ylim(-0.02, zt)
        a.set_aspect("equal")
        a.set_title(f"t = {s.time_s:.3f} s", fontsize=9)
        a.set_xlabel("x along chute (m)", fontsize=8)
        a.set_ylabel("z normal to base (m)", fontsize=8)
        a.tick_params(labelsize=7)
    fig.colorbar(sc, ax=fig.axes[3:], shrink=0.8, label="speed |v| (m/s)")
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return {"peak_retaining_normal_N": float(Fn[i]), "peak_time_s": float(t[i]),
            "peak_kN_per_m": float(Fn[i] / w / 1e3), "width_m": w,
            "final_retaining_normal_N": float(Fn[-1])}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m mpm.devplot")
    ap.add_argument("result")
    ap.add_argument("png")
    ap.add_argument("--times", type=float, nargs="*")
    a = ap.parse_args(argv)
    print(json.dumps(make_figure(a.result, a.png, a.times)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
