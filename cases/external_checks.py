"""The checks of an import (:mod:`cases.external`) that keep a hostile or broken file from being
read, trusted or stored (issue 24 items 6, 10, 11, 14): which case a file may name, which files
are read at all, and the bounds on every line, cell, value and time.

The rules (DECISIONS.md "Imported results"):

- **The file's ``# case:`` line** names a library case (``NAME[:variant]``, looked up in
  ``cases/library`` only, never in the working folder) or a ``.toml`` path. A relative path is
  taken from the import file's folder (an import and its case file travel together). The path,
  with ``..`` and symbolic links resolved, must lie inside the import file's folder or the project
  (where the library lives), and be a regular file; anything else is refused before it is opened,
  naming the line and the value (the command line's ``--case`` is the user's own and may name any
  case file).
- **Inputs are regular files**: a directory, a device (``/dev/zero``), a FIFO or a socket is
  refused by what it is, before it is read (a FIFO is opened non-blocking, so nothing waits on it),
  and no file larger than ``MAX_FILE_BYTES`` is read.
- **Bounds**: a line has at most :data:`MAX_LINE_CHARS` characters, a data cell at most
  :data:`MAX_CELL_CHARS`; at least :data:`MIN_ROWS` and at most
  :data:`cases.schema.MAX_TIMESERIES_ROWS` rows (a snapshot CSV: at most
  :data:`MAX_SNAPSHOT_CSV_ROWS`); every value, in SI units *after* unit conversion, is finite with
  \\|v\\| ≤ :data:`MAX_MAGNITUDE` (N, J, m, kg, s, Pa, m/s …; e.g. 1e300 kN/m × 10³ × W is refused
  naming the cell); times are ≥ 0 s (since release) and increase strictly, with a uniform
  resampling of at most :data:`MAX_UNIFORM_SAMPLES` samples; ``channel_width_m`` in
  [:data:`MIN_CHANNEL_WIDTH_M`, :data:`MAX_CHANNEL_WIDTH_M`] m; ``dt_s`` at most the record's span,
  ``steps`` ≤ :data:`MAX_STEPS`, ``wall_seconds`` ≤ :data:`MAX_WALL_SECONDS` s; the ``parameters``
  and ``overrides`` JSON nested at most :data:`MAX_JSON_DEPTH` deep; snapshot times lie inside the
  force history's time span, masses are > 0 and volumes and radii > 0 where given, ids within ±2⁵³;
  an NPZ holds at most 10 000 snapshots of plain numeric arrays (no object or structured dtype)
  whose .npy headers match their members' sizes, at most :data:`MAX_NPZ_EXPANDED_BYTES` once
  expanded.
"""

from __future__ import annotations

import csv
import difflib
import errno
import io
import json
import math
import os
import stat
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .loader import LIBRARY
from .schema import MAX_SNAPSHOTS, MAX_TIMESERIES_ROWS

PROJECT = LIBRARY.parents[1]              # the repository: the library's case files live under it
MAX_LINE_CHARS = 100_000                  # a line of the force or snapshot file (the provenance JSON included)
MAX_CELL_CHARS = 64                       # a data cell: a float64's repr has at most 24 characters
MIN_ROWS = 3                              # compare.signals.MIN_SAMPLES: the fewest rows a history is measured on
MAX_MAGNITUDE = 1e15                      # |value| in SI after conversion: beyond any granular flow, and squares stay finite
MAX_UNIFORM_SAMPLES = 4 * MAX_TIMESERIES_ROWS   # compare resamples the history on its median interval
MAX_SNAPSHOT_CSV_ROWS = 5_000_000         # points × snapshots of a snapshot CSV (more: use the NPZ form)
MAX_CHANNEL_WIDTH_M = 1000.0              # m: wider than any laboratory or field chute
MIN_CHANNEL_WIDTH_M = 1e-6                # m: narrower than any grain (reports divide by it)
MAX_JSON_DEPTH = 32                       # nesting of the `parameters` and `overrides` JSON
MAX_NPZ_EXPANDED_BYTES = 2 * 2 ** 30      # an NPZ's arrays once decompressed (a small zip can expand enormously)
MAX_STEPS = 10 ** 15                      # the file's `steps` key (an int64 attribute)
MAX_WALL_SECONDS = 1e10                   # s: the file's `wall_seconds` key (≈ 300 years)


def _error(path, rule, **kw):
    from .external import ExternalFormatError   # the error class lives with the format (no import cycle)
    return ExternalFormatError(path, rule, **kw)


