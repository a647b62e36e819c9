"""The optnav exception family.

Every error optnav raises on purpose derives from :class:`OptnavError`, so a caller can catch
them all at once; each also derives from the builtin it refines (``ValueError`` for bad input,
``ImportError`` for a missing optional dependency) so that generic handlers keep working.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "InfeasibleError",
    "InvalidParameterError",
    "MissingDependencyError",
    "OptnavError",
    "ProblemTooLargeError",
    "ScaleError",
    "SolverError",
    "TimeLimitError",
    "VerificationError",
]


class OptnavError(Exception):
    """Base class of every error raised on purpose by optnav."""


class InvalidParameterError(OptnavError, ValueError):
    """A parameter has an invalid value.

    Parameters
    ----------
    parameter : str
        Name of the offending parameter, as the user spelled it.
    value : Any
        The value that was rejected.
    reason : str
        What is wrong, e.g. ``"must be > 0"``.
    context : str, optional
        Other values the reason refers to, e.g. ``"D2=110.0"``.
    """

    def __init__(self, parameter: str, value: Any, reason: str, *, context: str = "") -> None:
        self.parameter = parameter
        self.value = value
        self.reason = reason
        shown = value if not isinstance(value, float) else float(value)
        msg = f"{_short(parameter)} {reason}, got {_short(parameter)}={_short(repr(shown))}"
        super().__init__(msg + (f", {_short(context)}" if context else ""))


#: Longest echo of a user value in a message (a 200 KB table must not fill a terminal).
MAX_ECHO = 200


def _short(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` cut to ``limit`` characters, saying how much was left out."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[: limit - 40]}... [{len(text) - limit + 40} more characters]"


def _approx(count: int | float) -> str:
    """``f"{count:.4g}"``, also for integers too large for a float (``(2n_e+1)**N_e`` can be)."""
    if isinstance(count, float) and math.isinf(count):
        return "more than 1e+300"
    try:
        return f"{count:.4g}"
    except OverflowError:
        exponent = math.log10(count)  # exact enough for ints of any size
        whole = math.floor(exponent)
        return f"{10 ** (exponent - whole):.3f}e+{whole}"


class ProblemTooLargeError(OptnavError, ValueError):
    """A requested computation exceeds a size limit the caller can raise.

    Parameters
    ----------
    what : str
        What was counted (e.g. ``"candidate profiles"``).
    count : float
        How many the request needs (may be an estimate for astronomically large counts).
    limit : float
        The current limit.
    hint : str
        How to raise the limit or what to use instead.
    """

    def __init__(self, what: str, count: float, limit: float, hint: str = "") -> None:
        self.what = what
        self.count = count
        self.limit = limit
        msg = f"{_approx(count)} {what} exceed the limit of {_approx(limit)}"
        super().__init__(msg + (f"; {hint}" if hint else ""))


class InfeasibleError(OptnavError):
    """No admissible profile satisfies the risk budget.

    Parameters
    ----------
    eps : float
        The budget that was asked for.
    min_risk : float
        The smallest risk integral achievable in the searched class; any ``eps >= min_risk``
        is feasible.
    where : str
        The class that was searched (e.g. ``"rate profiles with n_e=5, N_e=5"``).
    """

    def __init__(self, eps: float, min_risk: float, where: str = "the admissible class") -> None:
        self.eps = eps
        self.min_risk = min_risk
        super().__init__(
            f"risk budget eps={eps:.10g} is infeasible in {where}: the smallest achievable "
            f"risk is {min_risk:.17g}; choose eps >= {_round_up(min_risk)}"
        )


def _round_up(x: float, digits: int = 10) -> str:
    """``x`` printed with ``digits`` significant digits, rounded up (the printed budget is
    then itself feasible; the exact value is in the message and in ``min_risk``)."""
    if not math.isfinite(x) or x == 0.0:
        return f"{x:.{digits}g}"
    text = f"{x:.{digits}g}"
    if float(text) >= x:
        return text
    exp = math.floor(math.log10(abs(x))) - (digits - 1)
    step = 10.0 ** exp
    up = math.ceil(x / step) * step
    text = f"{up:.{digits}g}"
    while float(text) < x:  # guard the decimal rounding of the product
        up += step
        text = f"{up:.{digits}g}"
    return text


class SolverError(OptnavError):
    """A numerical backend failed or returned an unusable status.

    Parameters
    ----------
    backend : str
        The backend that failed (e.g. ``"clarabel"``).
    status : str
        The status it reported.
    detail : str
        Anything else worth knowing.
    """

    def __init__(self, backend: str, status: str, detail: str = "") -> None:
        self.backend = backend
        self.status = status
        msg = f"backend {backend!r} failed with status {status!r}"
        super().__init__(msg + (f": {detail}" if detail else ""))


class TimeLimitError(OptnavError):
    """A solver reached its ``time_limit`` before it had any admissible plan to return.

    When a plan exists at the deadline the solver returns it with status ``"bracketed"``
    instead; this error means there was none.

    Parameters
    ----------
    method : str
        The solver that ran out of time (e.g. ``"exact"``).
    time_limit : float
        The limit, seconds.
    elapsed : float
        Seconds actually spent.
    detail : str
        What had been reached (e.g. how many stages of a search).
    """

    def __init__(self, method: str, time_limit: float, elapsed: float, detail: str = "") -> None:
        self.method = method
        self.time_limit = time_limit
        self.elapsed = elapsed
        msg = (f"{method} reached its time_limit={time_limit:.4g} s after {elapsed:.4g} s "
               "with no admissible plan yet; raise time_limit")
        super().__init__(msg + (f" ({detail})" if detail else ""))


class ScaleError(InvalidParameterError):
    """A problem's dimensionless ratios lie outside the range the solvers handle reliably.

    Raised instead of a wrong answer when, e.g., the reachable range ``h*T`` is so small against
    the distances that double precision cannot resolve one rate step. ``parameter``, ``value``
    and ``reason`` name the ratio and its limit, as for :class:`InvalidParameterError`.
    """


class VerificationError(OptnavError):
    """A solver's answer failed the independent evaluator's re-check."""


class MissingDependencyError(OptnavError, ImportError):
    """An optional dependency is not installed.

    Parameters
    ----------
    package : str
        The import name that is missing.
    extra : str
        The optnav extra that provides it (``pip install 'optnav[extra]'``).
    """

    def __init__(self, package: str, extra: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"optional dependency {package!r} is not installed; "
            f"install it with: pip install 'optnav[{extra}]'"
        )
