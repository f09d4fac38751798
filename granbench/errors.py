"""The exceptions of granbench's Python API: one base class, :class:`GranbenchError`, and a few
subclasses that say what went wrong. An API call never raises ``SystemExit``; it raises one of these
(or ``KeyboardInterrupt`` when interrupted), with the message the command line prints after
``error:``.

=============================  ==============================================  ====================
class                          raised for                                      also a
=============================  ==============================================  ====================
:class:`ArgumentError`         an argument that cannot mean anything (a         TypeError, ValueError
                               timeout of -1, a grid that is not a mapping, an
                               option the command refuses)
:class:`CaseError`             a case or an override that breaks a rule         ValueError,
                               (names the file, the key, the value, the rule)   cases.loader.CaseError
:class:`ImportFileError`       an import (``granbench.import_result``) whose    CaseError,
                               file breaks the format, or that is refused       cases.external.ExternalError
:class:`SolverRefused`         a solver the case leaves out, or whose model     ValueError
                               cannot run it (the reason)
:class:`ResultError`           a result file that is missing, damaged, foreign  ValueError,
                               or of an unsupported schema                      cases.results.ResultFormatError
:class:`IncompleteResultError` a result of a run that did not complete          ResultError
:class:`OutputError`           an output path the output rule refuses           OSError,
                               (cases/outputs.py)                               cases.outputs.OutputError
:class:`RunError`              a run that failed or was locked (``record``:     RuntimeError
                               the runner's record, with the log tail)
:class:`CommandError`          a report, sweep or export the command refuses    ValueError
                               before anything runs (:class:`ReportError`,
                               :class:`SweepError`, :class:`ExportError`)
:class:`BaselineError`         no stored baseline to score a result against     LookupError
=============================  ==============================================  ====================

Each is also the lower layer's class where one exists, so code that caught
``granbench.cases.loader.CaseError`` or ``ResultFormatError`` still catches it. The contract
(``cases/``) keeps its own classes (its modules enter every result's cache key); the API converts
them at its edge (:func:`translate`). Messages that name the command line's ``--set`` are worded
for Python there: ``(override --set KEY=VALUE)`` reads ``(override KEY=VALUE)``.
"""

from __future__ import annotations

import contextlib
import re

from granbench.cases.external_format import ExternalError as _ExternalError
from granbench.cases.loader import CaseError as _CaseError
from granbench.cases.outputs import OutputError as _OutputError
from granbench.cases.results import IncompleteResultError as _IncompleteResultError
from granbench.cases.results import ResultFormatError as _ResultFormatError

__all__ = ["GranbenchError", "ArgumentError", "CaseError", "ImportFileError", "SolverRefused", "ResultError",
           "IncompleteResultError", "OutputError", "RunError", "CommandError", "ReportError", "SweepError",
           "ExportError", "BaselineError", "translate"]


class GranbenchError(Exception):
    """The base class of every error the Python API raises on purpose."""


class ArgumentError(GranbenchError, TypeError, ValueError):
    """An argument of an API call that cannot mean anything; the message names the function, the
    argument and the value. Both a TypeError and a ValueError, so either catches it."""


class CaseError(GranbenchError, _CaseError):
    """A case or override broke a rule (attributes ``file``, ``key``, ``value``, ``rule``)."""


class ImportFileError(CaseError, _ExternalError):
    """An import that cannot be made (attributes ``file``, ``line``, ``column``, ``key``, ``value``)."""


class SolverRefused(GranbenchError, ValueError):
    """A solver the case leaves out (``run.solvers``), or whose model cannot run the case: the reason."""


class ResultError(GranbenchError, _ResultFormatError):
    """A result file that cannot be read: missing, damaged, foreign or of an unsupported schema."""


class IncompleteResultError(ResultError, _IncompleteResultError):
    """A result file whose run did not complete (read it with ``allow_incomplete=True``)."""


class OutputError(GranbenchError, _OutputError):
    """An output path that breaks the output rule (attributes ``path``, ``why``, ``option``)."""


class RunError(GranbenchError, RuntimeError):
    """A run that did not produce a completed result (failed, locked by another runner); ``record``
    holds the runner's record (status, why, log, log_tail)."""

    def __init__(self, message: str, record: dict | None = None):
        super().__init__(message)
        self.record = record if record is not None else {}


class CommandError(GranbenchError, ValueError):
    """A command refused before anything ran; the message is the command line's error line(s)."""


class ReportError(CommandError):
    """:func:`granbench.report` refused (e.g. another command's report in ``out``, a bad variant)."""


class SweepError(CommandError):
    """:func:`granbench.sweep` refused (a bad grid, an invalid point: every one is listed)."""


class ExportError(CommandError):
    """:func:`granbench.export` could not write an export (the result and why)."""


class BaselineError(GranbenchError, LookupError):
    """No stored baseline to score a result against (:func:`granbench.score`)."""


_SET_ORIGIN = re.compile(r"\(override --set ")


def python_words(text: str) -> str:
    """The command line's words for an override, as a Python caller gives it: ``(override --set
    K=V)`` → ``(override K=V)``; ``e.g. --set 'K=…'`` → ``e.g. the override 'K=…'``."""
    return _SET_ORIGIN.sub("(override ", text).replace("--set ", "the override ")


def _converted(e: BaseException, cls: type, message: str) -> BaseException:
    """An instance of ``cls`` with ``message`` and the attributes of ``e`` (file, key, line …)."""
    new = cls.__new__(cls)
    BaseException.__init__(new, message)
    new.__dict__.update(e.__dict__)
    return new


def converted(e: BaseException) -> BaseException:
    """The API's exception for the lower layer's ``e`` (``e`` itself when there is none)."""
    if isinstance(e, GranbenchError):
        return e
    if isinstance(e, _ExternalError):
        return _converted(e, ImportFileError, str(e))
    if isinstance(e, _CaseError):
        new = _converted(e, CaseError, python_words(str(e)))
        new.file, new.rule = python_words(e.file), python_words(e.rule)
        return new
    if isinstance(e, _IncompleteResultError):
        return _converted(e, IncompleteResultError, str(e))
    if isinstance(e, _ResultFormatError):
        return _converted(e, ResultError, str(e))
    if isinstance(e, _OutputError):
        return OutputError(e.path, e.why, e.option)
    return e


@contextlib.contextmanager
def translate():
    """Re-raise the lower layers' errors as the API's (:func:`converted`), chained to the original."""
    try:
        yield
    except (_CaseError, _ResultFormatError, _OutputError) as e:
        new = converted(e)
        if new is e:
            raise
        raise new from e
