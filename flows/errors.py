"""The errors that :mod:`flows` raises for its own problems: one base, a few kinds.

The libraries raise their own base errors (``DomeError``, ``CalibrationError``, ``EncodeError``,
``PublishError``, ``FormatError``) and flows lets them through; what flows itself finds wrong —
a bad command-line option, a session folder a step cannot use, a batch with failed captures, a
Prefect API that does not answer — is a :class:`FlowsError`. The command line
(:mod:`flows.cli`) prints each of them as one line on stderr, exit code 2
(docs/architecture.md, "One base exception per package").

Hierarchy::

    FlowsError                 base of everything flows raises for its own problems
    ├── OptionError            a command-line option with a bad value: ``option`` names the flag
    ├── SettingError           a setting of the Python API with a bad value: ``field`` names it
    ├── InputFolderError       an input folder of a command that lacks what it must hold
    ├── StepError              a pipeline step that cannot run on the session folder as it is
    ├── BatchError             some captures of a batch (or a republication) failed
    ├── OperatorStoppedError   the operator answered "not ready" before the capture
    ├── DomeBusyError          another flow run holds the dome
    └── PrefectError           Prefect cannot be prepared, or its API does not answer

Examples
--------
>>> error = OptionError("--holdout", "must be an integer >= 2, got 1")
>>> error.option, str(error)
('--holdout', '--holdout: must be an integer >= 2, got 1')
>>> import pickle
>>> pickle.loads(pickle.dumps(error)).option
'--holdout'
>>> issubclass(BatchError, FlowsError), issubclass(FlowsError, ValueError)
(True, False)
"""

from __future__ import annotations

__all__ = [
    "BatchError",
    "DomeBusyError",
    "FlowsError",
    "InputFolderError",
    "OperatorStoppedError",
    "OptionError",
    "PrefectError",
    "SettingError",
    "StepError",
]


class FlowsError(Exception):
    """Base class of every error that :mod:`flows` raises for its own problems."""


class OptionError(FlowsError):
    """A command-line option with a value that cannot be used.

    Parameters
    ----------
    option : str
        The option as typed on the command line (``"--holdout"``, ``"-o"``).
    problem : str
        What is wrong with its value, without the option's name.

    Attributes
    ----------
    option, problem : str
        As given; ``str(error)`` is ``"<option>: <problem>"``.

    Examples
    --------
    >>> OptionError("--port", "must be in 0..65535, got 70000").problem
    'must be in 0..65535, got 70000'
    """

    def __init__(self, option: str, problem: str) -> None:
        super().__init__(f"{option}: {problem}")
        self.option = option
        self.problem = problem

    def __reduce__(self):
        return type(self), (self.option, self.problem)

    @classmethod
    def from_field(cls, error, option: str) -> OptionError:
        """The error of ``option`` for a library's :class:`encode.errors.OptionError`.

        A library's option error names its *field* (``holdout``) as data and starts its message
        with it; the command line knows which flag sets that field.

        Examples
        --------
        >>> from encode.errors import OptionError as FieldError
        >>> field = FieldError("planes", "planes: rbf takes a multiple of 3, got 7")
        >>> str(OptionError.from_field(field, "--planes"))
        '--planes: rbf takes a multiple of 3, got 7'
        """
        return cls(option, error.renamed("").lstrip(": "))


class SettingError(FlowsError, ValueError):
    """A setting of the Python API (a field of a settings object) with a value that cannot be used.

    ``str(error)`` is ``"<field>: <problem>"``; the command line shows ``problem`` under the flag
    that sets ``field``.

    Examples
    --------
    >>> error = SettingError("dask_workers", "must be an integer >= 1, got 0")
    >>> str(error), error.field
    ('dask_workers: must be an integer >= 1, got 0', 'dask_workers')
    """

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem

    def __reduce__(self):
        return type(self), (self.field, self.problem)


class InputFolderError(FlowsError):
    """An input folder of a command that is missing, or lacks the one file it must hold."""


class StepError(FlowsError):
    """A pipeline step that cannot run on a session folder as it stands.

    No developed frames, a ``lights.lp`` naming frames that do not exist, a dome profile that
    lacks an LED of the session, a capture left incomplete (run it again to resume).
    """


class BatchError(FlowsError):
    """Some captures of a batch pass (or of a republication) failed; the message names each."""


class OperatorStoppedError(FlowsError):
    """The operator answered that the session may not start (object not placed, spheres not checked)."""


class DomeBusyError(FlowsError):
    """Another flow run owns the dome and did not release it in time."""


class PrefectError(FlowsError):
    """Prefect cannot be prepared, or its API does not answer; the message says where to look."""
