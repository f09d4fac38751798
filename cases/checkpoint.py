"""Restartable checkpoints of one run, in data formats only (JSON + NumPy ``.npz``).

A checkpoint beside the result ``<solver>-<key>.h5`` is three files:

``PATH`` (``….ckpt``)
    the manifest, JSON: format, target key, generation, simulated time (s), wall
    seconds so far, the driver's own state (output schedule) and the names of the
    two files below. It is written last (temporary name, fsync, rename), so a kill
    at any moment leaves the previous consistent generation.
``PATH.<gen>.state.npz``
    the model's full state, written by the model's ``save_state(path)`` and read
    back with ``numpy.load(..., allow_pickle=False)``.
``PATH.<gen>.h5``
    a copy of the result's ``.tmp`` file at the same instant (flushed).

Nothing here ever unpickles, and nothing of a checkpoint is used before it is checked
(issue 24): a manifest that is not a JSON object of the expected format and types (generation,
simulated time, wall seconds, the driver's state as a JSON object, the two file names it must
name), carries another key, or names a symlink or a missing file is ignored (:meth:`Checkpoints.meta`;
the run restarts from t = 0). Before a resume, :meth:`Checkpoints.check` reads the state with
:func:`cases.integrity.read_npz` (no object arrays, sizes bounded) and checks the result copy
(structure as :func:`cases.integrity.hdf5_refusal`, every dataset checksummed and read back, the
run's solver and case hash, its row and snapshot counts); the driver then checks the output
schedule against the simulated time and the copy, and the model its own state
(``load_state`` raises :class:`CheckpointError` before changing anything). A checkpoint that
fails a check is removed with a log line and the run starts from t = 0.
On resume the copy replaces the ``.tmp`` file and the writer is reopened on it, so
rows and snapshots written after the checkpoint are dropped and rewritten by the
resumed run, which therefore writes the same datasets as an uninterrupted one.
A save that fails (a full disk) removes what it had written of the new generation; the previous
generation stays usable.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import h5py

from . import integrity
from .results import G_SNAPSHOTS, G_TIMESERIES, ResultWriter, final_path, incomplete_path, tmp_path

CHECKPOINT_FORMAT = 2
MAX_MANIFEST_BYTES = 1 << 20


class CheckpointError(ValueError):
    """A checkpoint (manifest, model state or result copy) that must not be resumed; the message
    says what is wrong. The driver discards the checkpoint and starts the run from t = 0."""


@dataclass(frozen=True)
class ResumePlan:
    """What :meth:`Checkpoints.check` found usable: the manifest's generation and simulated time (s),
    the driver's state, the model's state file, and the result copy's row and snapshot counts."""

    generation: int
    sim_t: float
    wall_s: float
    driver: dict
    state_file: Path
    rows: int
    snapshots: int
    last_row_time: float


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Checkpoints:
    """Checkpoints of one target: ``Checkpoints(path, interval_s, key)``.

    ``interval_s``: wall seconds between saves (None: never due); ``key``: the
    target key the checkpoint must carry to be resumed ("" accepts any)."""

    def __init__(self, path, interval_s: float | None = None, key: str = ""):
        self.path = Path(path)
        self.interval_s = float(interval_s) if interval_s else None
        self.key = key
        self._last = time.monotonic()
        self._meta = None

    # ------------------------------------------------------------ on disk
    def _h5(self, gen: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{gen}.h5")

    def _state_file(self, gen: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{gen}.state.npz")

    def meta(self) -> dict | None:
        """The last usable manifest (a dict), or None: a regular file (not a symlink) of at most
        :data:`MAX_MANIFEST_BYTES` holding a JSON object of the current format and this key, a
        generation (integer ≥ 0), ``sim_t`` and ``wall_s`` (finite numbers ≥ 0), ``driver`` (an
        object) and exactly the state and result-copy names of that generation, both regular files."""
        if self._meta is not None:
            return self._meta
        try:
            if self.path.is_symlink() or not self.path.is_file() or self.path.stat().st_size > MAX_MANIFEST_BYTES:
                return None
            m = json.loads(self.path.read_text())
        except (OSError, ValueError, UnicodeDecodeError, RecursionError):
            return None
        if not isinstance(m, dict) or m.get("format") != CHECKPOINT_FORMAT:
            return None
        gen = m.get("generation")
        if not isinstance(gen, int) or isinstance(gen, bool) or not 0 <= gen < 2 ** 53:
            return None
        if self.key and m.get("key") != self.key:
            return None
        if not all(_number(m.get(k)) and m[k] >= 0 for k in ("sim_t", "wall_s")):
            return None
        if not isinstance(m.get("driver"), dict):
            return None
        if m.get("state_file") != self._state_file(gen).name or m.get("result_copy") != self._h5(gen).name:
            return None
        for f in (self._h5(gen), self._state_file(gen)):
            if not f.is_file() or f.is_symlink():
                return None
        self._meta = m
        return m

    def exists(self) -> bool:
        return self.meta() is not None

    def files(self) -> list[Path]:
        """Every file of this checkpoint (manifest, generations, partial writes)."""
        folder = self.path.parent
        if not folder.is_dir():
            return []
        prefix = self.path.name + "."
        return sorted(p for p in folder.iterdir()
                      if p.name == self.path.name or (p.name.startswith(prefix) and
                                                      (p.name.endswith((".h5", ".npz", ".part")))))

    def remove(self):
        for p in self.files():
            p.unlink(missing_ok=True)
        self._meta = None

    def discard(self, why: str, log=None):
        """Remove this checkpoint (every file of it) because ``why``; one log line says so."""
        if log is not None:
            log(f"checkpoint {self.path.name} discarded ({why}): starting from t = 0")
        self.remove()

    def rollback_file(self) -> Path:
        """Where the driver keeps the model's fresh state while it tries a resume (the next
        generation's state name: removed with the checkpoint's other files)."""
        m = self.meta()
        return self._state_file((m["generation"] + 1) if m else 0)

    # ------------------------------------------------------------ saving
    def due(self) -> bool:
        return self.interval_s is not None and time.monotonic() - self._last >= self.interval_s

    def save(self, writer: ResultWriter, save_state, driver_state: dict, sim_t: float):
        """Write a checkpoint now. ``save_state(path)`` writes the model's ``.npz`` at ``path``;
        ``driver_state`` is a JSON-serialisable dict (the output schedule)."""
        writer.flush()
        old = self.meta()
        gen = (old["generation"] + 1) if old else 0
        sf = self._state_file(gen)
        h5 = self._h5(gen)
        part = h5.with_name(h5.name + ".part")
        ppart = self.path.with_name(self.path.name + ".part")
        new = (sf, part, h5, ppart)
        for p in new:   # whatever lies there (a symlink too) is replaced, never written through
            if os.path.lexists(p):
                p.unlink()
        try:
            save_state(str(sf))
            if not sf.is_file() or sf.is_symlink():
                raise FileNotFoundError(f"the model's save_state wrote nothing at {sf}")
            shutil.copyfile(writer.tmp, part)
            os.replace(part, h5)
            meta = {"format": CHECKPOINT_FORMAT, "key": self.key, "generation": gen, "sim_t": float(sim_t),
                    "wall_s": writer.wall_seconds, "saved_at": time.time(), "driver": driver_state,
                    "state_file": sf.name, "result_copy": h5.name}
            fd = os.open(ppart, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
            with os.fdopen(fd, "w") as f:
                json.dump(meta, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(ppart, self.path)
        except BaseException:
            # a full disk, a kill signal: nothing of the new generation stays (the previous one does)
            for p in new:
                try:
                    if os.path.lexists(p):
                        p.unlink()
                except OSError:
                    pass
            raise
        self._meta = meta
        keep = (self._h5(gen).name, sf.name, self.path.name)
        for p in self.files():
            if p.name not in keep:
                p.unlink(missing_ok=True)
        self._last = time.monotonic()

    def maybe_save(self, writer: ResultWriter, save_state, driver_state_fn, sim_t: float) -> bool:
        """Save if ``interval_s`` of wall time has passed since the last save."""
        if not self.due():
            return False
        self.save(writer, save_state, driver_state_fn(), sim_t)
        return True

    # ------------------------------------------------------------ resuming
    def check(self, case, solver: str) -> ResumePlan:
        """The usable checkpoint for a run of ``solver`` on ``case``, or :class:`CheckpointError`
        saying why not: the manifest (:meth:`meta`), the model's state file (a ``.npz`` that
        :func:`cases.integrity.read_npz` accepts: no object arrays, no declared size beyond the file),
        the result copy (no refused structure, every dataset checksummed and read back, of this
        ``solver`` and ``case``, equal row counts in every column, each snapshot timed) and the
        simulated time (at most the case's end time). The output schedule is the driver's to check
        (:meth:`cases.driver.OutputSchedule.check`)."""
        m = self.meta()
        if m is None:
            raise CheckpointError("no usable manifest")
        gen, sim_t = m["generation"], float(m["sim_t"])
        end = float(case.run.end_time_s)
        if sim_t > end * (1 + 1e-9):
            raise CheckpointError(f"sim_t = {sim_t!r} s lies beyond the end time {end!r} s")
        sf = self._state_file(gen)
        try:
            integrity.read_npz(sf)
        except integrity.IntegrityError as e:
            raise CheckpointError(f"{sf.name}: {e}") from None
        rows, snaps, last = self._check_copy(self._h5(gen), case, solver)
        return ResumePlan(generation=gen, sim_t=sim_t, wall_s=float(m["wall_s"]), driver=m["driver"],
                          state_file=sf, rows=rows, snapshots=snaps, last_row_time=last)

    @staticmethod
    def _check_copy(h5: Path, case, solver: str) -> tuple[int, int, float]:
        """(rows, snapshots, last row time) of the result copy ``h5``; CheckpointError if it is unusable."""
        try:
            with h5py.File(h5, "r") as f:
                bad = integrity.hdf5_refusal(f)
                if bad:
                    raise CheckpointError(f"{h5.name}: refused ({bad})")
                unchecked = integrity.unchecked_datasets(f)
                if unchecked:
                    raise CheckpointError(f"{h5.name}: dataset /{unchecked[0]} has no checksum")
                for name in integrity.dataset_names(f):
                    f[name][()]   # OSError on a checksum mismatch
                a = f.attrs
                got = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in a.items()
                       if k in ("solver", "case_hash")}
                if got != {"solver": solver, "case_hash": case.content_hash}:
                    raise CheckpointError(f"{h5.name}: a result of another run ({got.get('solver')!r}, case "
                                          f"{got.get('case_hash')!r})")
                ts = f[G_TIMESERIES]
                lengths = {ts[k].shape[0] if ts[k].ndim else -1 for k in ts}
                if len(lengths) > 1 or (lengths and "time_s" not in ts):
                    raise CheckpointError(f"{h5.name}: time-series columns of different lengths")
                rows = lengths.pop() if lengths else 0
                last = float(ts["time_s"][-1]) if rows else -math.inf
                if rows and not math.isfinite(last):
                    raise CheckpointError(f"{h5.name}: a non-finite row time")
                snaps = f[G_SNAPSHOTS]
                for k in snaps:
                    if not math.isfinite(float(snaps[k].attrs.get("time_s", math.nan))):
                        raise CheckpointError(f"{h5.name}: snapshot {k} has no finite time_s")
                return rows, len(snaps), last
        except CheckpointError:
            raise
        except Exception as e:  # noqa: BLE001 — whatever HDF5 raises on a damaged copy
            raise CheckpointError(f"{h5.name}: damaged ({type(e).__name__}: {e})") from None

    def reopen(self, out_path, plan: ResumePlan) -> ResultWriter:
        """The writer reopened on a copy of the checked result copy, under ``out_path``'s ``.tmp``
        name (a file or symlink there is replaced, never written through)."""
        out = final_path(out_path)
        tmp = tmp_path(out)
        incomplete_path(out).unlink(missing_ok=True)
        if os.path.lexists(tmp):
            tmp.unlink()
        shutil.copyfile(self._h5(plan.generation), tmp)
        self._last = time.monotonic()
        return ResultWriter.reopen(out, tmp, plan.wall_s)
