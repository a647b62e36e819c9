"""Cooperative deadlines shared by every solver (the ``time_limit`` option).

A solver turns its ``time_limit`` (seconds, validated by
:func:`optnav._validate.time_limit_seconds`) into a :class:`Deadline` at the very start of the
call and checks it between units of work: chunks of candidates (brute), stages of the
dynamic programmes (the numba kernels run a few stages per call, see :func:`stage_chunk`),
blocks of labels (exact), iterations of the local solvers and bound evaluations
(continuous). Nothing is interrupted from outside (no signals): a check that finds the
deadline passed raises :class:`DeadlineReached`, which the solver catches and turns into a
``"bracketed"`` plan (the best verified plan so far) or a typed
:class:`~optnav.errors.TimeLimitError` when it has none.

The clock is :data:`clock` (``time.perf_counter``), looked up at each check so that tests can
replace it with a counter (expiry at the ``k``-th check, independent of the machine's speed).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import time
from collections.abc import Callable, Iterator

__all__ = ["CHUNK_WORK", "Deadline", "DeadlineReached", "ambient", "clock", "stage_chunk",
           "within"]

#: The clock every deadline reads, seconds (monkeypatched by the tests).
clock: Callable[[], float] = time.perf_counter

#: Inner-loop operations per compiled chunk: about 1e8 simple float operations a second on a
#: loaded core, so a chunk lasts some tens of milliseconds, far under one second.
CHUNK_WORK = 4_000_000


class DeadlineReached(Exception):
    """Internal: a cooperative check found the deadline passed (``where``: the stage)."""

    def __init__(self, where: str) -> None:
        self.where = where
        super().__init__(where)


class Deadline:
    """A ``time_limit`` turned into a point in time of :data:`clock`.

    Parameters
    ----------
    time_limit : float
        Seconds from now; ``inf`` for none.
    start : float, optional
        The clock reading the limit counts from (default: now).
    """

    def __init__(self, time_limit: float, start: float | None = None) -> None:
        self.limit = float(time_limit)
        self.start = clock() if start is None else float(start)
        self.at = self.start + self.limit if math.isfinite(self.limit) else math.inf

    @property
    def unlimited(self) -> bool:
        """True when there is no limit."""
        return not math.isfinite(self.at)

    def expired(self) -> bool:
        """Whether the deadline has passed (always False without a limit)."""
        return not self.unlimited and clock() > self.at

    def check(self, where: str) -> None:
        """Raise :class:`DeadlineReached` naming ``where`` once the deadline has passed."""
        if self.expired():
            raise DeadlineReached(where)

    def elapsed(self) -> float:
        """Seconds since :attr:`start`."""
        return clock() - self.start

    def remaining(self) -> float:
        """Seconds left (``inf`` without a limit, ``<= 0`` once passed)."""
        return math.inf if self.unlimited else self.at - clock()


def stage_chunk(work_per_stage: float, stages: int) -> int:
    """Stages per compiled call so that one call does about :data:`CHUNK_WORK` operations.

    Parameters
    ----------
    work_per_stage : float
        Inner-loop operations of one stage (e.g. levels x rates x multipliers).
    stages : int
        Stages in total.

    Returns
    -------
    int
        Between 1 and ``max(stages, 1)``.
    """
    per = max(1.0, float(work_per_stage))
    return int(max(1, min(max(stages, 1), CHUNK_WORK // per)))


#: The deadline of the solver call in progress, for kernels reached through code that passes
#: none (e.g. certificate modules calling the band DP); ``None`` outside a call.
_AMBIENT: contextvars.ContextVar[Deadline | None] = contextvars.ContextVar("optnav_deadline",
                                                                          default=None)


def ambient(deadline: Deadline | None = None) -> Deadline | None:
    """``deadline`` if given, else the deadline of the solver call in progress (or ``None``)."""
    return deadline if deadline is not None else _AMBIENT.get()


@contextlib.contextmanager
def within(deadline: Deadline) -> Iterator[Deadline]:
    """Make ``deadline`` the :func:`ambient` one for the duration of a ``with`` block."""
    token = _AMBIENT.set(deadline)
    try:
        yield deadline
    finally:
        _AMBIENT.reset(token)
