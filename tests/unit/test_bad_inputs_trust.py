"""Nothing is used before it is checked (issue 24 items 2, 3, 5 and the checkpoint leftovers of 16).

One TABLE of bad inputs in three kinds, each with its own small runner:

- **result files** crafted with h5py (no checksums, a tampered value, HDF5 external storage
  pointing at a planted secret, a virtual dataset, an external or soft link, wrong dtypes and
  shapes, NaN times, a truncated file, …): ``granbench export FILE --csv OUT`` (in process) exits
  2 with the named message and no traceback, writes nothing, and the secret never comes back;
  ``granbench.load`` and ``verify_result`` refuse the file too.
- **checkpoints** of a fake run (the driver's own checks: manifest, schedule, result copy, npz)
  and of a real DEM run of a tiny chute (the state's dtypes, shapes, pair-list ranges, scalars),
  and of an MPM sim (its state checks): each is discarded with a log line naming the reason and
  the run starts from t = 0 and writes the uninterrupted run's datasets bit for bit (no SIGSEGV,
  no traceback, no failure on the next run).
- **packing cache** entries of that tiny chute (truncated, lifted positions, another key, a wrong
  dtype, …): reported, removed and settled again; the run equals one made without a cache.

Every entry asserts that nothing was written outside its test's results folder.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import h5py
import numpy as np
import pytest

import granbench
from granbench.cases import load_case
from granbench.cases import results as R
from granbench.cases.checkpoint import CheckpointError, Checkpoints
from granbench.cli.main import main
from granbench.cases.driver import run as drive
from granbench.cases.integrity import arrays_digest
from tests.fakes import fake_solver
from tests.fakes.util import ROOT, assert_results_equal, use_fake

SECRET = 31337.0                      # what a planted secret file holds (as float64)
SECRET_TEXT = "31337"


@dataclass(frozen=True)
class Trust:
    id: str
    kind: str                         # "result" | "checkpoint" | "dem-state" | "mpm-state" | "packing"
    craft: Callable                   # see each runner
    needles: tuple                    # what the refusal / the log line must name


def _files(root: Path) -> set:
    return {p for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def _outside_snapshot(*more) -> dict:
    """(path → size, mtime) of what lies where a run used to write outside its results folder (the
    repository's .cache/dem_packings) and in ``more`` folders (a test's "outside").

    Not the repository's results/: the suite must pass beside a user's own runs (issue 23), which
    write there. Every test's default results folder is redirected by conftest's
    ``$GRANBENCH_RESULTS`` to ``tmp_path/results``, which the tests watch through ``_files(tmp_path)``;
    that the default follows the variable is tested in test_outputs."""
    out = {}
    for d in (ROOT / ".cache" / "dem_packings", *more):
        if Path(d).is_dir():
            out.update({p: (p.lstat().st_size, p.lstat().st_mtime_ns) for p in Path(d).rglob("*")})
    return out


# ====================================================================== result files
ROWS = 40


def _good(path: Path, checksum=True) -> Path:
    """A sealed chute_40:small result of ROWS rows and 3 snapshots (fletcher32 unless ``checksum`` is off)."""
    saved = R.CHECKSUM
    if not checksum:
        R.CHECKSUM = {}
    try:
        rng = np.random.default_rng(3)
        w = R.ResultWriter(path, case=load_case("chute_40:small"), solver="dem", solver_version="t", numerics={},
                           dt=1e-5, dt_reason="test", channel_width_m=0.15,
                           wall_pressure_edges_m=np.linspace(0, 0.4, 9))
        for i in range(ROWS):
            row = {"time_s": 0.005 * i, "kinetic_energy_J": 1.0 + i, "front_x_m": 0.1, "mass_lost_kg": 0.0,
                   "wall_pressure_Pa": rng.random(8)}
            for wall in R.WALLS:
                row[f"force_{wall}_N"] = rng.normal(size=3)
            w.append_timeseries(**row)
        pts = {"position_m": rng.random((20, 3)), "velocity_m_s": rng.random((20, 3)), "mass_kg": rng.random(20) + 1,
               "volume_m3": rng.random(20) + 1, "id": np.arange(20)}
        for t in (0.0, 0.05, 0.1):
            w.write_snapshot(t, **pts)
        w.close(completed=True, steps=10)
    finally:
        R.CHECKSUM = saved
    return path


def _reseal(f):
    f.attrs[R.DIGEST_ATTR] = R.attrs_digest(f)


def _secret_file(tmp: Path) -> Path:
    s = tmp / "outside" / "secret.bin"
    s.parent.mkdir(exist_ok=True)
    s.write_bytes(np.full(ROWS, SECRET).tobytes())
    return s


def _secret_h5(tmp: Path) -> Path:
    s = tmp / "outside" / "secret.h5"
    s.parent.mkdir(exist_ok=True)
    with h5py.File(s, "w") as f:
        f.create_dataset("data", data=np.full(ROWS, SECRET))
    return s


def _replace(f, name, **kw):
    """Replace dataset ``name`` by one made with ``kw`` (create_dataset arguments), attributes kept."""
    attrs = dict(f[name].attrs)
    del f[name]
    d = f.create_dataset(name, **kw)
    d.attrs.update(attrs)
    return d


def crafted(edit, checksum=True, reseal=True):
    """A result in ``res``/run.h5, edited by ``edit(f, tmp)`` (h5py, mode "a"), resealed."""
    def build(res: Path, tmp: Path) -> Path:
        p = _good(res / "run.h5", checksum)
        if edit is not None:
            with h5py.File(p, "a") as f:
                edit(f, tmp)
                if reseal:
                    _reseal(f)
        return p
    return build


def _external(f, tmp):
    _replace(f, "timeseries/kinetic_energy_J", shape=(ROWS,), dtype="f8",
             external=[(str(_secret_file(tmp)), 0, ROWS * 8)])


def _external_fifo(f, tmp):
    fifo = tmp / "outside" / "fifo"
    fifo.parent.mkdir(exist_ok=True)
    os.mkfifo(fifo)                  # reading it would block: proves no value is read
    _replace(f, "timeseries/kinetic_energy_J", shape=(ROWS,), dtype="f8", external=[(str(fifo), 0, ROWS * 8)])


def _virtual(f, tmp):
    src = _secret_h5(tmp)
    attrs = dict(f["timeseries/kinetic_energy_J"].attrs)
    del f["timeseries/kinetic_energy_J"]
    lay = h5py.VirtualLayout(shape=(ROWS,), dtype="f8")
    lay[:] = h5py.VirtualSource(str(src), "data", shape=(ROWS,))
    f["timeseries"].create_virtual_dataset("kinetic_energy_J", lay).attrs.update(attrs)


def _ext_link(where):
    def edit(f, tmp):
        src = _secret_h5(tmp)
        if where in f:
            del f[where]
        f[where] = h5py.ExternalLink(str(src), "/data")
    return edit


def _soft_link(f, tmp):
    f["snapshots/00003"] = h5py.SoftLink("/snapshots/00000")


def _hard_alias(f, tmp):
    f["snapshots/00003"] = f["snapshots/00000"]


def _dtype(name, data_fn):
    def edit(f, tmp):
        old = f[name][()]
        _replace(f, name, data=data_fn(old), fletcher32=True)
    return edit


def _flip_raw(path: Path, dataset="timeseries/kinetic_energy_J"):
    with h5py.File(path, "r") as f:
        d = f[dataset]
        off = d.id.get_offset()
        off = d.id.get_chunk_info(0).byte_offset if off is None else off
    with open(path, "r+b") as fh:
        fh.seek(off + 8 * 3)
        fh.write(np.full(4, 1e6).tobytes())


def tampered_unchecked(res: Path, tmp: Path) -> Path:
    p = _good(res / "run.h5", checksum=False)
    _flip_raw(p)
    return p


def truncated(res: Path, tmp: Path) -> Path:
    p = _good(res / "run.h5")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return p


def fifo_result(res: Path, tmp: Path) -> Path:
    p = res / "run.h5"
    os.mkfifo(p)
    return p


def _del_digest(f, tmp):
    del f.attrs[R.DIGEST_ATTR]


def _huge(f, tmp):
    f["timeseries"].create_dataset("max_cfl", shape=(10 ** 10,), dtype="f8", chunks=(1024,), fletcher32=True)


def _shorter(name):
    def edit(f, tmp):
        _replace(f, name, data=f[name][()][:-1], fletcher32=True, chunks=True)
    return edit


def _set_value(name, index, value):
    def edit(f, tmp):
        a = f[name][()]
        a[index] = value
        _replace(f, name, data=a, fletcher32=True, chunks=True)
    return edit


def _snapshot_time(f, tmp):
    f["snapshots/00001"].attrs["time_s"] = float("nan")


def _unknown_column(f, tmp):
    f["timeseries"].create_dataset("secret_column", data=np.zeros(ROWS), fletcher32=True)


def _vlen(f, tmp):
    f["timeseries"].create_dataset("note", data=np.array(["x"] * ROWS, dtype=h5py.string_dtype()))


def _compound(f, tmp):
    dt = np.dtype([("a", "f8"), ("b", "i8")])
    f["timeseries"].create_dataset("pair", data=np.zeros(ROWS, dt), fletcher32=True)


def _reference(f, tmp):
    f["timeseries"].create_dataset("ref", shape=(1,), dtype=h5py.ref_dtype)


def _named_type(f, tmp):
    f["provenance/kind"] = np.dtype("f8")


RESULT_TABLE = [
    Trust("no-checksums", "result", crafted(None, checksum=False),
          ("written without checksums", "never read as data; rerun it")),
    Trust("no-checksums-tampered-value", "result", tampered_unchecked,
          ("written without checksums", "rerun it")),
    Trust("external-storage-secret", "result", crafted(_external),
          ("/timeseries/kinetic_energy_J", "HDF5 external storage", "refused")),
    Trust("external-storage-fifo-never-opened", "result", crafted(_external_fifo),
          ("HDF5 external storage", "refused")),
    Trust("external-storage-no-checksums", "result", crafted(_external, checksum=False),
          ("HDF5 external storage", "refused")),
    Trust("virtual-dataset", "result", crafted(_virtual), ("/timeseries/kinetic_energy_J", "virtual dataset")),
    Trust("external-link-as-column", "result", crafted(_ext_link("timeseries/kinetic_energy_J")),
          ("/timeseries/kinetic_energy_J", "external link", "never followed")),
    Trust("external-link-in-provenance", "result", crafted(_ext_link("provenance/elsewhere")),
          ("/provenance/elsewhere", "external link")),
    Trust("soft-link-snapshot", "result", crafted(_soft_link), ("/snapshots/00003", "soft link")),
    Trust("hard-link-alias", "result", crafted(_hard_alias), ("linked more than once",)),
    Trust("wrong-dtype-int-time", "result", crafted(_dtype("timeseries/time_s", lambda a: (a * 1000).astype("i4"))),
          ("/timeseries/time_s", "dtype int32", "float64 expected")),
    Trust("wrong-dtype-float32-force", "result",
          crafted(_dtype("timeseries/force_base_N", lambda a: a.astype("f4"))), ("force_base_N", "dtype float32")),
    Trust("wrong-dtype-float-id", "result", crafted(_dtype("snapshots/00001/id", lambda a: a.astype("f8"))),
          ("/snapshots/00001/id", "int64 expected")),
    Trust("wrong-shape-force", "result", crafted(_dtype("timeseries/force_base_N", lambda a: a[:, :2].copy())),
          ("force_base_N", "shape (40, 2)")),
    Trust("wrong-shape-snapshot", "result",
          crafted(_dtype("snapshots/00002/velocity_m_s", lambda a: a[:7].copy())), ("velocity_m_s", "shape (7, 3)")),
    Trust("short-column", "result", crafted(_shorter("timeseries/kinetic_energy_J")),
          ("kinetic_energy_J", "40 rows expected")),
    Trust("nan-time", "result", crafted(_set_value("timeseries/time_s", 5, np.nan)),
          ("/timeseries/time_s", "non-finite time")),
    Trust("time-going-back", "result", crafted(_set_value("timeseries/time_s", 5, -1.0)),
          ("time_s", "not in increasing order")),
    Trust("nan-position", "result", crafted(_set_value("snapshots/00001/position_m", (3, 0), np.nan)),
          ("/snapshots/00001/position_m", "non-finite")),
    Trust("inf-mass", "result", crafted(_set_value("snapshots/00000/mass_kg", 2, np.inf)), ("mass_kg", "non-finite")),
    Trust("negative-id", "result", crafted(_set_value("snapshots/00000/id", 2, -7)), ("negative id",)),
    Trust("nan-snapshot-time", "result", crafted(_snapshot_time), ("/snapshots/00001", "non-finite time_s")),
    Trust("unknown-column", "result", crafted(_unknown_column), ("secret_column", "not a declared column")),
    Trust("string-dataset", "result", crafted(_vlen), ("/timeseries/note", "variable-length")),
    Trust("compound-dataset", "result", crafted(_compound), ("/timeseries/pair", "numeric")),
    Trust("reference-dataset", "result", crafted(_reference), ("/timeseries/ref", "reference")),
    Trust("committed-datatype", "result", crafted(_named_type), ("/provenance/kind", "Datatype")),
    Trust("huge-declared-size", "result", crafted(_huge), ("declare", "bytes of values")),
    Trust("not-sealed", "result", crafted(_del_digest, reseal=False), ("not sealed", "rerun it")),
    Trust("digest-mismatch", "result", crafted(lambda f, t: f.attrs.__setitem__("dt_s", 1.0), reseal=False),
          ("damaged", "attribute digest")),
    Trust("truncated-file", "result", truncated, ("not a readable HDF5 file",)),
    Trust("fifo-as-result", "result", fifo_result, ("FIFO", "not a result file")),
]


@pytest.mark.parametrize("bad", RESULT_TABLE, ids=[b.id for b in RESULT_TABLE])
def test_crafted_result_is_refused_everywhere(bad, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    res = tmp_path / "res"
    res.mkdir()
    path = bad.craft(res, tmp_path)
    before, outside = _files(tmp_path), _outside_snapshot(tmp_path / "outside")
    out = res / "out.csv"
    try:
        rc = main(["export", str(path), "--csv", str(out)])
    except SystemExit as e:
        rc = e.code
    except Exception as e:  # noqa: BLE001 — a traceback is what this table forbids
        pytest.fail(f"{bad.id}: export raised {type(e).__name__}: {e}")
    o, err = capsys.readouterr()
    assert rc == 2, f"{bad.id}: exit {rc}\n{o}\n{err}"
    assert "Traceback" not in o + err and "error" in err
    for needle in bad.needles:
        assert needle in err, f"{bad.id}: {needle!r} not in {err}"
    assert SECRET_TEXT not in o + err
    assert not out.exists() and _files(tmp_path) == before and _outside_snapshot(tmp_path / "outside") == outside
    if path.is_file():   # the API and the verifier refuse it too; the verdict makes status call it stale
        with pytest.raises(R.ResultFormatError) as e:
            granbench.load(path)
        assert bad.needles[0] in str(e.value) and SECRET_TEXT not in str(e.value)
        verdict = R.verify_result(path)
        assert verdict and verdict.startswith(("refused", "damaged", "written without", "not sealed")), verdict
        assert SECRET_TEXT not in verdict
    else:                # never opened: a FIFO would block the reader
        assert R.verify_result(path) == "refused: not a regular file"
        with pytest.raises(R.ResultFormatError, match="not a regular file"):
            granbench.load(path)


def test_the_secret_came_back_before_and_does_not_now(tmp_path):
    """The probe of item 2, at the reader: external storage would hand the planted bytes over as the
    kinetic energy (what h5py does for a plain reader); read_result refuses before reading any value."""
    p = crafted(_external)(tmp_path, tmp_path)
    with h5py.File(p, "r") as f:
        assert f["timeseries/kinetic_energy_J"][0] == SECRET       # the danger: a plain read gets it
    with pytest.raises(R.ResultFormatError, match="external storage"):
        R.read_result(p)
    assert R.verify_result(p).startswith("refused: /timeseries/kinetic_energy_J uses HDF5 external storage")


def test_a_sound_result_still_reads_and_exports(tmp_path, capsys):
    p = _good(tmp_path / "run.h5")
    assert R.verify_result(p) is None and R.read_result(p).completed
    assert main(["export", str(p), "--csv", str(tmp_path / "ok.csv")]) == 0
    assert (tmp_path / "ok.csv").is_file()


# ====================================================================== checkpoints: the driver's checks
class _Kill(Exception):
    pass


FAKE_END = 0.4


def _fake_case():
    return load_case("chute_40:small", [f"run.end_time_s={FAKE_END}"])


def _killed(model, case, folder: Path, kill_at: float, out_name="r.h5") -> Checkpoints:
    """``model`` run with a checkpoint after every advance, "killed" once its time reaches ``kill_at``."""
    ck = Checkpoints(folder / "r.ckpt", interval_s=1e-9, key="k")
    advance = model.advance

    def killing(t):
        if model.time >= kill_at:
            raise _Kill()
        advance(t)
    model.advance = killing
    with pytest.raises(_Kill):
        drive(model, case, folder / out_name, checkpoints=ck)
    return ck


@pytest.fixture(scope="module")
def fake_master(tmp_path_factory):
    d = tmp_path_factory.mktemp("fake_master")
    case = _fake_case()
    ref = R.read_result(drive(fake_solver.make_model(case), case, d / "ref.h5"))
    ck = _killed(fake_solver.make_model(case), case, d, 0.2)
    assert ck.meta()["generation"] >= 2 and 0.15 < ck.meta()["sim_t"] < FAKE_END
    return d, ref


def _gen(ck: Checkpoints) -> int:
    return json.loads(ck.path.read_text())["generation"]


def manifest(edit):
    def craft(ck: Checkpoints, tmp: Path):
        m = json.loads(ck.path.read_text())
        edit(m)
        ck.path.write_text(json.dumps(m))
    return craft


def manifest_bytes(data: bytes):
    def craft(ck, tmp):
        ck.path.write_bytes(data)
    return craft


def _sched(**kv):
    def edit(m):
        m["driver"]["schedule"].update(kv)
    return edit


def state(edit):
    """Rewrite the state .npz of the manifest's generation through ``edit(arrays: dict)`` (np.savez, so an
    object array is pickled into it, as a hostile writer would)."""
    def craft(ck: Checkpoints, tmp: Path):
        sf = ck._state_file(_gen(ck))
        with np.load(sf, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        edit(arrays)
        np.savez(sf, **arrays)
    return craft


def state_file(fn):
    def craft(ck: Checkpoints, tmp: Path):
        fn(ck._state_file(_gen(ck)), tmp)
    return craft


def copy_h5(edit):
    def craft(ck: Checkpoints, tmp: Path):
        with h5py.File(ck._h5(_gen(ck)), "a") as f:
            edit(f, tmp)
    return craft


def _truncate(p: Path, tmp):
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])


def _junk(p: Path, tmp):
    p.write_bytes(b"\x00junk" * 100)


def _add_member(name, data: bytes):
    def fn(p: Path, tmp):
        with zipfile.ZipFile(p, "a") as z:
            z.writestr(name, data)
    return fn


def _huge_header(p: Path, tmp):
    """A member whose .npy header declares 10⁹ float64 (8 GB) over 80 bytes of data."""
    import io
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10 ** 9,)})
    with zipfile.ZipFile(p, "a") as z:
        z.writestr("bomb.npy", buf.getvalue() + bytes(80))


def _zip_bomb(p: Path, tmp):
    """A deflated member that inflates to 512 MiB of zeros from about half a megabyte."""
    import io
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (2 ** 26,)})
    zeros = bytes(2 ** 24)
    with zipfile.ZipFile(p, "a", compression=zipfile.ZIP_DEFLATED) as z:
        with z.open("bomb.npy", "w", force_zip64=True) as m:
            m.write(head.getvalue())
            for _ in range(32):
                m.write(zeros)


def _symlink_outside(p: Path, tmp):
    target = tmp / "outside" / p.name
    target.parent.mkdir(exist_ok=True)
    shutil.move(p, target)
    p.symlink_to(target)


def _one_row_less(f, tmp):
    """The result copy as an earlier save left it: every column one row shorter."""
    for d in f["timeseries"].values():
        d.resize(d.shape[0] - 1, axis=0)


def _flip_copy(ck: Checkpoints, tmp: Path):
    _flip_raw(ck._h5(_gen(ck)), "timeseries/force_retaining_N")


def _shorter_col(f, tmp):
    d = f["timeseries/kinetic_energy_J"]
    d.resize(d.shape[0] - 1, axis=0)


def _other_sim_t(m):
    m["sim_t"] = 0.1
    m["driver"]["schedule"] = {"k_ts": 21, "k_snap": 3}


FAKE_CHECKPOINT_TABLE = [
    # ---- the output schedule (cases.driver.OutputSchedule.check)
    Trust("k_ts-10**12", "checkpoint", manifest(_sched(k_ts=10 ** 12)), ("output schedule", "does not match")),
    Trust("k_ts-minus-one", "checkpoint", manifest(lambda m: _sched(k_ts=m["driver"]["schedule"]["k_ts"] - 1)(m)),
          ("does not match",)),
    Trust("k_snap-plus-one", "checkpoint", manifest(lambda m: _sched(k_snap=m["driver"]["schedule"]["k_snap"] + 1)(m)),
          ("does not match",)),
    Trust("schedule-missing", "checkpoint", manifest(lambda m: m.__setitem__("driver", {})),
          ("no output schedule",)),
    Trust("schedule-not-an-object", "checkpoint", manifest(lambda m: m["driver"].__setitem__("schedule", [1, 2])),
          ("no output schedule",)),
    Trust("schedule-extra-key", "checkpoint", manifest(_sched(evil=1)), ("no output schedule",)),
    Trust("schedule-strings", "checkpoint", manifest(lambda m: _sched(k_ts=str(m["driver"]["schedule"]["k_ts"]))(m)),
          ("does not hold integers",)),
    Trust("schedule-bool", "checkpoint", manifest(_sched(k_snap=True)), ("does not hold integers",)),
    Trust("sim_t-beyond-end", "checkpoint", manifest(lambda m: m.__setitem__("sim_t", 1e9)),
          ("beyond the end time",)),
    Trust("sim_t-and-schedule-moved", "checkpoint", manifest(_other_sim_t), ("the result copy holds",)),
    Trust("sim_t-off-the-state", "checkpoint", manifest(lambda m: m.__setitem__("sim_t", m["sim_t"] + 1e-12)),
          ("the model state is at t =",)),
    # ---- the state file (cases.integrity.read_npz, then the model's load_state)
    Trust("object-array-added", "checkpoint", state(lambda a: a.__setitem__("evil", np.array([os.system], object))),
          ("'evil' is an object array", "never unpickled")),
    Trust("object-array-as-x", "checkpoint", state(lambda a: a.__setitem__("x", a["x"].astype(object))),
          ("'x' is an object array",)),
    Trust("bad-scalars-json", "checkpoint", state(lambda a: a.__setitem__("scalars", np.array("{not json"))),
          ("JSONDecodeError",)),
    Trust("scalars-missing", "checkpoint", state(lambda a: a.pop("scalars")), ("KeyError",)),
    Trust("complex-array", "checkpoint", state(lambda a: a.__setitem__("z", np.zeros(3, complex))),
          ("'z' has dtype complex128",)),
    Trust("truncated-state", "checkpoint", state_file(_truncate), ("not a readable NumPy .npz",)),
    Trust("junk-state", "checkpoint", state_file(_junk), ("not a readable NumPy .npz",)),
    Trust("state-text-member", "checkpoint", state_file(_add_member("notes.txt", b"hello")),
          ("'notes.txt' is not a NAME.npy array",)),
    Trust("state-header-declares-8GB", "checkpoint", state_file(_huge_header), ("'bomb' declares shape",)),
    Trust("state-zip-bomb", "checkpoint", state_file(_zip_bomb), ("declares", "bytes of arrays")),
    # ---- the result copy
    Trust("copy-flipped-bytes", "checkpoint", _flip_copy, ("damaged",)),
    Trust("copy-junk", "checkpoint", lambda ck, tmp: ck._h5(_gen(ck)).write_bytes(b"junk" * 64), ("damaged",)),
    Trust("copy-of-another-case", "checkpoint", copy_h5(lambda f, t: f.attrs.__setitem__("case_hash", "0" * 16)),
          ("a result of another run",)),
    Trust("copy-of-another-solver", "checkpoint", copy_h5(lambda f, t: f.attrs.__setitem__("solver", "mpm")),
          ("a result of another run",)),
    Trust("copy-external-link", "checkpoint", copy_h5(_ext_link("timeseries/elsewhere")),
          ("refused", "external link")),
    Trust("copy-external-storage", "checkpoint", copy_h5(_external), ("refused", "external storage")),
    Trust("copy-unequal-columns", "checkpoint", copy_h5(_shorter_col), ("different lengths",)),
    Trust("copy-one-row-short", "checkpoint", copy_h5(_one_row_less), ("the result copy holds",)),
    # ---- manifests that are not usable at all (Checkpoints.meta: the run simply starts over)
    Trust("manifest-garbage", "checkpoint", manifest_bytes(b"\x80\x04garbage"), ()),
    Trust("manifest-json-list", "checkpoint", manifest_bytes(b"[1, 2, 3]"), ()),
    Trust("manifest-names-the-password-file", "checkpoint",
          manifest(lambda m: m.__setitem__("state_file", "../../../../etc/passwd")), ()),
    Trust("manifest-generation-bool", "checkpoint", manifest(lambda m: m.__setitem__("generation", True)), ()),
    Trust("manifest-generation-negative", "checkpoint", manifest(lambda m: m.__setitem__("generation", -1)), ()),
    Trust("manifest-sim_t-nan", "checkpoint", manifest(lambda m: m.__setitem__("sim_t", float("nan"))), ()),
    Trust("manifest-wall_s-string", "checkpoint", manifest(lambda m: m.__setitem__("wall_s", "1")), ()),
    Trust("manifest-driver-list", "checkpoint", manifest(lambda m: m.__setitem__("driver", [])), ()),
    Trust("manifest-2MiB", "checkpoint", manifest(lambda m: m.__setitem__("pad", "x" * (2 << 20))), ()),
    Trust("manifest-symlink", "checkpoint", lambda ck, tmp: _symlink_outside(ck.path, tmp), ()),
    Trust("state-symlink-outside", "checkpoint", state_file(_symlink_outside), ()),
    Trust("state-missing", "checkpoint", state_file(lambda p, t: p.unlink()), ()),
]


@pytest.mark.parametrize("bad", FAKE_CHECKPOINT_TABLE, ids=[b.id for b in FAKE_CHECKPOINT_TABLE])
def test_bad_checkpoint_is_discarded_and_the_run_starts_over(bad, tmp_path, fake_master):
    src, ref = fake_master
    for p in src.glob("r.ckpt*"):
        shutil.copyfile(p, tmp_path / p.name)
    bad.craft(Checkpoints(tmp_path / "r.ckpt", key="k"), tmp_path)
    outside = _outside_snapshot(tmp_path / "outside")
    case, msgs = _fake_case(), []
    try:
        path = drive(fake_solver.make_model(case), case, tmp_path / "r.h5",
                     checkpoints=Checkpoints(tmp_path / "r.ckpt", key="k"), resume=True, log=msgs.append)
    except Exception as e:  # noqa: BLE001
        pytest.fail(f"{bad.id}: the resume raised {type(e).__name__}: {e}\n{msgs}")
    assert not any(m.startswith("resumed") for m in msgs), msgs
    lines = [m for m in msgs if "discarded" in m]
    if bad.needles:
        assert len(lines) == 1 and lines[0].endswith("starting from t = 0"), msgs
        for needle in bad.needles:
            assert needle in lines[0], f"{bad.id}: {needle!r} not in {lines[0]}"
        assert not [p for p in tmp_path.glob("r.ckpt*") if p.is_file()], "the checkpoint was not removed"
    else:
        assert not lines, msgs
    assert_results_equal(R.read_result(path), ref)        # the uninterrupted run's file, t = 0 on
    assert _outside_snapshot(tmp_path / "outside") == outside


def test_the_real_checkpoint_resumes(tmp_path, fake_master):
    """The control: the same copy unedited is resumed, not discarded."""
    src, ref = fake_master
    for p in src.glob("r.ckpt*"):
        shutil.copyfile(p, tmp_path / p.name)
    case, msgs = _fake_case(), []
    path = drive(fake_solver.make_model(case), case, tmp_path / "r.h5",
                 checkpoints=Checkpoints(tmp_path / "r.ckpt", key="k"), resume=True, log=msgs.append)
    assert any(m.startswith("resumed at t = ") for m in msgs) and not any("discarded" in m for m in msgs)
    assert_results_equal(R.read_result(path), ref)


def test_schedule_at_is_what_due_leaves():
    from granbench.cases.driver import OutputSchedule
    for dt_ts, dt_snap in ((0.005, 0.05), (0.001, 0.025), (2e-5, 1e-3), (0.1, 0.3)):
        s, t = OutputSchedule(dt_ts, dt_snap, 10.0), 0.0
        s.due(0.0)
        for _ in range(300):
            t += dt_ts * 0.37
            s.due(t)
            assert OutputSchedule(dt_ts, dt_snap, 10.0).at(t) == s.state(), (dt_ts, t)


# ====================================================================== checkpoints: the DEM state
TINY = ["geometry.gate_x_m=0.06", "geometry.sample_height_m=0.05", "geometry.chute_width_m=0.06",
        "run.end_time_s=0.02", "output.snapshot_interval_s=0.01", "output.timeseries_interval_s=0.001",
        "preparation.settle_ke_per_mass_J_kg=1e-3"]


def _tiny_case():
    """A chute of some fifty grains that settles in under a second (random_settle: a real packing)."""
    return load_case("chute_40:small", TINY)


def _datasets(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


def assert_same_datasets(a, b):
    da, db = _datasets(a), _datasets(b)
    assert sorted(da) == sorted(db) and len(da) > 10
    for k in da:
        assert da[k].dtype == db[k].dtype and np.array_equal(da[k], db[k], equal_nan=True), f"dataset {k} differs"


@pytest.fixture(scope="module")
def dem_master(tmp_path_factory):
    from granbench.dem import solver
    d = tmp_path_factory.mktemp("dem_master")
    case = _tiny_case()
    ref = drive(solver.make_model(case), case, d / "ref.h5")
    ck = _killed(solver.make_model(case), case, d, 0.012)
    with np.load(ck._state_file(_gen(ck))) as z:
        assert z["pair_i"].shape[0] > 10 and (np.diff(z["pstart"]) >= 2).any()   # real pairs to break
    assert (d / ".packings").is_dir()
    return d, ref


def _row_with_two(a):
    return int(np.flatnonzero(np.diff(a["pstart"]) >= 2)[0])


def _unsort(a):
    k = int(a["pstart"][_row_with_two(a)])
    a["pair_j"][k], a["pair_j"][k + 1] = a["pair_j"][k + 1], a["pair_j"][k]


def _below_i(a):
    a["pair_j"][0] = a["pair_i"][0]


def _decreasing(a):
    a["pstart"][1] = a["pstart"][-1] + 5


def _scalars(edit):
    def fn(a):
        d = json.loads(str(a["scalars"]))
        edit(d)
        a["scalars"] = np.array(json.dumps(d))
    return fn


def _set(name, index, value):
    def fn(a):
        a[name][index] = value
    return fn


DEM_STATE_TABLE = [
    Trust("dem-pair_j-1e9", "dem-state", state(_set("pair_j", 0, 10 ** 9)), ("'pair_j'", "index outside [0,")),
    Trust("dem-pair_j-negative", "dem-state", state(_set("pair_j", 3, -2)), ("'pair_j'", "index outside")),
    Trust("dem-pos-cut-to-10-rows", "dem-state", state(lambda a: a.__setitem__("pos", a["pos"][:10].copy())),
          ("'pos' has shape (10, 3)",)),
    Trust("dem-vel-one-row-more", "dem-state",
          state(lambda a: a.__setitem__("vel", np.vstack([a["vel"], a["vel"][:1]]))),
          ("'vel' has shape",)),
    Trust("dem-pstart-decreasing", "dem-state", state(_decreasing), ("'pstart' decreases",)),
    Trust("dem-pstart-not-ending-at-pairs", "dem-state",
          state(lambda a: a["pstart"].__setitem__(-1, a["pstart"][-1] + 1)),
          ("'pstart' ends at",)),
    Trust("dem-pstart-not-from-0", "dem-state", state(_set("pstart", 0, 1)), ("'pstart' must have",)),
    Trust("dem-pair_i-off-its-row", "dem-state", state(lambda a: a["pair_i"].__setitem__(0, a["pair_i"][0] + 1)),
          ("'pair_i' does not match",)),
    Trust("dem-pair_j-below-i", "dem-state", state(_below_i), ("j ≤ i",)),
    Trust("dem-pair_j-unsorted", "dem-state", state(_unsort), ("not increasing within a row",)),
    Trust("dem-pairs-longer-than-hist", "dem-state",
          state(lambda a: a.__setitem__("hist", a["hist"][:-1].copy())), ("'hist' has shape",)),
    Trust("dem-hist-nan", "dem-state", state(_set("hist", (0, 0), np.nan)), ("'hist' holds a non-finite",)),
    Trust("dem-pos-nan-active", "dem-state", state(_set("pos", (4, 2), np.nan)), ("'pos' holds a non-finite",)),
    Trust("dem-omega-inf", "dem-state", state(_set("omega", (1, 1), np.inf)), ("'omega' holds a non-finite",)),
    Trust("dem-material-out-of-range", "dem-state", state(_set("mat", 0, 7)), ("'mat'", "index outside [0, 1)")),
    Trust("dem-radius-of-another-packing", "dem-state",
          state(lambda a: a.__setitem__("radius", a["radius"] * 1.01)), ("'radius' differs from the case's own",)),
    Trust("dem-mass-changed", "dem-state", state(lambda a: a.__setitem__("mass", a["mass"] * 2)), ("'mass' differs",)),
    Trust("dem-pos-float32", "dem-state", state(lambda a: a.__setitem__("pos", a["pos"].astype("f4"))),
          ("'pos' has dtype float32",)),
    Trust("dem-pair_j-int64", "dem-state", state(lambda a: a.__setitem__("pair_j", a["pair_j"].astype("i8"))),
          ("'pair_j' has dtype int64",)),
    Trust("dem-active-int8", "dem-state", state(lambda a: a.__setitem__("active", a["active"].astype("i1"))),
          ("'active' has dtype int8",)),
    Trust("dem-whist-one-wall-less", "dem-state",
          state(lambda a: a.__setitem__("whist", a["whist"][:, :-1].copy())), ("'whist' has shape",)),
    Trust("dem-object-array-pos", "dem-state", state(lambda a: a.__setitem__("pos", a["pos"].astype(object))),
          ("'pos' is an object array",)),
    Trust("dem-unknown-array", "dem-state", state(lambda a: a.__setitem__("evil", np.zeros(3))),
          ("unknown arrays: ['evil']",)),
    Trust("dem-array-missing", "dem-state", state(lambda a: a.pop("vel")), ("arrays missing: ['vel']",)),
    Trust("dem-bad-scalars-json", "dem-state", state(lambda a: a.__setitem__("scalars", np.array("{steps: 5"))),
          ("'scalars' is not valid JSON",)),
    Trust("dem-scalars-not-an-object", "dem-state", state(lambda a: a.__setitem__("scalars", np.array("[1, 2]"))),
          ("'scalars' is not a JSON object",)),
    Trust("dem-scalars-as-number-array", "dem-state", state(lambda a: a.__setitem__("scalars", np.zeros(3))),
          ("'scalars' is not a JSON text",)),
    Trust("dem-scalars-steps-string", "dem-state", state(_scalars(lambda d: d.__setitem__("steps", "960"))),
          ("steps = '960' is not an integer",)),
    Trust("dem-scalars-steps-bool", "dem-state", state(_scalars(lambda d: d.__setitem__("steps", True))),
          ("steps = True",)),
    Trust("dem-scalars-time-negative", "dem-state", state(_scalars(lambda d: d.__setitem__("time", -1.0))),
          ("time = -1.0",)),
    Trust("dem-scalars-nan-overlap", "dem-state", state(_scalars(lambda d: d.__setitem__("max_overlap", float("nan")))),
          ("max_overlap = nan",)),
    Trust("dem-scalars-lost-more-than-n", "dem-state", state(_scalars(lambda d: d.__setitem__("lost_count", 10 ** 6))),
          ("lost_count = 1000000",)),
    Trust("dem-scalars-key-missing", "dem-state", state(_scalars(lambda d: d.pop("rebuilds"))),
          ("misses ['rebuilds']",)),
    Trust("dem-extra-peak-missing", "dem-state", state(_scalars(lambda d: d.pop("peak"))), ("'peak'",)),
    Trust("dem-extra-peak-nan", "dem-state", state(_scalars(lambda d: d.__setitem__("peak", [float("nan"), 0.0]))),
          ("'peak'",)),
    Trust("dem-time-off-the-manifest", "dem-state", state(_scalars(lambda d: d.__setitem__("time", d["time"] + 1e-5))),
          ("the model state is at t =",)),
]


@pytest.mark.parametrize("bad", DEM_STATE_TABLE, ids=[b.id for b in DEM_STATE_TABLE])
def test_bad_dem_state_is_discarded_and_the_run_starts_over(bad, tmp_path, dem_master):
    from granbench.dem import solver
    src, ref = dem_master
    for p in src.glob("r.ckpt*"):
        shutil.copyfile(p, tmp_path / p.name)
    shutil.copytree(src / ".packings", tmp_path / ".packings")
    bad.craft(Checkpoints(tmp_path / "r.ckpt", key="k"), tmp_path)
    outside = _outside_snapshot(tmp_path / "outside")
    case, msgs = _tiny_case(), []
    try:
        path = drive(solver.make_model(case), case, tmp_path / "r.h5",
                     checkpoints=Checkpoints(tmp_path / "r.ckpt", key="k"), resume=True, log=msgs.append)
    except Exception as e:  # noqa: BLE001 — a traceback (or a dead kernel) is what this table forbids
        pytest.fail(f"{bad.id}: the resume raised {type(e).__name__}: {e}\n{msgs}")
    lines = [m for m in msgs if "discarded" in m]
    assert len(lines) == 1 and not any(m.startswith("resumed") for m in msgs), msgs
    for needle in bad.needles:
        assert needle in lines[0], f"{bad.id}: {needle!r} not in {lines[0]}"
    assert not [p for p in tmp_path.glob("r.ckpt*")], "the checkpoint was not removed"
    assert_same_datasets(path, ref)                    # from t = 0, bitwise the uninterrupted run
    assert _outside_snapshot(tmp_path / "outside") == outside


def test_a_bad_dem_state_changes_nothing_in_the_system(dem_master, tmp_path):
    """load_state checks before it commits: after a refusal the system is bitwise what it was."""
    from granbench.dem import solver
    src, _ = dem_master
    case = _tiny_case()
    m = solver.make_model(case)
    m.cache_folder = src / ".packings"
    m.prepare(None, False)
    m.release()
    before = {k: v.copy() for k, v in m.sysm.state.arrays().items()}, dict(m.sysm.scalars)
    shutil.copyfile(next(src.glob("r.ckpt.*.state.npz")), tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["pair_j"][0] = 10 ** 9
    np.savez(tmp_path / "s.npz", **arrays)
    with pytest.raises(CheckpointError, match="pair_j"):
        m.load_state(tmp_path / "s.npz")
    assert all(np.array_equal(getattr(m.sysm.state, k), v, equal_nan=True) for k, v in before[0].items())
    assert m.sysm.scalars == before[1]


# ====================================================================== checkpoints: the MPM state
MPM_SHORT = ["run.end_time_s=0.05", "numerics.mpm.cell_size_m=0.01", "output.snapshot_interval_s=0.025"]


@pytest.fixture(scope="module")
def mpm_sim():
    from granbench.mpm import runtime
    from granbench.mpm.solver import build
    case = load_case("chute_40:small", MPM_SHORT)
    n = case.numerics.mpm
    runtime.init(n.arch, n.precision, n.threads or None, n.fast_math)
    sim, _ = build(case)
    sim.set_dt(1e-4)
    sim.step(3)
    return sim


def _mpm_x_outside(a):
    a["x"][0, 0] = 1e3


MPM_STATE_TABLE = [
    Trust("mpm-point-outside-the-grid", "mpm-state", _mpm_x_outside, ("'x' puts an active point outside the domain",)),
    Trust("mpm-x-cut", "mpm-state", lambda a: a.__setitem__("x", a["x"][:10].copy()), ("'x' has shape (10, 2)",)),
    Trust("mpm-x-nan", "mpm-state", _set("x", (3, 1), np.nan), ("'x' holds a non-finite",)),
    Trust("mpm-stress-inf", "mpm-state", _set("sig", (0, 0, 0), np.inf), ("'sig' holds a non-finite",)),
    Trust("mpm-volume-negative", "mpm-state", _set("vol", 2, -1.0), ("volume or mass ≤ 0",)),
    Trust("mpm-n_lost-above-n", "mpm-state", lambda a: a.__setitem__("n_lost", np.array(10 ** 9)), ("'n_lost'",)),
    Trust("mpm-dt-zero", "mpm-state", lambda a: a.__setitem__("dt", np.array(0.0)), ("'dt' must be > 0",)),
    Trust("mpm-time-nan", "mpm-state", lambda a: a.__setitem__("time", np.array(np.nan)), ("'time' = nan",)),
    Trust("mpm-steps-float", "mpm-state", lambda a: a.__setitem__("steps", np.array(3.0)),
          ("'steps' is not a scalar",)),
    Trust("mpm-acc-short", "mpm-state", lambda a: a.__setitem__("acc", a["acc"][:5].copy()), ("'acc' has shape",)),
    Trust("mpm-x0-wrong-shape", "mpm-state", lambda a: a.__setitem__("x0", np.zeros((3, 2))), ("'x0' has shape",)),
    Trust("mpm-object-array", "mpm-state", lambda a: a.__setitem__("v", a["v"].astype(object)),
          ("'v' is an object array",)),
    Trust("mpm-extra-json-bad", "mpm-state", lambda a: a.__setitem__("extra_json", np.array("{oops")),
          ("'extra_json' is not valid JSON",)),
    Trust("mpm-extra-keys-wrong", "mpm-state", lambda a: a.__setitem__("extra_json", np.array('{"k": 1}')),
          ("vmax_prev",)),
    Trust("mpm-array-missing", "mpm-state", lambda a: a.pop("C"), ("arrays missing: ['C']",)),
]


@pytest.mark.parametrize("bad", MPM_STATE_TABLE, ids=[b.id for b in MPM_STATE_TABLE])
def test_bad_mpm_state_is_refused_before_the_kernels_see_it(bad, tmp_path, mpm_sim):
    from granbench.mpm.state import check_model_extra, load_state, save_state
    save_state(mpm_sim, tmp_path / "s.npz", extra={"vmax_prev": 0.0, "vmax_row": 0.0, "dts": [1e-4]})
    with np.load(tmp_path / "s.npz") as z:
        arrays = {k: z[k] for k in z.files}
    bad.craft(arrays)
    np.savez(tmp_path / "s.npz", **arrays)
    before = mpm_sim.export_state()
    with pytest.raises(CheckpointError) as e:
        load_state(mpm_sim, tmp_path / "s.npz", check_extra=check_model_extra)
    for needle in bad.needles:
        assert needle in str(e.value), f"{bad.id}: {needle!r} not in {e.value}"
    after = mpm_sim.export_state()
    for k, v in before.items():          # nothing was loaded
        assert (v is None and after[k] is None) or np.array_equal(np.asarray(v), np.asarray(after[k])), k


def test_mpm_resume_from_a_bad_state_restarts_before_the_settling_is_skipped(tmp_path, mpm_sim):
    """MpmModel.check_state runs before prepare (which skips the settling for a resume): a bad state
    is discarded there and the run, with its settling, equals the uninterrupted one."""
    from granbench.mpm import solver as mpm
    case = load_case("chute_40:small", MPM_SHORT)
    ref = drive(mpm.make_model(case), case, tmp_path / "ref.h5")
    ck = _killed(mpm.make_model(case), case, tmp_path, 0.03)
    state(_mpm_x_outside)(ck, tmp_path)
    msgs = []
    path = drive(mpm.make_model(case), case, tmp_path / "r.h5", checkpoints=Checkpoints(ck.path, key="k"),
                 resume=True, log=msgs.append)
    assert [m for m in msgs if "discarded" in m and "outside the domain" in m], msgs
    assert_same_datasets(path, ref)


# ====================================================================== the DEM packing cache
@pytest.fixture(scope="module")
def packing_master(tmp_path_factory):
    """A tiny chute run with a fresh packing (its cache entry kept) and its result."""
    from granbench.dem import solver
    d = tmp_path_factory.mktemp("packing_master")
    msgs = []
    ref = solver.run(_tiny_case(), d / "case" / "dem.h5", log=msgs.append)
    entries = list((d / "case" / ".packings").glob("*.npz"))
    assert len(entries) == 1 and any("settled" in m for m in msgs)
    return entries[0], ref


def _entry(edit, reseal=False):
    """Rewrite the entry's arrays through ``edit(arrays)``; with ``reseal`` the integrity record's
    checksum is recomputed (a forger who knows the format), so only the other checks can refuse it."""
    def craft(p: Path, tmp: Path):
        with np.load(p, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        edit(a)
        if reseal:
            rec = json.loads(str(a["integrity"]))
            rec["sha256"] = arrays_digest({k: v for k, v in a.items() if k != "integrity"})
            a["integrity"] = np.array(json.dumps(rec))
        np.savez(p, **a)
    return craft


def _record(edit):
    def fn(a):
        rec = json.loads(str(a["integrity"]))
        edit(rec)
        a["integrity"] = np.array(json.dumps(rec))
    return fn


def _lift(a):
    a["pos"][:, 2] += 0.02


def _other_key(p: Path, tmp: Path):
    """The entry of another case (another seed) copied under this case's key."""
    from granbench.dem import solver
    other = tmp / "other"
    solver.run(load_case("chute_40:small", TINY + ["run.seed=9"]), other / "dem.h5")
    shutil.copyfile(next((other / ".packings").glob("*.npz")), p)


