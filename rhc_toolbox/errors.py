"""Exceptions with a fixed meaning for users of the toolbox."""

from __future__ import annotations


class ScenarioError(ValueError):
    """Invalid scenario input, raised at load time before any solver is built.

    Parameters
    ----------
    field
        Dotted path of the offending field, e.g. ``"controller.horizon"``.
    message
        What is wrong and what is allowed.
    related
        The other fields (names in the same table) that a failed check across fields
        involves, e.g. ``("particles",)`` for ``candidates ≥ particles``; empty for a
        check of ``field``'s value alone. The loader uses it to tell another backend's
        constraint on keys the chosen one does not read from an invalid value.
    """

    def __init__(self, field: str, message: str, related: tuple[str, ...] = ()) -> None:
        self.field = field
        self.message = message
        self.related = related
        super().__init__(f"{field}: {message}" if field else message)

    def within(self, prefix: str) -> ScenarioError:
        """Return the same error with ``prefix`` prepended to the field path."""
        field = f"{prefix}.{self.field}" if self.field else prefix
        return ScenarioError(field, self.message, self.related)


class FieldExtentError(ScenarioError):
    """A vehicle left a gridded current field whose ``edge`` policy is ``"error"``.

    Raised during a run (not at load time); the message names the vehicle, its
    position and time, and the grid's extent. The CLI reports it as one line, exit 2.
    """


class StabilityWarning(UserWarning):
    """The gains, weights or bounds of a scenario break a stability condition of Section 3.1.

    Issued by :func:`rhc_toolbox.stability.gains.warn_if_violated`; the message names the
    failing conditions and their equations (Eq. 21, 24, 25).
    """


class Terminated(KeyboardInterrupt):
    """SIGTERM, taken like Ctrl-C (issue 34): the command line turns the signal into this
    :class:`KeyboardInterrupt`, so every clean-up written for an interrupt runs (a study's
    pool workers ended and joined, staging folders removed, finished runs kept); the exit
    code is 143, as shells report SIGTERM."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: the runs finished so far are kept for ``--resume``.

    Raised by :func:`rhc_toolbox.experiments.study.run_study` in place of the
    :class:`KeyboardInterrupt` (of which it is a subclass, so code that catches that
    still does). The CLI reports it as one line naming the count and the folder, exit 130.

    Parameters
    ----------
    root
        The study folder.
    kept
        The done runs of the study in ``root`` (earlier invocations' included), which
        ``--resume`` skips.
    terminated
        It was SIGTERM (:class:`Terminated`), not Ctrl-C.
    """

    def __init__(self, root: str, kept: int, terminated: bool = False) -> None:
        self.root = root
        self.kept = kept
        self.terminated = terminated
        super().__init__(
            f"{kept} run{'' if kept == 1 else 's'} kept in {root}; continue with --resume"
        )


class SummaryWarning(UserWarning):
    """A file that looks like a run summary could not be read or is not one: skipped.

    Issued by :func:`rhc_toolbox.experiments.report.load_summaries`, one per file; the
    message names the file and what is wrong with it (truncated JSON, missing keys).
    """
