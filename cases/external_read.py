"""Reading and checking an import's force file (:mod:`cases.external`'s docstring: "The force
file"): :func:`read_external` parses the header's columns, loads the case, converts every value
to SI units and the chute frame and reads the snapshot file beside it, into an
:class:`ExternalData` in memory; every problem is a
:class:`cases.external_format.ExternalFormatError` naming the file, line, column, key and value.

Re-exported by :mod:`cases.external`, which writes the result.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import external_checks as X     # the bounds and file rules of an import (issue 24)
from .external_csv import _numbers, _read_text, _split, _unit_error
from .external_format import (_COLUMN, COMPONENTS, FORCE_UNITS, FORMAT_VERSION, KEYS, NAN_IF_ABSENT, PROJECTED,
                              REQUIRED_KEYS, SCALARS, TIME_UNITS, VECTOR, ExternalFormatError, _hint,
                              import_hash)
from .external_snapshots import read_snapshots
from .loader import CaseError, load_case
from .results import WALL_FRAME, WALLS


@dataclass(frozen=True)
class Column:
    """One parsed header column: kind "time" | "force" | "scalar"; for a force the wall and the
    component; ``target`` the result column; ``factor`` to SI; ``per_width`` (× channel width)."""

    index: int        # 1-based
    text: str
    kind: str
    unit: str
    factor: float
    wall: str = ""
    component: str = ""
    target: str = ""
    per_width: bool = False


@dataclass
class ExternalData:
    """A checked import in memory, in SI units and the chute frame.

    ``time_s`` (T,), s; ``forces_N``: wall → (T, 3) force by the grains on the wall, N, NaN where the
    file gives no component; ``scalars``: result column → (T,) (only those given); ``snapshots``:
    [(time_s, {field: array})]; ``provenance``: what goes into the result's extra_json;
    ``warnings``: notes for the user (a case hash that changed, …)."""

    path: Path
    sha256: str
    keys: dict
    case: object
    channel_width_m: float
    time_s: np.ndarray
    forces_N: dict
    scalars: dict
    columns: tuple
    snapshots: list = field(default_factory=list)
    snapshots_path: Path | None = None
    snapshots_sha256: str = ""
    not_given: list = field(default_factory=list)
    provenance: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


def _parse_column(path: Path, line: int, index: int, text: str) -> Column:
    m = _COLUMN.match(text)
    if not m:
        raise ExternalFormatError(path, "a column is NAME [UNIT], e.g. 'time [s]', 'retaining Fx [N]', "
                                  "'retaining normal [kN/m]'", line=line, column=index, key=text.strip())
    name, unit = " ".join(m.group(1).split()), m.group(2)
    if name == "time":
        if unit not in TIME_UNITS:
            _unit_error(path, line, index, text.strip(), unit, TIME_UNITS)
        return Column(index, text.strip(), "time", unit, TIME_UNITS[unit], target="time_s")
    if name in SCALARS:
        target, units = SCALARS[name]
        if unit not in units:
            _unit_error(path, line, index, text.strip(), unit, units)
        return Column(index, text.strip(), "scalar", unit, units[unit], target=target)
    parts = name.split(" ")
    if len(parts) == 2 and parts[1] in COMPONENTS:
        wall, comp = parts
        if wall not in WALLS:
            raise ExternalFormatError(path, f"unknown wall {wall!r}; walls: {', '.join(WALLS)}" + _hint(wall, WALLS),
                                      line=line, column=index, key=text.strip(), value=wall)
        if unit not in FORCE_UNITS:
            _unit_error(path, line, index, text.strip(), unit, FORCE_UNITS)
        factor, per_width = FORCE_UNITS[unit]
        return Column(index, text.strip(), "force", unit, factor, wall=wall, component=comp,
                      target=f"force_{wall}_N", per_width=per_width)
    if len(parts) == 2 and parts[0] in WALLS:
        raise ExternalFormatError(path, f"unknown force component {parts[1]!r}; components: {', '.join(COMPONENTS)}"
                                  + _hint(parts[1], COMPONENTS), line=line, column=index, key=text.strip(),
                                  value=parts[1])
    known = ["time", *(f"WALL {c}" for c in COMPONENTS), *SCALARS]
    raise ExternalFormatError(path, f"unknown column {name!r}; columns: {', '.join(known)} (WALL: "
                              f"{', '.join(WALLS)})" + _hint(name, ["time", *SCALARS,
                                                                    *(f"{w} {c}" for w in WALLS for c in COMPONENTS)]),
                              line=line, column=index, key=text.strip(), value=name)


def _number_key(path, keys, k, *, integer=False, positive=False, nonneg=False):
    if k not in keys:
        return None
    text, line = keys[k]
    try:
        v = int(text) if integer else float(text)
    except ValueError:
        raise ExternalFormatError(path, "not an integer" if integer else "not a number", line=line, key=k,
                                  value=text) from None
    if not math.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        bound = " > 0" if positive else " ≥ 0" if nonneg else ""
        raise ExternalFormatError(path, "must be a finite number" + bound,
                                  line=line, key=k, value=text)
    return v


def _json_list(path, keys, k) -> list[str]:
    if k not in keys:
        return []
    text, line = keys[k]
    v = X.json_value(path, text, line, k)
    if not isinstance(v, list) or not all(isinstance(x, str) and "=" in x for x in v):
        raise ExternalFormatError(path, 'a JSON list of "block.key=value" strings, e.g. '
                                  '["geometry.inclination_deg=35"]',
                                  line=line, key=k, value=text)
    return v


def _load_the_case(path, keys, case_spec, overrides):
    spec = case_spec if case_spec else keys.get("case", ("", 0))[0]
    line = None if case_spec else keys.get("case", ("", None))[1]
    ovs = [*_json_list(path, keys, "overrides"), *overrides]
    # the file's case line may name the library or a case file beside it, nothing else (--case: any)
    load_spec = spec if case_spec else X.case_line_spec(path, spec, line)
    try:
        case = load_case(load_spec, ovs)
    except CaseError as e:
        raise ExternalFormatError(path, f"the case does not load: {e}", line=line,
                                  key="case" if not case_spec else "--case", value=spec) from None
    if not case.geometry.is_chute:
        raise ExternalFormatError(path, "imports are for chute cases (geometry.kind = 'chute'); a bodies case's "
                                  "torques and powers have no import format yet", line=line, key="case", value=spec)
    return spec, ovs, case


def read_external(csv_path, case_spec: str | None = None, overrides=(), snapshots=None) -> ExternalData:
    """Read and check a force file (and a snapshot file) of the import format.

    ``case_spec`` (the command line's ``--case``) replaces the file's ``case``; ``overrides``
    (``--set``) go after the file's ``overrides``. Raises :class:`ExternalFormatError` naming the
    file, line, column, key and value."""
    path = Path(csv_path)
    text, sha = _read_text(path)
    keys, (hline, hcells), data = _split(path, text)
    if "format" in keys and keys["format"][0] != FORMAT_VERSION:
        raise ExternalFormatError(path, f"unsupported format version; this reader knows {FORMAT_VERSION}",
                                  line=keys["format"][1], key="format", value=keys["format"][0])
    for k in REQUIRED_KEYS:
        if k == "case" and case_spec:
            continue
        if k not in keys or not keys[k][0]:
            raise ExternalFormatError(path, f"missing required provenance line '# {k}: …' ({KEYS[k][1]}); "
                                      f"required: {', '.join(REQUIRED_KEYS)}", line=keys.get(k, (0, None))[1], key=k)
    spec, ovs, case = _load_the_case(path, keys, case_spec, overrides)
    cols = [_parse_column(path, hline, i + 1, c) for i, c in enumerate(hcells)]
    seen: dict[tuple, Column] = {}
    for c in cols:
        ident = (c.kind, c.wall, c.component, c.target)
        if ident in seen:
            raise ExternalFormatError(path, f"the same quantity as column {seen[ident].index} "
                                      f"({seen[ident].text!r})", line=hline, column=c.index, key=c.text)
        seen[ident] = c
    time_cols = [c for c in cols if c.kind == "time"]
    if not time_cols:
        raise ExternalFormatError(path, "missing required column 'time [s]'", line=hline, key="time [s]")
    by_wall: dict[str, dict[str, Column]] = {}
    for c in cols:
        if c.kind == "force":
            by_wall.setdefault(c.wall, {})[c.component] = c
    for w, comps in by_wall.items():
        if set(comps) & set(VECTOR) and set(comps) & set(PROJECTED):
            raise ExternalFormatError(path, f"the {w} wall is given both as vector components ({', '.join(VECTOR)}) "
                                      f"and as {', '.join(PROJECTED)}: give one form per wall", line=hline,
                                      key=", ".join(c.text for c in comps.values()))
    n_ret, _ = (np.asarray(v) for v in WALL_FRAME["retaining"])
    ret = by_wall.get("retaining", {})
    k_ret = int(np.flatnonzero(n_ret)[0])
    if "normal" not in ret and VECTOR[k_ret] not in ret:
        raise ExternalFormatError(path, f"missing required column: the retaining wall's normal force "
                                  f"('retaining normal [UNIT]' or 'retaining {VECTOR[k_ret]} [UNIT]', "
                                  f"UNIT one of {', '.join(FORCE_UNITS)})", line=hline, key="retaining normal")
    X.check_row_count(path, len(data), hline, lower=not data)
    values = _numbers(path, hcells, data)
    tc = time_cols[0]
    t = values[:, tc.index - 1] * tc.factor if tc.factor != 1.0 else values[:, tc.index - 1].copy()
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        r = int(bad[0]) + 1
        raise ExternalFormatError(path, f"time must increase strictly (the row before, line {data[r - 1][0]}, has "
                                  f"{data[r - 1][1][tc.index - 1].strip()})", line=data[r][0], column=tc.index,
                                  key=tc.text, value=data[r][1][tc.index - 1].strip())
    X.check_values(path, t, data, tc.index, tc.text, f"× {tc.factor:g}")
    X.check_times(path, t, data, tc.index, tc.text)
    X.check_row_count(path, len(data), hline)
    width = _number_key(path, keys, "channel_width_m", positive=True)
    X.check_width(path, keys, width)
    width_from = "the file's channel_width_m"
    if width is None:
        width = float(case.geometry.chute_width_m)
        width_from = "the case's geometry.chute_width_m (the file gives no channel_width_m)"
    T = len(t)
    forces, not_given = {}, []
    for w in WALLS:
        F = np.full((T, 3), np.nan)
        comps = by_wall.get(w, {})
        n, tan = (np.asarray(v, float) for v in WALL_FRAME[w])
        for comp, c in comps.items():
            v = values[:, c.index - 1]
            with np.errstate(over="ignore", invalid="ignore"):   # an overflow is refused just below, naming the cell
                v = v * c.factor if c.factor != 1.0 else v.copy()
                if c.per_width:
                    v = v * width
            X.check_values(path, v, data, c.index, c.text, f"[{c.unit}] × {c.factor:g}"
                           + (f" × channel width {width:g} m" if c.per_width else "") + " → N")
            if comp in VECTOR:
                F[:, VECTOR.index(comp)] = v
            else:  # F = Fn n + Ft t: the registry's n and t are axis-aligned unit vectors
                d = n if comp == "normal" else tan
                k = np.flatnonzero(d)
                if len(k) != 1 or abs(d[k[0]]) != 1.0:
                    raise ExternalFormatError(path, f"the {w} wall's {comp} direction {tuple(d)} is not "
                                              "axis-aligned: give Fx, Fy, Fz", line=hline, column=c.index, key=c.text)
                F[:, k[0]] = v * d[k[0]]
        forces[w] = F
        missing = [VECTOR[i][1] for i in range(3) if np.isnan(F[:, i]).all()]
        if len(missing) == 3:
            not_given.append(f"force_{w}_N")
        elif missing:
            not_given.append(f"force_{w}_N[{','.join(missing)}]")
    scalars = {}
    for c in cols:
        if c.kind == "scalar":
            v = values[:, c.index - 1]
            scalars[c.target] = v * c.factor if c.factor != 1.0 else v.copy()
            X.check_values(path, scalars[c.target], data, c.index, c.text, f"[{c.unit}] × {c.factor:g}")
    not_given += [k for k in NAN_IF_ABSENT if k not in scalars]
    dt = _number_key(path, keys, "dt_s", positive=True)
    steps = _number_key(path, keys, "steps", integer=True, nonneg=True)
    wall_s = _number_key(path, keys, "wall_seconds", nonneg=True)
    X.check_bounded_key(path, keys, "dt_s", dt, float(t[-1] - t[0]), " s (the span of the force history)")
    X.check_bounded_key(path, keys, "steps", steps, X.MAX_STEPS)
    X.check_bounded_key(path, keys, "wall_seconds", wall_s, X.MAX_WALL_SECONDS, " s")
    warnings = []
    given_hash = keys.get("case_hash", (None, None))[0]
    if given_hash and given_hash != import_hash(case):
        warnings.append(f"{path}: the file was made for case hash {given_hash}; {case.label} now has "
                        f"{import_hash(case)} (the case was edited since): the import is filed under the current "
                        "case")
    params_text, params_line = keys.get("parameters", ("", 0))
    params = X.json_value(path, params_text, params_line, "parameters", text_ok=True) if params_text else None
    snaps, spath, ssha = [], None, ""
    if snapshots is not None:
        spath = Path(snapshots)
        snaps, ssha = read_snapshots(spath)
        X.check_snapshot_times(spath, snaps, t, path)
        if any(np.isnan(s["volume_m3"]).all() for _, s in snaps):
            not_given.append("snapshots.volume_m3")
    else:
        not_given.append("snapshots (runout, deposit centroid, impact depth and speed, dead zone, force balance "
                         "come out NaN)")
    given = {k: v for k, (v, _) in keys.items()}
    prov = {
        "import_format": FORMAT_VERSION, "code": given["code"], "version": given["version"], "who": given["who"],
        "parameters": params, "notes": given.get("notes", ""), "date": given.get("date", ""),
        "source": given.get("source", ""), "file": path.name, "file_sha256": sha,
        "snapshots_file": spath.name if spath else "", "snapshots_sha256": ssha,
        "case_spec": spec, "case_from": "--case" if case_spec else "the file's case key", "overrides": ovs,
        "case_hash_given": given_hash or "", "import_case_hash": import_hash(case), "columns": [c.text for c in cols],
        "channel_width_m": width, "channel_width_from": width_from,
        "dt_s": "the file's dt_s" if dt is not None else "not given (NaN)",
        "sampling_interval_s": float(np.median(np.diff(t))),
        "not_given": not_given, "warnings": warnings,
        "imported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    prov["_dt"], prov["_steps"], prov["_wall_seconds"] = dt, steps, wall_s
    return ExternalData(path=path, sha256=sha, keys=given, case=case, channel_width_m=width, time_s=t,
                        forces_N=forces, scalars=scalars, columns=tuple(c.text for c in cols), snapshots=snaps,
                        snapshots_path=spath, snapshots_sha256=ssha, not_given=not_given, provenance=prov,
                        warnings=warnings)
