"""The one dispatch: ``solve(problem, method=..., **options) -> Plan``.

Every solver is registered here under a method name with the family it belongs to
(``"discrete"``: the paper's class of piecewise-constant rates; ``"continuous"``: all admissible
profiles) and the options it accepts. The CLI, the simulation, the studies and the benchmarks
all go through :func:`solve`; nothing else compares method names.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import Any, Literal

from optnav.errors import InvalidParameterError
from optnav.plan import Plan
from optnav.problem import DistanceProblem

__all__ = ["METHODS", "Method", "method_family", "register_method", "solve"]

Family = Literal["discrete", "continuous"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Method:
    """A registered solver.

    Attributes
    ----------
    name : str
        The ``method=`` value.
    family : {"discrete", "continuous"}
        ``"discrete"`` solvers take the class ``(n_e, N_e)`` as options.
    solver : callable
        ``solver(problem, **options) -> Plan``.
    options : tuple of str
        Keyword options the solver accepts (unknown options are refused before any work).
    summary : str
        One line for help texts.
    verifies : bool
        Whether the solver re-checks its plan with :meth:`Plan.verify` before returning it (the
        built-in ones do); :func:`solve` verifies the plans of the others, so every plan it
        returns is checked exactly once.
    """

    name: str
    family: Family
    solver: Callable[..., Plan]
    options: tuple[str, ...]
    summary: str
    verifies: bool = False


#: Registered methods, in registration order: name -> :class:`Method`.
METHODS: dict[str, Method] = {}


def register_method(
    name: str,
    family: Family,
    solver: Callable[..., Plan],
    *,
    options: tuple[str, ...] | None = None,
    summary: str = "",
    verifies: bool = False,
) -> Method:
    """Register ``solver`` under ``name``; its keyword parameters become its options.

    Parameters
    ----------
    name : str
    family : {"discrete", "continuous"}
    solver : callable
        ``solver(problem, **options) -> Plan``.
    options : tuple of str, optional
        The keyword options it accepts; by default every parameter after the first.
    summary : str, optional
    verifies : bool, default False
        True when ``solver`` verifies its plans itself; otherwise :func:`solve` does.

    Returns
    -------
    Method
    """
    if family not in ("discrete", "continuous"):
        raise InvalidParameterError("family", family, "must be 'discrete' or 'continuous'")
    if options is None:
        options = tuple(list(inspect.signature(solver).parameters)[1:])
    entry = Method(name=name, family=family, solver=solver, options=options, summary=summary,
                   verifies=verifies)
    METHODS[name] = entry
    return entry


def _lookup(method: Any) -> Method:
    """The registered :class:`Method` of a name, or an error listing every name."""
    entry = METHODS.get(method) if isinstance(method, str) else None
    if entry is None:
        raise InvalidParameterError("method", method, f"must be one of {sorted(METHODS)}")
    return entry


def method_family(method: str) -> Family:
    """``"discrete"`` or ``"continuous"`` for a registered method name.

    Raises
    ------
    InvalidParameterError
        For an unknown method (the message lists every registered one).
    """
    return _lookup(method).family


def solve(problem: DistanceProblem, method: str = "continuous", **options: Any) -> Plan:
    """Plan one window with any registered method.

    Parameters
    ----------
    problem : DistanceProblem
    method : str, default "continuous"
        A key of :data:`METHODS`: ``"continuous"`` (global optimum over all admissible
        ``D(t)``, certified), ``"exact"`` (optimum of the discrete class without complete
        search) or ``"brute"`` (the paper's complete enumeration).
    **options
        The method's options, e.g. ``n_e``, ``N_e``, ``time_limit`` for the discrete methods,
        ``tol``, ``backend``, ``start`` for ``"continuous"``.

    Returns
    -------
    Plan
        The same :class:`~optnav.plan.Plan` whatever the method, checked once by the
        independent evaluator (:meth:`~optnav.plan.Plan.verify`).

    Raises
    ------
    InvalidParameterError
        For an unknown method (listing every registered one) or an option the method does
        not accept (listing those it does).
    ScaleError
        When double precision cannot resolve one rate step ``h*delta`` against the distances
        (:meth:`~optnav.problem.DistanceProblem.check_scale`).
    """
    if not isinstance(problem, DistanceProblem):
        raise InvalidParameterError("problem", problem, "must be a DistanceProblem")
    entry = _lookup(method)
    problem.check_scale()  # ScaleError before any work (docs/guide/numerics.md)
    for key in options:
        if key not in entry.options:
            raise InvalidParameterError(
                key, options[key], f"is not an option of method {method!r}",
                context=f"options: {list(entry.options)}",
            )
    plan = entry.solver(problem, **options)
    if not entry.verifies:
        plan.verify()
    return plan