# ------------------------------------------------------------------ which case a file may name (item 6)
def case_line_spec(path, spec: str, line: int | None) -> str:
    """The spec to load for the import file ``path``'s ``# case:`` value ``spec`` (on ``line``):
    a library case as its library file (``LIBRARY/NAME.toml[:variant]``), or a ``.toml`` path that
    resolves inside the import file's folder or the project, as an absolute path. Anything else
    raises ExternalFormatError naming the line and the value, before the path is opened."""
    from .loader import library_names
    if not isinstance(spec, str) or not spec.strip() or "\x00" in spec:
        raise _error(path, "the case is a library name (e.g. chute_40:small) or a .toml path", line=line, key="case",
                     value=spec)
    name, variant = spec, None
    head, sep, tail = spec.rpartition(":")
    if sep and head and tail and all(c.isalnum() or c in "_-" for c in tail):
        name, variant = head, tail
    suffix = f":{variant}" if variant else ""
    if "/" not in name and os.sep not in name and not name.endswith(".toml"):
        lib = LIBRARY / f"{name}.toml"
        if name not in library_names() or not lib.is_file():
            hint = difflib.get_close_matches(name, library_names(), n=1)
            raise _error(path, "the case does not load: not a library case (a name without '/' or '.toml' is looked up in the library only)"
                         + (f"; did you mean '{hint[0]}'?" if hint else f"; library cases: {', '.join(library_names())}"),
                         line=line, key="case", value=spec)
        return f"{lib}{suffix}"
    if not name.endswith(".toml"):
        raise _error(path, "an import file's case is a library name (e.g. chute_40:small) or a path to a .toml case file beside it", line=line, key="case", value=spec)
    base = Path(path).resolve().parent
    p = Path(name) if os.path.isabs(name) else base / name
    real = Path(os.path.realpath(p))
    inside = [d for d in (Path(os.path.realpath(base)), Path(os.path.realpath(PROJECT))) if real.is_relative_to(d)]
    if not inside:
        raise _error(path, f"the case file resolves to {real}, outside the import file's folder {base} and the "
                           f"project {PROJECT}: an import file may only name a library case or a case file beside "
                           "it (give any other case with --case)", line=line, key="case", value=spec)
    try:
        st = os.stat(real)
    except OSError as e:
        raise _error(path, f"no such case file ({real}: {e.strerror or e}); a relative path is taken from the "
                           "import file's folder", line=line, key="case", value=spec) from None
    if not stat.S_ISREG(st.st_mode):
        raise _error(path, f"{real} is {what_is(st)}, not a case file", line=line, key="case", value=spec)
    return f"{real}{suffix}"


# ------------------------------------------------------------------ which files are read (items 10, 14)
def what_is(st) -> str:
    """'a directory', 'a FIFO (named pipe)', 'a character device' … of an os.stat result."""
    m = st.st_mode
    for test, word in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISREG, "a regular file")):
        if test(m):
            return word
    return "not a regular file"


