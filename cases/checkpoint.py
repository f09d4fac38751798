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

Nothing here ever unpickles: a manifest that is not a JSON object of the expected
format, names a file outside its folder, or carries another key is ignored (the
run restarts from t = 0), and a symlinked manifest is refused.
On resume the copy replaces the ``.tmp`` file and the writer is reopened on it, so
rows and snapshots written after the checkpoint are dropped and rewritten by the
resumed run, which therefore writes the same datasets as an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from .results import ResultWriter, final_path, incomplete_path, tmp_path

CHECKPOINT_FORMAT = 2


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
        """The last usable manifest (a dict), or None."""
        if self._meta is not None:
            return self._meta
        try:
            if self.path.is_symlink():
                return None
            m = json.loads(self.path.read_text())
        except (OSError, ValueError, UnicodeDecodeError):
            return None
        if not isinstance(m, dict) or m.get("format") != CHECKPOINT_FORMAT:
            return None
        gen = m.get("generation")
        if not isinstance(gen, int) or gen < 0:
            return None
        if self.key and m.get("key") != self.key:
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
        save_state(str(sf))
        if not sf.is_file():
            raise FileNotFoundError(f"the model's save_state wrote nothing at {sf}")
        h5 = self._h5(gen)
        part = h5.with_name(h5.name + ".part")
        shutil.copyfile(writer.tmp, part)
        os.replace(part, h5)
        meta = {"format": CHECKPOINT_FORMAT, "key": self.key, "generation": gen, "sim_t": float(sim_t),
                "wall_s": writer.wall_seconds, "saved_at": time.time(), "driver": driver_state,
                "state_file": sf.name, "result_copy": h5.name}
        ppart = self.path.with_name(self.path.name + ".part")
        with open(ppart, "w") as f:
            json.dump(meta, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(ppart, self.path)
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
    def resume(self, out_path) -> tuple[Path, dict, ResultWriter] | None:
        """(model state file, driver state, writer reopened on the checkpointed result copy),
        or None when there is no usable checkpoint."""
        m = self.meta()
        if m is None:
            return None
        out = final_path(out_path)
        tmp = tmp_path(out)
        incomplete_path(out).unlink(missing_ok=True)
        shutil.copyfile(self._h5(m["generation"]), tmp)
        self._last = time.monotonic()
        writer = ResultWriter.reopen(out, tmp, m.get("wall_s", 0.0))
        return self._state_file(m["generation"]), dict(m.get("driver") or {}), writer