def _old_format(a):
    a.pop("integrity")


PACKING_TABLE = [
    Trust("packing-truncated", "packing", lambda p, t: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
          ("not a readable NumPy .npz",)),
    Trust("packing-empty-file", "packing", lambda p, t: p.write_bytes(b""), ("not a readable NumPy .npz",)),
    Trust("packing-lifted-2cm", "packing", _entry(_lift), ("checksum mismatch",)),
    Trust("packing-lifted-with-forged-inputs", "packing", _entry(lambda a: (_lift(a), _record(
        lambda r: r.__setitem__("inputs", r["inputs"].replace('"seed": 1', '"seed": 2')))(a))),
          ("do not hash to its key",)),
    Trust("packing-another-key", "packing", _other_key, ("another key",)),
    Trust("packing-another-format", "packing", _entry(_record(lambda r: r.__setitem__("format", 99))),
          ("another key or format",)),
    Trust("packing-other-inputs", "packing",
          _entry(_record(lambda r: r.__setitem__("inputs", "{}")), reseal=True), ("do not hash to its key",)),
    Trust("packing-no-integrity-record", "packing", _entry(_old_format), ("no integrity record",)),
    Trust("packing-pos-float32", "packing", _entry(lambda a: a.__setitem__("pos", a["pos"].astype("f4")), reseal=True),
          ("'pos' has dtype float32",)),
    Trust("packing-pos-cut", "packing", _entry(lambda a: a.__setitem__("pos", a["pos"][:10].copy()), reseal=True),
          ("'radius' has shape",)),
    Trust("packing-nan-position", "packing", _entry(_set("pos", (0, 0), np.nan), reseal=True),
          ("'pos' holds a non-finite",)),
    Trust("packing-radius-out-of-range", "packing", _entry(_set("radius", 0, 1.0), reseal=True),
          ("'radius' holds a radius outside",)),
    Trust("packing-pair_j-out-of-range", "packing", _entry(_set("pair_j", 0, 10 ** 9), reseal=True),
          ("'pair_j' holds an index outside",)),
    Trust("packing-pstart-broken", "packing", _entry(_set("pstart", -1, 10 ** 6), reseal=True), ("'pstart' ends at",)),
    Trust("packing-whist-wrong-walls", "packing",
          _entry(lambda a: a.__setitem__("whist", a["whist"][:, :2].copy()), reseal=True), ("'whist' has shape",)),
    Trust("packing-meta-count", "packing", _entry(lambda a: a.__setitem__("meta", np.array('{"n": 3}')), reseal=True),
          ("meta does not describe",)),
    Trust("packing-object-array", "packing", _entry(lambda a: a.__setitem__("pos", a["pos"].astype(object))),
          ("'pos' is an object array",)),
    Trust("packing-symlink-outside", "packing", _symlink_outside, ("is a symlink",)),
    Trust("packing-zip-bomb", "packing", _zip_bomb, ("declares",)),
]


