"""Where granbench writes a file: the one rule for every output (DESIGN §4, issue 24).

An output is written only as a regular file, in a folder that exists, reached through no
symbolic link:

- no component of its path (made absolute against the working folder, not resolved) is a
  symbolic link, the file itself included: give the real path instead;
- its folder exists and is a folder (nothing here creates folders: a missing one is an
  error that says so; the runner creates the results folder itself, after these checks);
- a file already at that name is a regular file (never a device node, a FIFO, a socket
  or a folder) and is not one of the command's inputs (same device and inode);
- a file is replaced only by writing a temporary file beside it and renaming it over the
  old one after checking the rule again; every error removes the temporary file.

:func:`output_problem` says why a path breaks the rule (None: it does not);
:func:`check_output` raises :class:`OutputError` for it; :func:`replacing` yields the
temporary path a writer fills (h5py, numpy, plain text) and renames it into place;
:func:`write_output` writes bytes or text; :func:`open_regular` opens a file to stream into
(a run's log) without following a symlink or blocking on a FIFO. Users: ``granbench export``
(``--csv``, ``--snapshots``, the XDMF pair), the runner's logs and failure records, the
target checks of a results folder (:mod:`cases.runner.targets`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
import stat
from pathlib import Path

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link"), (stat.S_ISREG, "a regular file"))


class OutputError(OSError):
    """An output path that breaks the rule: ``str()`` is ``[OPTION ]PATH: why``."""

    def __init__(self, path, why: str, option: str | None = None):
        super().__init__(errno.EPERM, why, os.fspath(path))
        self.path, self.why, self.option = Path(path), why, option

    def __str__(self):
        shown = self.filename if self.filename.strip() else repr(self.filename)   # '' stays visible
        return f"{self.option + ' ' if self.option else ''}{shown}: {self.why}"


def kind(mode: int) -> str:
    """'a folder', 'a FIFO (named pipe)', 'a character device', … for an ``st_mode``."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def absolute(path) -> Path:
    """``path`` made absolute against the working folder without resolving anything (a
    symlink among its components stays visible; ``..`` stays as written)."""
    return Path(os.path.join(os.getcwd(), os.fspath(path)))


def symlink_on_path(path) -> Path | None:
    """The first component of ``path`` (absolute, not resolved, the last one included) that is
    a symbolic link, or None; components that do not exist end the walk."""
    p = absolute(path)
    parts = p.parts
    for i in range(1, len(parts)):
        q = Path(*parts[:i + 1])
        try:
            st = os.lstat(q)
        except OSError:
            return None
        if stat.S_ISLNK(st.st_mode):
            return q
    return None


def _link_note(link: Path, p: Path) -> str:
    try:
        to = os.readlink(link)
    except OSError:
        to = "?"
    real = os.path.realpath(p)
    what = "it is a symbolic link" if link == p else f"{link} is a symbolic link"
    return (f"{what} (to {to}): outputs are never written through a symlink"
            + (f"; give the real path {real}" if link != p else "; remove it or choose another name"))


EMPTY_FOLDER = ("an empty folder name is refused (it would mean the current folder to one command and the "
                "default to another): give a folder, or leave the option out for the default")


def folder_name_problem(value) -> str | None:
    """Why ``value`` cannot name a folder an output goes into (None: it can be tried): an empty
    or blank string, from an option, the environment or the API alike (issue 24 item 12)."""
    return EMPTY_FOLDER if not os.fspath(value).strip() else None


def output_problem(path, *, inputs=()) -> str | None:
    """Why ``path`` may not be written as an output (the rule in this module's docstring), or
    None. ``inputs``: files the command reads, which the output must not be."""
    text = os.fspath(path)
    if not text.strip():
        return "an empty path is not a file name"
    if text.endswith(os.sep):
        return "it ends with a slash: a folder, not a file name"
    p = absolute(path)
    if p.name in ("", ".", ".."):
        return "not a file name"
    link = symlink_on_path(p)
    if link is not None:
        return _link_note(link, p)
    try:
        pst = os.lstat(p.parent)
    except FileNotFoundError:
        return f"its folder {p.parent} does not exist (create it first; nothing is created silently)"
    except OSError as e:
        return f"its folder {p.parent} cannot be read ({os_reason(e)})"
    if not stat.S_ISDIR(pst.st_mode):
        return f"its folder {p.parent} is {kind(pst.st_mode)}, not a folder"
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return None
    except OSError as e:
        return f"it cannot be examined ({os_reason(e)})"
    if not stat.S_ISREG(st.st_mode):
        return f"it is {kind(st.st_mode)}, not a regular file: refusing to replace it"
    for i in inputs:
        try:
            ist = os.stat(i)
        except OSError:
            continue
        if (ist.st_dev, ist.st_ino) == (st.st_dev, st.st_ino):
            return f"it is the input {i} itself: refusing to overwrite it"
    return None


def check_output(path, *, inputs=(), option: str | None = None) -> Path:
    """``path`` as a Path if it may be written, else raise :class:`OutputError`."""
    why = output_problem(path, inputs=inputs)
    if why:
        raise OutputError(path, why, option)
    return Path(path)


_REASONS = {errno.ENOSPC: "no space left on device (disk full)", errno.EDQUOT: "disk quota exceeded",
            errno.EROFS: "read-only file system", errno.EACCES: "permission denied",
            errno.EPERM: "operation not permitted", errno.ENOENT: "no such file or folder",
            errno.ENOTDIR: "a part of the path is not a folder", errno.EISDIR: "it is a folder",
            errno.EEXIST: "a file is in the way", errno.ENAMETOOLONG: "the name is too long",
            errno.ELOOP: "a symbolic link is in the way", errno.EXDEV: "not on the same file system",
            errno.EIO: "input/output error"}


