"""The make-style runner: a run target is (case, variant, overrides, solver) → one result file.

Imports the contract (``cases/*.py``) only; the command line (:mod:`granbench.cli`)
composes it with compare. Modules:

    sources      the solver source version (hash of the files a run executes)
    targets      Target: key, files, state (done / stale / missing / failed / running), discover()
    locks        Lock / Locked: flock on a target's ``.lock``
    execute      run_target: one worker subprocess, timeout, log, failure record; RunControl
    pool         run_targets: the parallel pool, Ctrl-C / SIGTERM, the dask hand-off
    records      the run record, its progress line (report), Interrupted
    distributed  the dask.distributed executor
    progress     the progress display
    sweep        parameter grids over a case → targets, the sweep table and figure
    solvers      the solver registry (entry points ``granbench.solvers``)
    worker       the worker process (``python -m granbench.cases.runner.worker``)

Targets and keys
----------------
The target key hashes what determines the answer: the part of the resolved case
that the solver reads (:meth:`cases.schema.Case.solver_hash`: shared physics +
that solver's physics block + its numerics block), the solver's source (every
``.py`` file of its package, the contract modules ``cases/*.py`` and the worker;
not the other runner modules nor the CLI, whose edits cannot change a result)
and the result schema version. So a ``numerics.mpm`` change stales only the mpm
target, a physics change (geometry, material, …) stales both, a ``contact``
change only dem, and an edit of ``dem/*.py`` only the dem targets.

A target lives in ``results/<case label>[/<overrides>]/<solver>-<key>.h5``. The
key is in the file name and in the file (``target_key`` attribute, stamped by
the worker before the file gets its final name), so a target is up to date
exactly when that file exists and reads as completed; nothing relies on
modification times. A result of the same target for another key makes the
target *stale*; ``state()`` names what changed (case keys, solver source).

The worker receives the validated, canonical case as JSON on its standard input
(``--case-json -``) with the hash it must have, never a path to re-read: it
simulates exactly what was validated and keyed, whatever its working directory.

Beside the result: ``.log`` (the worker's output; the previous runs' logs rotate
to ``.log.1`` … ``.log.5``), ``.failed.json`` (failure
record: exit status, error, log tail), ``.lock`` (held while a runner writes it),
the checkpoint (:class:`cases.checkpoint.Checkpoints`: JSON manifest ``.ckpt`` +
``.ckpt.<gen>.state.npz`` + ``.ckpt.<gen>.h5``) and ``.partial.h5[.tmp]`` (in
progress).

Execution
---------
Each run executes in its own worker process (``python -m granbench.cases.runner.worker``),
which runs the solver's model through the run driver (:mod:`cases.driver`: the
run semantics and the checkpoint protocol are documented there), so numba's and
Taichi's process state never mix, with an optional timeout; the worker gets
SIGTERM if its runner dies. A lock (``flock`` on the ``.lock`` file, released by
the OS when its holder dies, so a dead runner's lock never blocks) keeps two
runners — local threads, other processes or dask workers — from writing the same
target: the second reports it as ``locked`` and leaves it alone.
``run_targets(jobs=N)`` runs N at a time; ``run_targets(scheduler=ADDR)`` hands
the same task list to a dask.distributed cluster (:mod:`cases.runner.distributed`).
Ctrl-C (or SIGTERM) terminates the workers, keeps finished results and
checkpoints, removes the locks and raises :class:`Interrupted`.

Test seam: ``$GRANBENCH_SOLVER_MODULE_DEM`` / ``_MPM`` make the worker import
another module instead of the registered one (the tests use
``tests.fakes.fake_solver``); that module's package (or file) is what the key
hashes as "solver source" then.
"""

from .execute import DEFAULT_CHECKPOINT_INTERVAL_S, RunControl, run_target, worker_env
from .locks import Lock, Locked
from .pool import run_targets
from .records import Interrupted
from .sources import ROOT, SOLVERS, contract_files, solver_source_files, source_version
from .targets import DEFAULT_RESULTS, Target, default_results, discover, slug

__all__ = ["DEFAULT_CHECKPOINT_INTERVAL_S", "DEFAULT_RESULTS", "ROOT", "SOLVERS", "Interrupted", "Lock", "Locked",
           "RunControl", "Target", "contract_files", "default_results", "discover", "run_target", "run_targets",
           "slug", "solver_source_files", "source_version", "worker_env"]
