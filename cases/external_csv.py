"""The text level of an import's CSV files (:mod:`cases.external`), shared by the force file
(:mod:`cases.external_read`) and the snapshot CSV (:mod:`cases.external_snapshots`): the file's
bytes as UTF-8 text and their SHA-256, the split into provenance lines, header and data rows,
and the data cells as numbers, each refused with :class:`cases.external_format.ExternalFormatError`
naming the line and the column.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from . import external_checks as X     # the bounds and file rules of an import (issue 24)
from .external_format import _PROV, KEYS, MAX_FILE_BYTES, ExternalFormatError, _hint


def _read_text(path: Path) -> tuple[str, str]:
    raw = X.read_regular(path, MAX_FILE_BYTES)   # a directory, device or FIFO is refused by what it is
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ExternalFormatError(path, f"not UTF-8 text (byte {e.start})") from None
    return text, hashlib.sha256(raw).hexdigest()


def _split(path: Path, text: str, with_keys: bool = True):
    """(provenance {key: (value, line)}, header (line, cells), data [(line, cells)])."""
    keys: dict[str, tuple[str, int]] = {}
    header = None
    data: list[tuple[int, list[str]]] = []
    max_rows = X.MAX_TIMESERIES_ROWS if with_keys else X.MAX_SNAPSHOT_CSV_ROWS
    for i, line in X.lines(text):   # one at a time: a file of blank lines costs no list of them
        X.check_line_length(path, i, line)
        if not line.strip():
            continue
        if header is None:
            if line.lstrip().startswith("#"):
                m = _PROV.match(line.strip())
                if m and with_keys:
                    k, v = m.group(1), m.group(2).strip()
                    if k not in KEYS:
                        raise ExternalFormatError(path, "unknown provenance key; known: " + ", ".join(KEYS)
                                                  + _hint(k, KEYS), line=i, key=k, value=v)
                    if k in keys:
                        raise ExternalFormatError(path, f"given twice (first on line {keys[k][1]})", line=i, key=k,
                                                  value=v)
                    keys[k] = (v, i)
                continue
            header = (i, X.cells(path, i, line))
            continue
        if line.lstrip().startswith("#"):
            raise ExternalFormatError(path, "a '#' line after the header: provenance and comments go above it",
                                      line=i, value=line.strip())
        data.append((i, X.cells(path, i, line)))
        if len(data) > max_rows:
            raise ExternalFormatError(path, f"more than {max_rows:,} data rows", line=i)
    if header is None:
        raise ExternalFormatError(path, "no header row (e.g. 'time [s],retaining normal [kN/m]') and no data")
    return keys, header, data


def _unit_error(path, line, col, text, unit, accepted):
    raise ExternalFormatError(path, f"unknown unit [{unit}]; accepted here: "
                              + ", ".join(f"[{u}]" for u in accepted), line=line, column=col, key=text, value=unit)


def _numbers(path: Path, header_cells, data, integer_cols=()) -> np.ndarray:
    """The data cells as a (T, C) float array; every cell a finite number (``integer_cols``:
    indices whose cells must be integers)."""
    ncol = len(header_cells)
    out = np.empty((len(data), ncol))
    for r, (line, cells) in enumerate(data):
        if len(cells) != ncol:
            raise ExternalFormatError(path, f"{len(cells)} cells, the header has {ncol}", line=line)
        for c, cell in enumerate(cells):
            s = cell.strip()
            X.check_cell(path, line, c + 1, header_cells[c].strip(), s)
            try:
                v = float(s)
            except ValueError:
                raise ExternalFormatError(path, "not a number" if s else "empty cell (leave the column out "
                                          "instead)", line=line, column=c + 1, key=header_cells[c].strip(),
                                          value=cell) from None
            if not math.isfinite(v):
                raise ExternalFormatError(path, "NaN and inf are not allowed: leave out a column the code does "
                                          "not give", line=line, column=c + 1, key=header_cells[c].strip(),
                                          value=cell)
            if c in integer_cols and not v.is_integer():
                raise ExternalFormatError(path, "not an integer", line=line, column=c + 1,
                                          key=header_cells[c].strip(), value=cell)
            out[r, c] = v
    return out