@pytest.mark.parametrize("bad", PACKING_TABLE, ids=[b.id for b in PACKING_TABLE])
def test_damaged_packing_is_reported_discarded_and_rebuilt(bad, tmp_path, packing_master):
    from granbench.dem import packing, solver
    good, ref = packing_master
    cache = tmp_path / "case" / ".packings"
    cache.mkdir(parents=True)
    entry = cache / good.name
    shutil.copyfile(good, entry)
    bad.craft(entry, tmp_path)
    outside = _outside_snapshot(tmp_path / "outside")
    msgs = []
    try:
        path = solver.run(_tiny_case(), tmp_path / "case" / "dem.h5", log=msgs.append)
    except Exception as e:  # noqa: BLE001 — zipfile.BadZipFile forever was the bug
        pytest.fail(f"{bad.id}: the run raised {type(e).__name__}: {e}\n{msgs}")
    lines = [m for m in msgs if "damaged" in m]
    assert len(lines) == 1 and "discarded, settling again" in lines[0], msgs
    for needle in bad.needles:
        assert needle in lines[0], f"{bad.id}: {needle!r} not in {lines[0]}"
    assert any("settled" in m for m in msgs)                   # rebuilt …
    assert_same_datasets(path, ref)                              # … bitwise the same packing and run
    assert not entry.is_symlink() and packing.load_cached(good.stem, cache) is not None   # a sound entry again
    assert _outside_snapshot(tmp_path / "outside") == outside    # a symlink's target is never touched


