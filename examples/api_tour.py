# %% [markdown]
# # A tour of granbench's Python API
#
# A plain script that is also a notebook (jupytext "percent" cells: open it in JupyterLab with
# jupytext, or VS Code, or run it: `python examples/api_tour.py [FOLDER]`). It runs the smallest
# case with a retaining wall — `impact_block:small`, made smaller still by two overrides (a 0.05 m
# high block of about 390 DEM grains, 0.25 s) —
# loads it with pandas, exports it in the import format and imports it back as another code would
# be, plots the wall force of both, prints the scorecard against our baselines, lists a sweep and
# builds the report. Everything is written under FOLDER (default: a new temporary folder); about
# 20-30 s on 2 cores once numba's cache is warm. The reference of every call: docs/API.md.

# %%
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")          # a script: figures go to files (drop this line in a notebook)
import matplotlib.pyplot as plt

import granbench

folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="granbench-tour-"))
results = folder / "results"
CASE, SHORT = "impact_block:small", {"run.end_time_s": 0.25, "geometry.sample_height_m": 0.05}

# %% [markdown]
# ## The case library and one resolved case

# %%
cases = granbench.list_cases()
print(cases[["name", "family", "variants"]].to_string(index=False))
view = granbench.show_case(CASE, SHORT)
print(f"\n{view.case.label}: {view.case.description}")
print(view.derived.head(8).to_string(index=False))

# %% [markdown]
# ## Run it (cached: a second call reruns nothing) and load it

# %%
path = granbench.run(CASE, "dem", SHORT, results=results)
run = path.load()
ts = run.timeseries                          # indexed by time_s (s); units in ts.attrs["units"]
print(run, f"\ncolumns: {', '.join(ts.columns[:8])} …")
print("unit of force_retaining_x_N:", ts.attrs["units"]["force_retaining_x_N"])
snaps = run.snapshots                        # one row per grain per snapshot time
print(f"snapshots: {len(run.snapshot_times_s)} times, {len(snaps)} rows, columns {', '.join(snaps.columns[:6])} …")
last = run.snapshot(run.snapshot_times_s[-1])
print(f"at t = {last.attrs['time_s']:g} s the grains' mean x is {last['position_x_m'].mean():.3f} m")
m = run.metrics().set_index("metric")
print(m.loc[["peak_kN_m", "t_peak_s", "static_kN_m", "arrival_s"], ["value", "unit"]].to_string())

# %% [markdown]
# ## Export it in the import format and import it back, as another code's result would come in

# %%
exported = granbench.export(path, csv=folder / "dem.csv", snapshots=folder / "dem.npz")
imp = granbench.import_result(folder / "dem.csv", "copy", snapshots=folder / "dem.npz", results=results,
                              force=True)
print(f"imported {imp.rows} rows and {imp.snapshots} snapshots as {imp.solver}: {imp.path.name}")
other = imp.path.load()

# %% [markdown]
# ## The wall force of both, per unit width

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for r, style in ((run, "-"), (other, "--")):
    f = r.timeseries["force_retaining_normal_N"] / r.channel_width_m / 1e3
    ax.plot(f.index, f, style, label=f"{r.solver}")
ax.set_xlabel("time since release (s)")
ax.set_ylabel("retaining wall, normal force (kN/m, raw)")
ax.legend(title=CASE)
fig.tight_layout()
fig.savefig(folder / "wall_force.png", dpi=120)
plt.close(fig)
print(f"figure: {folder / 'wall_force.png'}")

# %% [markdown]
# ## The scorecard: where the import falls against our DEM and MPM baselines
# (the baselines are of the whole impact_block:small, not of this smaller, shorter block: the notes say
# so, and the verdicts compare two cases — this shows the call, not a validation)

# %%
card = granbench.score(other)
print(card[["against", "metric", "unit", "value", "lo", "hi", "verdict"]].to_string(index=False))
for note in card.attrs["notes"]:
    print(f"note: {note}")

# %% [markdown]
# ## A sweep (listed only: dry_run) and the report of what exists

# %%
plan = granbench.sweep(CASE, {"preparation.initial_velocity_m_s": [1.0, 2.0]}, SHORT, solver="dem",
                       results=results, dry_run=True)
print(plan.table[["state", "solver", "preparation.initial_velocity_m_s"]].to_string(index=False))
rep = granbench.report(CASE, solver="dem", overrides=SHORT, results=results, out=folder / "reports", run=False,
                       force=True)
print(f"report: {rep.pages}\nindex: {rep.index}")

# %% [markdown]
# ## Errors are typed, never SystemExit

# %%
try:
    granbench.load_case(CASE, {"geometry.inclination_deg": -5})
except granbench.CaseError as e:                 # a granbench.GranbenchError and a ValueError
    print(f"CaseError: {e}")
