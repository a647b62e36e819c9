"""The contract every bad-input test checks: a typed optnav error that names the parameter."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from optnav.errors import InvalidParameterError, OptnavError

NAN, INF = float("nan"), float("inf")

#: ``(id, call, exception type, text the message must contain)``.
Row = tuple[str, Callable[[], Any], type[BaseException], str]


def assert_typed_error(call: Callable[[], Any], exc: type[BaseException], match: str) -> None:
    """``call()`` raises ``exc``, an :class:`OptnavError` whose message contains ``match``."""
    try:
        call()
    except exc as err:
        assert isinstance(err, OptnavError), f"{type(err).__name__} is not an OptnavError"
        assert match in str(err), f"{match!r} not in {str(err)!r}"
        if isinstance(err, InvalidParameterError):
            assert err.parameter, "the error must name the parameter"
        return
    except BaseException as err:  # any other exception type is a failure of the contract
        pytest.fail(f"raised untyped {type(err).__name__}: {err}")
    pytest.fail("no error raised")