def test_a_cached_packing_gives_the_fresh_packing_bitwise(tmp_path, packing_master):
    """The cache changes where packings live and how they are checked, never what a run computes."""
    from granbench.dem import solver
    good, ref = packing_master
    (tmp_path / "case" / ".packings").mkdir(parents=True)
    shutil.copyfile(good, tmp_path / "case" / ".packings" / good.name)
    msgs = []
    path = solver.run(_tiny_case(), tmp_path / "case" / "dem.h5", log=msgs.append)
    assert any(m.startswith("packing: cached") for m in msgs), msgs
    assert_same_datasets(path, ref)


def test_a_symlinked_packing_folder_is_not_used(tmp_path, packing_master):
    from granbench.dem import solver
    good, ref = packing_master
    elsewhere = tmp_path / "outside"
    elsewhere.mkdir()
    (tmp_path / "case").mkdir()
    (tmp_path / "case" / ".packings").symlink_to(elsewhere)
    path = solver.run(_tiny_case(), tmp_path / "case" / "dem.h5")
    assert not list(elsewhere.iterdir())                         # nothing written through the link
    assert_same_datasets(path, ref)


# ====================================================================== through the CLI (worker, clean)
def _ck_for_target(t, case, kill_at=0.2):
    """A checkpoint of target ``t`` made as its worker would (fake model, the partial result name)."""
    from granbench.cases.runner.worker import partial_path
    t.folder.mkdir(parents=True, exist_ok=True)
    ck = Checkpoints(t.checkpoint_path, interval_s=1e-9, key=t.key)
    m = fake_solver.make_model(case)
    advance = m.advance

    def killing(x):
        if m.time >= kill_at:
            raise _Kill()
        advance(x)
    m.advance = killing
    with pytest.raises(_Kill):
        drive(m, case, partial_path(t.path), checkpoints=ck)
    for p in t.folder.glob("*incomplete*"):
        p.unlink()
    return Checkpoints(t.checkpoint_path, key=t.key)