def read_regular(path, limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path`` (at most ``limit``), or ExternalFormatError saying
    what it is instead: missing, a directory, a device, a FIFO (never waited on: opened
    non-blocking and checked with fstat before a byte is read), or too large."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise _error(path, f"no such {what}") from None
    except OSError as e:
        raise _error(path, f"cannot read the {what} ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise _error(path, f"is {what_is(st)}, not a regular {what}: refused")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise _error(path, f"cannot open the {what} ({e.strerror or e})") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())        # what was opened, not what the name pointed at before
        if not stat.S_ISREG(st.st_mode):
            raise _error(path, f"is {what_is(st)}, not a regular {what}: refused")
        if st.st_size > limit:
            raise _error(path, f"{st.st_size} bytes: larger than the {limit} bytes an import reads")
        try:
            raw = f.read(limit + 1)
        except OSError as e:
            reason = "it is not a readable file" if e.errno in (errno.EISDIR, errno.EAGAIN) else e.strerror
            raise _error(path, f"cannot read the {what} ({reason})") from None
    if len(raw) > limit:
        raise _error(path, f"larger than the {limit} bytes an import reads")
    return raw


# ------------------------------------------------------------------ lines and cells (item 10)
def lines(text: str):
    """(line number, line) of ``text`` one at a time (universal newlines, like str.splitlines for
    \\n, \\r\\n and \\r), without building the list of every line."""
    for i, line in enumerate(io.StringIO(text, newline=None), start=1):
        yield i, line.rstrip("\n")


def check_line_length(path, i: int, line: str):
    if len(line) > MAX_LINE_CHARS:
        raise _error(path, f"a line of {len(line):,} characters; at most {MAX_LINE_CHARS:,} are allowed", line=i,
                     value=line[:40])


def cells(path, i: int, line: str) -> list[str]:
    """The CSV cells of line ``i``, within the bounds (a long line or a broken quote: an error naming it)."""
    check_line_length(path, i, line)
    try:
        return next(csv.reader([line]))
    except (csv.Error, StopIteration) as e:
        raise _error(path, f"not a CSV line ({e})", line=i, value=line[:40]) from None


def check_cell(path, line: int, column: int, key: str, cell: str):
    if len(cell) > MAX_CELL_CHARS:
        raise _error(path, f"a cell of {len(cell):,} characters; a number has at most {MAX_CELL_CHARS}", line=line,
                     column=column, key=key, value=cell[:40])


def check_row_count(path, n: int, line: int | None, lower: bool = True):
    """At most MAX_TIMESERIES_ROWS rows (checked before the cells are parsed) and, with ``lower``,
    at least MIN_ROWS (checked after them, so that a bad cell is named first)."""
    if n > MAX_TIMESERIES_ROWS:
        raise _error(path, f"{n:,} data rows; at most {MAX_TIMESERIES_ROWS:,} are allowed (the bound on a "
                           "result's time series)", line=line)
    if lower and n < MIN_ROWS:
        raise _error(path, f"{n} data row(s): a force history needs at least {MIN_ROWS} (compare measures no "
                           f"shorter one)", line=line)


# ------------------------------------------------------------------ values (item 11)
def check_values(path, v: np.ndarray, data, index: int, text: str, factor_text: str, positive: bool = False):
    """Every converted value of column ``index`` (1-based, header ``text``; SI, shape (T,)) finite
    and within ±MAX_MAGNITUDE (and > 0 with ``positive``); else name the first bad cell: its line,
    column, key, the value as written and the converted one (``factor_text``: the conversion)."""
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~np.isfinite(v) | (np.abs(v) > MAX_MAGNITUDE))
        nonpos = np.flatnonzero(~(v > 0)) if positive else np.zeros(0, int)
    for idx, rule in ((bad, f"every value must be finite with |v| ≤ {MAX_MAGNITUDE:g} in SI units"),
                      (nonpos, "must be > 0")):
        if len(idx):
            r = int(idx[0])
            line, row = data[r]
            raise _error(path, f"is {float(v[r])!r} after conversion ({factor_text}): {rule}", line=line, column=index,
                         key=text, value=row[index - 1].strip())


def check_times(path, t: np.ndarray, data, index: int, text: str):
    """Times since release: ≥ 0 and a uniform resampling (span / median interval) within bounds
    (the strict increase is checked by the reader before)."""
    neg = np.flatnonzero(t < 0)
    if len(neg):
        r = int(neg[0])
        raise _error(path, "a negative time: times are counted from the release (t = 0)", line=data[r][0],
                     column=index, key=text, value=data[r][1][index - 1].strip())
    if len(t) >= 2:
        step = float(np.median(np.diff(t)))
        n = (t[-1] - t[0]) / step + 1 if step > 0 else math.inf
        if n > MAX_UNIFORM_SAMPLES:
            raise _error(path, f"the sampling is too uneven: the span {t[-1] - t[0]:.6g} s over the median interval "
                               f"{step:.3g} s gives {n:.3g} samples on a uniform time base; at most "
                               f"{MAX_UNIFORM_SAMPLES:,}", line=data[0][0], column=index, key=text)


def check_width(path, keys, width):
    if width is not None and not MIN_CHANNEL_WIDTH_M <= width <= MAX_CHANNEL_WIDTH_M:
        text, line = keys["channel_width_m"]
        raise _error(path, f"must lie in [{MIN_CHANNEL_WIDTH_M:g}, {MAX_CHANNEL_WIDTH_M:g}] m", line=line,
                     key="channel_width_m", value=text)


def _depth(v, limit: int) -> int:
    """Nesting depth of a JSON value, counted no further than ``limit`` + 1 (iterative)."""
    deepest, todo = 0, [(v, 1)]
    while todo:
        x, d = todo.pop()
        if isinstance(x, (list, dict)):
            deepest = max(deepest, d)
            if d > limit:
                break
            todo += [(y, d + 1) for y in (x.values() if isinstance(x, dict) else x)]
    return deepest


def json_value(path, text: str, line, key: str, text_ok: bool = False):
    """The JSON value of a provenance key, nested at most MAX_JSON_DEPTH deep; text that is not
    JSON is returned as is when ``text_ok`` (``parameters`` may be free text), else None."""
    try:
        v = json.loads(text)
    except RecursionError:
        raise _error(path, f"JSON nested deeper than {MAX_JSON_DEPTH} levels", line=line, key=key,
                     value=text[:40]) from None
    except ValueError:
        return text if text_ok else None
    if _depth(v, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
        raise _error(path, f"JSON nested deeper than {MAX_JSON_DEPTH} levels", line=line, key=key, value=text[:40])
    return v


def check_bounded_key(path, keys, k, v, bound, unit=""):
    if v is not None and v > bound:
        text, line = keys[k]
        raise _error(path, f"must be ≤ {bound:g}{unit}", line=line, key=k, value=text)


# ------------------------------------------------------------------ snapshots (items 10, 11)
def open_npz(path, raw: bytes):
    """The NpzFile of ``raw`` (read once, so what is hashed is what is parsed), checked: a zip of
    .npy members whose decompressed sizes stay within MAX_NPZ_EXPANDED_BYTES."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
        total = sum(i.file_size for i in zf.infolist())
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise _error(path, f"not a readable NPZ file ({e})") from None
    if total > MAX_NPZ_EXPANDED_BYTES:
        raise _error(path, f"its arrays expand to {total:,} bytes; at most {MAX_NPZ_EXPANDED_BYTES:,} are read")
    if len(zf.infolist()) > 1 + 9 * MAX_SNAPSHOTS:
        raise _error(path, f"{len(zf.infolist()):,} arrays; at most {1 + 9 * MAX_SNAPSHOTS:,} "
                           f"(time_s and 9 fields × {MAX_SNAPSHOTS:,} snapshots)")
    try:
        return np.load(io.BytesIO(raw), allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise _error(path, f"not a readable NPZ file ({e})") from None


def npz_array(path, z, key: str) -> np.ndarray:
    """Array ``key`` of the NPZ ``z``; an object array (it would need pickle), a damaged member or
    a non-array is an error naming the key."""
    _check_header(path, z, key)
    try:
        a = z[key]
    except ValueError as e:
        why = ("an object array (dtype object needs pickle, which is never used): store numbers"
               if "allow_pickle" in str(e) or "Object arrays" in str(e) else f"unreadable ({e})")
        raise _error(path, why, key=key) from None
    except (OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        raise _error(path, f"unreadable ({type(e).__name__}: {e})", key=key) from None
    if not isinstance(a, np.ndarray):
        raise _error(path, f"not an array ({type(a).__name__})", key=key)
    return a


def _check_header(path, z, key: str):
    """The member's .npy header, read before its data: a plain numeric dtype (no object or
    structured one) and a declared size that the member really holds (a header may claim 10¹² values
    in a few bytes, and numpy allocates what the header claims before reading)."""
    try:
        info = z.zip.getinfo(f"{key}.npy")
        with z.zip.open(info) as f:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(f)
            header = f.tell()
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        raise _error(path, f"not a readable .npy member ({type(e).__name__}: {e})", key=key) from None
    if dtype.hasobject or dtype.fields is not None:
        raise _error(path, "an object array (dtype object needs pickle, which is never used): store numbers"
                     if dtype.hasobject else f"a structured dtype {dtype}: store plain numbers", key=key)
    declared = math.prod(shape) * dtype.itemsize
    if declared > info.file_size - header:
        raise _error(path, f"its header declares shape {shape} ({declared:,} bytes) but the member holds "
                           f"{info.file_size - header:,}", key=key)


POSITIVE_FIELDS = ("mass_kg", "volume_m3", "radius_m")   # > 0 where given (a NaN volume: not given)


def check_snapshot_values(path, key: str, name: str, arr: np.ndarray):
    """A snapshot field (float, finite already): within ±MAX_MAGNITUDE; masses > 0, volumes and
    radii > 0 (a volume left all NaN is "not given" and not seen here); ids within ±2⁵³."""
    flat = arr.reshape(len(arr), -1) if arr.ndim else arr.reshape(1, 1)
    limit = 2.0 ** 53 if name in ("id", "colour") else MAX_MAGNITUDE
    big = np.flatnonzero((np.abs(flat) > limit).any(axis=1))
    if len(big):
        i = int(big[0])
        raise _error(path, f"point {i} = {arr[i].tolist()!r}: |value| must be ≤ {limit:g}", key=key)
    if name in POSITIVE_FIELDS:
        bad = np.flatnonzero(~(arr > 0))
        if len(bad):
            i = int(bad[0])
            raise _error(path, f"point {i} has {name} = {arr[i].tolist()!r}: must be > 0", key=key)


def check_snapshot_times(path, snaps, t_series: np.ndarray, csv_path=None):
    """Every snapshot time inside the force history's time span [t_0, t_end] (s), up to rounding."""
    if not snaps or not len(t_series):
        return
    t0, t1 = float(t_series[0]), float(t_series[-1])
    tol = 1e-9 * max(t1 - t0, 1e-12)
    for k, (ts, _) in enumerate(snaps):
        if not (t0 - tol <= ts <= t1 + tol):
            raise _error(path, f"snapshot {k} at t = {ts!r} s lies outside the force history's time span "
                               f"[{t0!r}, {t1!r}] s of {csv_path}", key="time_s", value=ts)