def os_reason(e: OSError) -> str:
    """A short phrase for why an OSError happened ('read-only file system', 'no space left on
    device (disk full)', …), without the raw ``[Errno N] …: 'path'`` text."""
    if isinstance(e, OutputError):
        return e.why
    return _REASONS.get(e.errno, (e.strerror or type(e).__name__).lower())


def unsafe_entries(folder, files=()) -> list[tuple[Path, str]]:
    """[(path, what)] breaking the rule in a folder a writer owns (a results folder's case folder):
    the symlink ``folder`` is reached through, ``folder`` not a folder, or those of ``files`` that
    exist and are not regular files (symlinks, FIFOs, device nodes, folders); [] when all is well."""
    link = symlink_on_path(folder)
    if link is not None:
        return [(link, kind(stat.S_IFLNK))]
    try:
        mode = os.lstat(folder).st_mode
    except FileNotFoundError:
        return []
    if not stat.S_ISDIR(mode):
        return [(Path(folder), f"{kind(mode)}, not a folder")]
    out = []
    for q in files:
        try:
            mode = os.lstat(q).st_mode
        except FileNotFoundError:
            continue
        if not stat.S_ISREG(mode):
            out.append((Path(q), kind(mode) + ("" if stat.S_ISLNK(mode) else ", not a regular file")))
    return out


def describe_unsafe(bad, names: bool = False) -> str:
    """The message for :func:`unsafe_entries` (``names``: file names only, not full paths)."""
    show = (lambda q: q.name) if names else str
    if all(what == kind(stat.S_IFLNK) for _, what in bad):
        return (f"refusing symlinked {', '.join(show(q) for q, _ in bad)}: symlinks in a results folder are "
                "never followed; remove them")
    return ("refusing " + ", ".join(f"{show(q)} ({what})" for q, what in bad)
            + ": outputs are written only as regular files in a real folder; remove them")


def _clear(p: Path):
    """Remove a leftover at a fixed temporary name (a file or a symlink itself, never followed)."""
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(p, "a folder is in the way of the temporary file")
    p.unlink()


@contextlib.contextmanager
def replacing(path, *, inputs=(), option: str | None = None, tmp=None):
    """Context manager: yield the temporary path a writer fills; on a normal exit check the rule
    again and rename it onto ``path``; on any error (or a failed check) remove it.

    The temporary path is ``tmp`` (a fixed name of the same folder: the runner's owned names,
    a leftover there is removed first) or, by default, ``<folder>/.<name>.<random>.tmp/<name>``
    inside a private folder removed afterwards, so a writer that makes side files of its own
    (numpy adds ``.npz``, a writer's own ``.tmp``) leaves none either."""
    p = check_output(path, inputs=inputs, option=option)
    private = None
    if tmp is None:
        private = p.parent / f".{p.name}.{secrets.token_hex(4)}.tmp"
        os.mkdir(private, 0o700)
        work = private / p.name
    else:
        work = Path(tmp)
        if work.parent != p.parent:
            raise ValueError(f"the temporary file {work} must be in the folder of {p}")
        _clear(work)
    try:
        yield work
        why = output_problem(p, inputs=inputs)       # again: the folder may have changed meanwhile
        if why:
            raise OutputError(path, why, option)
        wst = os.lstat(work)
        if not stat.S_ISREG(wst.st_mode):
            raise OutputError(work, f"the temporary file became {kind(wst.st_mode)}", option)
        if private is not None:
            os.chmod(work, 0o666 & ~_umask())        # as a plainly created file would be
        os.replace(work, p)
    finally:
        if private is not None:
            shutil.rmtree(private, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                if os.path.lexists(work):
                    os.unlink(work)


def _umask() -> int:
    """The process umask, read without changing it where Linux says it (/proc/self/status): setting
    it to read it would race other threads' file creation."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    m = os.umask(0)
    os.umask(m)
    return m


def write_output(path, data: bytes | str, *, inputs=(), option: str | None = None, tmp=None) -> Path:
    """Write ``data`` (text as UTF-8) as the file ``path`` by the rule (:func:`replacing`)."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with replacing(path, inputs=inputs, option=option, tmp=tmp) as work:
        fd = os.open(work, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o666)
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def open_regular(path, flags: int = os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode: int = 0o644,
                 checked: bool = False) -> int:
    """A file descriptor on the output ``path`` to stream into (a log): the rule checked first
    (unless the caller just did: ``checked``), opened with ``O_NOFOLLOW`` (a symlink raced in is
    refused) and ``O_NONBLOCK`` (a FIFO raced in cannot block; the flag is cleared once open).
    Raises :class:`OutputError` or OSError."""
    if not checked:
        check_output(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK, mode)
    except OSError as e:
        if e.errno in (errno.ELOOP, errno.ENXIO):
            raise OutputError(path, "refusing a symbolic link or FIFO raced in at this name") from None
        raise
    if stat.S_ISFIFO(os.fstat(fd).st_mode):   # raced in, with a reader at its other end
        os.close(fd)
        raise OutputError(path, "refusing a FIFO raced in at this name")
    try:
        import fcntl
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    except (ImportError, OSError):
        pass
    return fd


__all__ = ["EMPTY_FOLDER", "OutputError", "absolute", "check_output", "describe_unsafe", "folder_name_problem", "kind",
           "open_regular", "os_reason", "output_problem", "replacing", "symlink_on_path", "unsafe_entries",
           "write_output"]
