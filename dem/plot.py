"""Quick-look figure of a DEM chute result: wall force history + side-view snapshots.

    python -m dem.plot RESULT.h5 OUT.png [--times 0 0.3 0.6 0.9 1.2 1.5]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def figure(result_path, out_png, times=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    from cases.results import read_result

    r = read_result(result_path, allow_incomplete=True)
    case = r.case
    ts = r.timeseries
    t = ts["time_s"]
    W = r.channel_width_m
    geo = case["geometry"] if case else {}
    snaps = r.snapshots
    if times is None:
        want = np.linspace(0.0, t[-1], 6)
    else:
        want = np.asarray(times, float)
    picked = []
    for tw in want:
        k = int(np.argmin([abs(s.time_s - tw) for s in snaps]))
        if k not in picked:
            picked.append(k)
    ncol = 3
    nrow = 1 + int(np.ceil(len(picked) / ncol))
    fig = plt.figure(figsize=(15, 3.4 * nrow), constrained_layout=True)
    gs = fig.add_gridspec(nrow, ncol)
    ax = fig.add_subplot(gs[0, :2])
    for key, lab, style in (("force_retaining_normal_N", "retaining wall, normal", "-"),
                            ("force_retaining_tangential_N", "retaining wall, tangential (up the wall)", "--")):
        if key in ts:
            ax.plot(t, ts[key] / W / 1e3, style, label=lab)
    ax.set_xlabel("time since release t [s]")
    ax.set_ylabel("force per unit width [kN/m]")
    ax.axhline(0, color="0.7", lw=0.5)
    if case and case.get("reference", {}).get("measured_peak_force_kN_m"):
        ax.axhline(case["reference"]["measured_peak_force_kN_m"], color="k", ls=":", lw=1,
                   label="measured peak (experiment, full size)")
    k = int(np.argmax(ts["force_retaining_normal_N"])) if "force_retaining_normal_N" in ts else None
    if k is not None:
        fpk = ts["force_retaining_normal_N"][k]
        ax.plot(t[k], fpk / W / 1e3, "o", color="C3",
                label=f"peak {fpk:.1f} N = {fpk / W / 1e3:.3f} kN/m at {t[k]:.3f} s")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{r.attrs.get('case_label', '')} — DEM, {r.attrs.get('dem_particles', '?')} spheres, "
                 f"dt = {r.attrs['dt_s']:.3g} s; forces = impulse / {t[1] - t[0]:.3g} s interval")
    ax2 = fig.add_subplot(gs[0, 2])
    ax2.plot(t, ts["kinetic_energy_J"], label="translational")
    if "kinetic_energy_rot_J" in ts:
        ax2.plot(t, ts["kinetic_energy_rot_J"], label="rotational")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("kinetic energy [J]")
    ax3 = ax2.twinx()
    ax3.plot(t, ts["mass_lost_kg"], color="C2", ls=":", label="mass lost")
    ax3.set_ylabel("mass lost [kg]", color="C2")
    ax2.legend(loc="upper left", fontsize=8)
    xmax = geo.get("chute_length_m", None)
    vmax = max(1e-9, max(float(np.linalg.norm(snaps[k]["velocity_m_s"], axis=1).max()) for k in picked))
    for n, k in enumerate(picked):
        s = snaps[k]
        a = fig.add_subplot(gs[1 + n // ncol, n % ncol])
        p = s["position_m"]
        rad = s["radius_m"]
        order = np.argsort(p[:, 1])          # far side first
        sp = np.linalg.norm(s["velocity_m_s"], axis=1)
        ec = EllipseCollection(2 * rad[order], 2 * rad[order], np.zeros(len(rad)), units="xy",
                               offsets=p[order][:, [0, 2]], offset_transform=a.transData,
                               cmap="viridis", edgecolors="k", linewidths=0.1)
        ec.set_array(sp[order])
        ec.set_clim(0, vmax)
        a.add_collection(ec)
        a.axhline(0, color="k", lw=1)
        if geo.get("retaining_wall"):
            a.plot([geo["wall_x_m"]] * 2, [0, geo["wall_height_m"]], color="C3", lw=3)
        a.set_xlim(-0.02, xmax if xmax else p[:, 0].max() + 0.05)
        a.set_ylim(-0.02, max(0.2, (geo.get("wall_height_m") or 0.2) + 0.05))
        a.set_aspect("equal")
        a.set_xlabel("x along the chute [m]")
        a.set_ylabel("z normal to the base [m]")
        a.set_title(f"t = {s.time_s:.3f} s ({len(rad)} grains)")
    fig.colorbar(ec, ax=fig.axes[-1], label="speed [m/s]", shrink=0.8)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result")
    ap.add_argument("out")
    ap.add_argument("--times", type=float, nargs="*")
    a = ap.parse_args(argv)
    figure(a.result, a.out, a.times)
    return 0


if __name__ == "__main__":
    sys.exit(main())
