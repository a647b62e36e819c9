"""Compiled kernels without the import cost: numba is imported on a kernel's first call.

``import optnav`` must stay light, and numba alone takes about 0.15 s to import. Kernels are
therefore plain functions decorated with :func:`jit`: while numba is installed (the optional
extra ``fast``), the first call of any kernel of a module compiles every kernel of that module
with ``numba.njit(cache=True, nogil=True)`` and rebinds the module's names to the compiled
dispatchers, so kernels that call each other are compiled against each other. Without numba
the functions run as plain Python (same results, slower).
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["HAVE_NUMBA", "jit"]

#: Whether the optional numba extra is installed (checked without importing it).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None

F = TypeVar("F", bound=Callable[..., Any])

_PENDING: dict[str, list[Callable[..., Any]]] = {}
_COMPILED: dict[tuple[str, str], Callable[..., Any]] = {}


def _compile_module(module: str) -> None:
    import numba

    namespace = sys.modules[module].__dict__
    for fn in _PENDING.pop(module, []):
        dispatcher = numba.njit(cache=True, nogil=True)(fn)
        _COMPILED[(module, fn.__name__)] = dispatcher
        namespace[fn.__name__] = dispatcher  # kernels calling kernels see the compiled one


def jit(fn: F) -> F:
    """``fn`` compiled by numba on first use (all kernels of its module together), or ``fn``."""
    if not HAVE_NUMBA:
        return fn
    module, name = fn.__module__, fn.__name__
    _PENDING.setdefault(module, []).append(fn)

    @functools.wraps(fn)
    def call(*args: Any, **kwargs: Any) -> Any:
        dispatcher = _COMPILED.get((module, name))
        if dispatcher is None:
            _compile_module(module)
            dispatcher = _COMPILED[(module, name)]
        return dispatcher(*args, **kwargs)

    return call  # type: ignore[return-value]
