"""Result arrays as pandas frames, with ONE naming rule for every column of the API.

The rule
--------
A column keeps the name the result file stores (``cases/results_layout.py``: a quantity, then its
unit: ``kinetic_energy_J``, ``force_retaining_normal_N``, ``body_drum_power_W``, ``mass_kg``). A
stored column with more than one value per row becomes one scalar column per component, the
component inserted before the unit::

    <stored name without its unit>_<component>_<unit>

with the component ``x``, ``y``, ``z`` for an axis of the case's frame (the chute frame of a chute
case, the lab frame of a bodies case), ``xx`` … ``zz`` for the two axes of a stress, ``bin<i>`` for a
wall-pressure bin (bin 0 lowest) and the index for anything else (a tracked grain, first axis):

=====================================  =========================================================
stored column (shape per row)          columns of the frame
=====================================  =========================================================
``force_<wall>_N`` (3)                 ``force_<wall>_x_N``, ``force_<wall>_y_N``, ``force_<wall>_z_N``
                                       (beside the stored ``force_<wall>_normal_N``, ``_tangential_N``)
``body_<name>_force_N`` (3)            ``body_<name>_force_x_N`` …
``body_<name>_torque_Nm`` (3)          ``body_<name>_torque_x_Nm`` … (N·m)
``wall_pressure_Pa`` (bins)            ``wall_pressure_bin0_Pa`` …
``tracked_position_m`` (k, 3)          ``tracked_position_0_x_m`` … ``tracked_position_1_z_m``
``tracked_velocity_m_s`` (k, 3)        ``tracked_velocity_0_x_m_s`` …
snapshot ``position_m`` (3)            ``position_x_m`` …; ``velocity_x_m_s`` …, ``angular_velocity_x_rad_s``
snapshot ``stress_Pa`` (3, 3)          ``stress_xx_Pa``, ``stress_xy_Pa`` … ``stress_zz_Pa``
=====================================  =========================================================

So a wall's force reads ``force_retaining_x_N`` beside ``force_retaining_normal_N``: one pattern.
The names of earlier versions (``retaining_Fx_N``, ``drum_Tx_Nm``, ``tracked0_x_m``) are not
columns any more; ``df.attrs["old_names"]`` maps each of them to its column, for migrating code.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

_XYZ = ("x", "y", "z")
# the unit suffixes of stored names, longest first (a name ends with its unit: cases/results_layout.py)
_SUFFIXES = ("_rad_s", "_m_s", "_Nm", "_m3", "_Pa", "_kg", "_N", "_W", "_J", "_m", "_s")
_TWO_AXES = frozenset({"stress_Pa"})   # both axes of the frame (a tensor)


def split_unit(col: str) -> tuple[str, str]:
    """``"force_retaining_N"`` → (``"force_retaining"``, ``"_N"``); a name with no known unit
    suffix → (name, "")."""
    for s in _SUFFIXES:
        if col.endswith(s) and len(col) > len(s):
            return col[:-len(s)], s
    return col, ""


def component_names(col: str, shape: tuple) -> list[tuple[str, tuple]]:
    """[(column name, index into one row)] of the stored column ``col`` with per-row ``shape``."""
    if shape == ():
        return [(col, ())]
    stem, unit = split_unit(col)
    out = []
    for idx in np.ndindex(*shape):
        if col == "wall_pressure_Pa" and len(shape) == 1:
            comp = f"bin{idx[0]}"
        elif col in _TWO_AXES and len(shape) == 2 and shape == (3, 3):
            comp = _XYZ[idx[0]] + _XYZ[idx[1]]
        elif shape[-1] == 3:
            comp = "_".join([*map(str, idx[:-1]), _XYZ[idx[-1]]])
        else:
            comp = "_".join(map(str, idx))
        out.append((f"{stem}_{comp}{unit}", idx))
    return out


def _old_name(col: str, name: str, idx: tuple, body_names) -> str | None:
    """The name an earlier version gave this component (for ``attrs["old_names"]``), or None."""
    if len(idx) == 1 and col.startswith("force_") and col.endswith("_N") and col.count("_") == 2:
        return f"{col[6:-2]}_F{_XYZ[idx[0]]}_N"
    for b in body_names:
        if col == f"body_{b}_force_N":
            return f"{b}_F{_XYZ[idx[0]]}_N"
        if col == f"body_{b}_torque_Nm":
            return f"{b}_T{_XYZ[idx[0]]}_Nm"
    if col == "tracked_position_m" and len(idx) == 2:
        return f"tracked{idx[0]}_{_XYZ[idx[1]]}_m"
    if col == "tracked_velocity_m_s" and len(idx) == 2:
        return f"tracked{idx[0]}_v{_XYZ[idx[1]]}_m_s"
    return None


def split_columns(timeseries: dict, units: dict, body_names=(), wall_pressure_edges_m=None) -> pd.DataFrame:
    """The stored time series (column → array, first axis the rows) as a frame of scalar float64
    columns indexed by ``time_s`` (s), named by the module's rule. ``attrs``: ``units`` (column →
    unit, ``time_s`` included), ``source`` (column → stored column and index, ``"force_retaining_N[0]"``),
    ``old_names`` (earlier name → column), ``wall_pressure_edges_m`` (bin edges over the wall
    height, m) when the file has them."""
    body_names = tuple(body_names)
    time = np.asarray(timeseries.get("time_s", np.zeros(0)), float)
    data, unit_of, source, old = {}, {"time_s": units.get("time_s", "s")}, {}, {}
    for col, arr in timeseries.items():
        if col == "time_s":
            continue
        arr = np.asarray(arr, float)
        for name, idx in component_names(col, arr.shape[1:]):
            if name in data or name == "time_s":
                raise ValueError(f"time-series columns {source.get(name, 'time_s')} and {col} would both be "
                                 f"named {name!r}")
            data[name] = arr[(slice(None), *idx)]
            unit_of[name] = units.get(col, "")
            source[name] = f"{col}[{', '.join(map(str, idx))}]" if idx else col
            was = _old_name(col, name, idx, body_names) if idx else None
            if was:
                old[was] = name
    df = pd.DataFrame(data, index=pd.Index(time, name="time_s"), dtype="float64")
    df.attrs.update(units=unit_of, source=source, old_names=old)
    if wall_pressure_edges_m is not None:
        df.attrs["wall_pressure_edges_m"] = [float(x) for x in np.asarray(wall_pressure_edges_m, float)]
    return df


def snapshot_frame(snapshots, field_units: dict) -> pd.DataFrame:
    """The snapshots (``cases.results.Snapshot``: ``time_s``, ``fields``) as one long frame: one row
    per point (DEM grain, MPM material point) per snapshot time, indexed by (``time_s`` (s),
    ``point``: the row in that snapshot, 0…n−1), one column per scalar component by the module's
    rule (``position_x_m``, ``velocity_z_m_s``, ``mass_kg``, ``volume_m3``, ``stress_xz_Pa``, ``id``,
    ``colour`` …). Float fields are float64, integer ones (``id``, ``colour``) int64; a field that
    one snapshot lacks is NaN there. ``attrs["units"]``: column → unit; ``attrs["source"]``:
    column → stored field and index."""
    parts, units, source = [], {"time_s": "s", "point": "1"}, {}
    for s in snapshots:
        cols = {}
        n = None
        for field, arr in s.fields.items():
            arr = np.asarray(arr)
            n = len(arr) if n is None else n
            for name, idx in component_names(field, arr.shape[1:]):
                v = arr[(slice(None), *idx)]
                cols[name] = v.astype(np.int64) if np.issubdtype(v.dtype, np.integer) else v.astype(np.float64)
                units[name] = field_units.get(field, "")
                source[name] = f"{field}[{', '.join(map(str, idx))}]" if idx else field
        n = n or 0
        index = pd.MultiIndex.from_arrays([np.full(n, float(s.time_s)), np.arange(n)], names=["time_s", "point"])
        parts.append(pd.DataFrame(cols, index=index))
    if parts:
        df = pd.concat(parts)
    else:
        df = pd.DataFrame(index=pd.MultiIndex.from_arrays([np.zeros(0), np.zeros(0, np.int64)],
                                                          names=["time_s", "point"]))
    df.attrs.update(units={k: v for k, v in units.items() if k in df.columns or k in ("time_s", "point")},
                    source=source)
    return df