CLI_PROBES = {
    "k_ts-10**12": (manifest(_sched(k_ts=10 ** 12)), "does not match"),
    "schedule-missing": (manifest(lambda m: m.__setitem__("driver", {})), "no output schedule"),
    "object-array": (state(lambda a: a.__setitem__("evil", np.array([os.system], object))), "object array"),
    "bad-scalars-json": (state(lambda a: a.__setitem__("scalars", np.array("{not json"))), "JSONDecodeError"),
}


@pytest.mark.parametrize("probe", sorted(CLI_PROBES))
def test_granbench_run_discards_a_bad_checkpoint_once_and_is_done(probe, tmp_path, monkeypatch, capsys):
    """Through the worker: exit 0, every row (not the checkpoint's count), the reason in the log; the
    next run finds it done (no failure on every rerun until --force)."""
    from granbench.cases.runner import Target
    from tests.fakes.util import case_copy
    use_fake(monkeypatch)
    spec = f"{case_copy(tmp_path, end_time=3.0)}:small"
    res = tmp_path / "res"
    t = Target(spec, "dem", results_dir=res)
    craft, needle = CLI_PROBES[probe]
    craft(_ck_for_target(t, t.case, kill_at=0.9), tmp_path)
    outside = _outside_snapshot()
    assert main(["run", spec, "--solver", "dem", "--results", str(res), "-q"]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert t.state()[0] == "done"
    log = t.log_path.read_text()
    assert "discarded" in log and needle in log and "resumed at" not in log, log
    assert len(R.read_result(t.path).time_s) == 601                # 3 s at 5 ms: every row, from t = 0
    assert not list(t.folder.glob("*.ckpt*")) and _outside_snapshot() == outside
    assert main(["run", spec, "--solver", "dem", "--results", str(res), "-q"]) == 0


def test_clean_removes_the_packing_cache(tmp_path, monkeypatch, capsys):
    from granbench.cases.driver import cache_folder
    from granbench.cases.runner import Target
    use_fake(monkeypatch)
    res = tmp_path / "res"
    t = Target("chute_40:small", "dem", results_dir=res)
    d = cache_folder(t.folder)
    d.mkdir(parents=True)
    (d / "0123.npz").write_bytes(b"x")
    assert main(["clean", "chute_40:small", "--results", str(res)]) == 0
    assert ".packings/0123.npz" in capsys.readouterr().out and not d.exists()


def test_the_table_is_large_and_ids_are_unique():
    table = RESULT_TABLE + FAKE_CHECKPOINT_TABLE + DEM_STATE_TABLE + MPM_STATE_TABLE + PACKING_TABLE
    assert len(table) >= 100
    assert len({b.id for b in table}) == len(table)


# ====================================================================== item 16: a checkpoint save that fails
def test_a_failed_checkpoint_save_leaves_nothing_of_the_new_generation(tmp_path, fake_master):
    """Disk full while saving (the model's state half written, or the result copy): the new generation's
    ``.state.npz`` and ``.h5.part`` are removed, the previous generation stays the usable one."""
    import errno
    src, _ = fake_master
    for p in src.glob("r.ckpt*"):
        shutil.copyfile(p, tmp_path / p.name)
    ck = Checkpoints(tmp_path / "r.ckpt", key="k")
    gen = ck.meta()["generation"]
    keep = sorted(p.name for p in tmp_path.glob("r.ckpt*"))
    w = R.ResultWriter.reopen(tmp_path / "w.h5", shutil.copyfile(ck._h5(gen), tmp_path / "w.h5.tmp"))

    def full_disk(path):
        Path(path).write_bytes(b"PK\x03\x04 half a state")
        raise OSError(errno.ENOSPC, "No space left on device")
    with pytest.raises(OSError, match="No space left"):
        ck.save(w, full_disk, {"schedule": {"k_ts": 1, "k_snap": 1}}, 0.1)
    assert sorted(p.name for p in tmp_path.glob("r.ckpt*")) == keep
    orig = shutil.copyfile

    def copy_fails(a, b, **kw):
        orig(a, b, **kw)
        raise OSError(errno.ENOSPC, "No space left on device")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(shutil, "copyfile", copy_fails)
        with pytest.raises(OSError):
            ck.save(w, lambda p: np.savez(p, x=np.zeros(3)), {"schedule": {"k_ts": 1, "k_snap": 1}}, 0.1)
    assert sorted(p.name for p in tmp_path.glob("r.ckpt*")) == keep
    assert Checkpoints(tmp_path / "r.ckpt", key="k").meta()["generation"] == gen
    w.close(completed=False)


def test_a_symlink_planted_at_the_next_generation_is_not_written_through(tmp_path, fake_master):
    src, _ = fake_master
    for p in src.glob("r.ckpt*"):
        shutil.copyfile(p, tmp_path / p.name)
    ck = Checkpoints(tmp_path / "r.ckpt", key="k")
    gen = ck.meta()["generation"]
    victim = tmp_path / "outside" / "victim"
    victim.parent.mkdir()
    victim.write_text("keep me")
    for p in (ck._state_file(gen + 1), ck._h5(gen + 1).with_name(ck._h5(gen + 1).name + ".part"),
              ck.path.with_name(ck.path.name + ".part")):
        p.symlink_to(victim)
    w = R.ResultWriter.reopen(tmp_path / "w.h5", shutil.copyfile(ck._h5(gen), tmp_path / "w.h5.tmp"))
    ck.save(w, lambda p: np.savez(p, x=np.zeros(3)), {"schedule": {"k_ts": 1, "k_snap": 1}}, 0.1)
    w.close(completed=False)
    assert victim.read_text() == "keep me"
    assert Checkpoints(tmp_path / "r.ckpt", key="k").meta()["generation"] == gen + 1
    assert not [p for p in tmp_path.glob("r.ckpt*") if p.is_symlink()]
