"""Cases of the wide fuzz (issue 12): every scale, every model kind, unit-changed copies.

A case is plain data (JSON-able): the problem's fields, a reception and a risk spec, the
discrete class and, for a unit-changed copy, the change applied. :func:`wide_case` draws case
``index`` of campaign ``seed`` from its own generator (``default_rng([seed, index])``), so any
case can be redrawn alone (a journal resumes, a reproducer is ``wide_case(seed, index)``).

Ranges (issue 12): ``h`` in [1e-12, 1e2], distances in [1e-3, 1e10], ``T`` in [1e-3, 1e7],
``N`` in [1, 1e5] (most cases small: 90 % up to 100, 8 % up to 1e4, 2 % up to 1e5), every kind
:func:`optnav.model_from_dict` knows (reception ``reciprocal``, ``exponential``, ``acoustic``
presets, ``table``; risk ``reciprocal``, ``table``) and callables with declared breakpoints
(a logistic, a ramp with two kinks, a step with a jump; a capped reciprocal risk). A side
generator turns half of the callable logistics into ``LogisticReception`` (``logistic_model``)
and a third of the reciprocal risks into ``PowerRisk`` (``power``, exponent 1.5-3), so every
registered kind is drawn while the main stream stays that of the earlier campaigns.

Unit copies (:data:`UNIT_CHANGES`): lengths times 1e3 or 1e-3, times times 3600, and both. The
models are the same physical model in the new units (length parameters scaled; an acoustic
model, whose physics is in metres, wrapped as ``P'(d) = P(d / m)`` with its breakpoints
scaled); ``h`` becomes ``h m / s`` and ``eps`` becomes ``eps s`` (``C`` keeps its values, so
its integral over time scales with the time unit).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import optnav
from optnav._types import FloatArray

#: Issue 12's ranges: (low, high) of h (length/time), distances (length), T (time), N.
H_RANGE = (1e-12, 1e2)
DIST_RANGE = (1e-3, 1e10)
T_RANGE = (1e-3, 1e7)
N_MAX = 100_000
#: The reception kinds drawn (``optnav.model_from_dict`` kinds, then the callables).
RECEPTION_KINDS = ("reciprocal", "exponential", "acoustic", "table", "logistic", "ramp", "step")
#: The risk kinds drawn (``optnav.model_from_dict`` kinds, then a callable with a breakpoint).
RISK_KINDS = ("reciprocal", "table", "capped")
#: Kinds the side generator substitutes for some draws of the kinds above.
VARIANT_KINDS = {"reception": ("logistic_model",), "risk": ("power",)}
ACOUSTIC_PRESETS = ("short-range-hf", "medium-range-telemetry", "long-range-lf")
#: Unit changes of a copy: (label, length factor m, time factor s); new = old * factor.
UNIT_CHANGES: tuple[tuple[str, float, float], ...] = (
    ("len*1e3", 1e3, 1.0),
    ("len*1e-3", 1e-3, 1.0),
    ("time*3600", 1.0, 3600.0),
    ("len*1e3,time*3600", 1e3, 3600.0),
)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(10 ** rng.uniform(math.log10(lo), math.log10(hi)))


def _draw_N(rng: np.random.Generator) -> int:
    """Mostly small: 90 % in [1, 100], 8 % in [100, 1e4], 2 % in [1e4, 1e5] (log-uniform)."""
    u = rng.random()
    lo, hi = (1.0, 100.0) if u < 0.9 else (100.0, 1e4) if u < 0.98 else (1e4, float(N_MAX))
    return int(min(N_MAX, max(1, round(_log_uniform(rng, lo, hi)))))


def _reception(rng: np.random.Generator, kind: str, L: float, D1: float, span: float) -> dict[str, Any]:
    """A reception spec of ``kind`` at length scale ``L`` over distances up to ``span``."""
    if kind == "reciprocal":
        # P = 1/(offset + d) is a probability only for offset >= 1 (length units): not scale-free
        return {"kind": kind, "offset": max(1.0, L * float(rng.uniform(0.01, 0.5)))}
    if kind == "exponential":
        return {"kind": kind, "p0": float(rng.uniform(0.2, 1.0)), "length": L * float(rng.uniform(0.1, 5))}
    if kind == "acoustic":
        return {"kind": kind, "preset": str(rng.choice(ACOUSTIC_PRESETS)),
                "nominal_range": float(rng.uniform(D1, span))}
    if kind == "table":
        xs = np.sort(rng.uniform(0.0, span, int(rng.integers(2, 12))))
        xs = np.unique(xs)
        mid, width = rng.uniform(D1, span), L * rng.uniform(0.05, 1.0)
        ys = np.clip(1.0 / (1.0 + np.exp(np.clip((xs - mid) / width, -700, 700)))
                     + rng.normal(0, 0.05, xs.size), 0.0, 1.0)
        return {"kind": kind, "distance": xs.tolist(), "value": ys.tolist()}
    if kind == "logistic":
        return {"kind": kind, "mid": float(rng.uniform(D1, span)), "width": L * float(rng.uniform(0.05, 1.0))}
    a = float(rng.uniform(D1 * 0.5, span))
    b = a + L * float(rng.uniform(0.05, 2.0))
    hi, lo = float(rng.uniform(0.5, 1.0)), float(rng.uniform(0.0, 0.3))
    if kind == "ramp":
        return {"kind": kind, "a": a, "b": b, "hi": hi, "lo": lo}
    return {"kind": "step", "at": a, "hi": hi, "lo": lo}


def _risk(rng: np.random.Generator, kind: str, scale: float, D2: float) -> dict[str, Any]:
    if kind == "reciprocal":
        return {"kind": kind, "scale": scale}
    if kind == "table":
        xs = np.unique(np.sort(rng.uniform(0.0, D2 * 1.2, int(rng.integers(2, 8)))))
        return {"kind": kind, "distance": xs.tolist(), "value": (scale / (scale + xs)).tolist()}
    return {"kind": "capped", "scale": scale, "at": float(rng.uniform(0.1, 1.5)) * D2}


def _model_variants(seed: int, index: int, reception: dict[str, Any], risk: dict[str, Any],
                    L: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """Registered model kinds that share a draw with an older kind: half of the callable
    logistic receptions become ``LogisticReception`` and a third of the reciprocal risks a
    ``PowerRisk``. A side generator decides, so the main stream (and every other field of a
    case) is the same as before these kinds existed."""
    side = np.random.default_rng([seed, index, 1])
    if reception["kind"] == "logistic" and side.random() < 0.5:
        reception = {"kind": "logistic_model", "midpoint": reception["mid"],
                     "width": reception["width"], "p0": float(side.uniform(0.2, 1.0))}
    if risk["kind"] == "reciprocal" and side.random() < 1.0 / 3.0:
        power = float(side.uniform(1.5, 3.0))
        risk = {"kind": "power", "scale": risk["scale"] * L ** (power - 1.0), "power": power}
    return reception, risk


def _risk_at(spec: dict[str, Any], d: float) -> float:
    """Roughly the risk rate of ``spec`` at ``d`` (for drawing a budget)."""
    if spec["kind"] == "table":
        return float(np.interp(d, spec["distance"], spec["value"]))
    if spec["kind"] == "capped":
        return float(spec["scale"]) / max(d, spec["at"])
    if spec["kind"] == "power":
        return float(spec["scale"]) / d ** float(spec["power"])
    return float(spec["scale"]) / d


def wide_case(seed: int, index: int, *, invalid_rate: float = 0.0) -> dict[str, Any]:
    """Case ``index`` of the wide campaign ``seed`` (plain data; see the module docstring).

    Parameters
    ----------
    seed, index : int
        The case's generator is ``numpy.random.default_rng([seed, index])``.
    invalid_rate : float
        Probability of one mutation from ``benchmarks.fuzz.mutate`` (the wide campaign: 0).

    Returns
    -------
    dict
        ``fields`` (d0, D1, D2 in length units; T in time units; h; eps; N), ``reception``,
        ``risk`` (specs), ``n_e``, ``N_e``, ``method`` (None), ``mutation`` (None or what broke),
        ``units`` (the unit change: label, m, s; ``None`` for the base case), ``seed``, ``index``.
    """
    rng = np.random.default_rng([seed, index])
    lo, hi = DIST_RANGE
    L = _log_uniform(rng, lo, hi)
    D1 = max(lo, L * float(rng.uniform(0.05, 1.0)))
    D2 = min(D1 + L * float(rng.uniform(0.2, 5.0)), hi)
    if not D2 > D1:  # D1 at the top of the range
        D1 = D2 * 0.5
    T = _log_uniform(rng, *T_RANGE)
    h = _log_uniform(rng, *H_RANGE)
    N = _draw_N(rng)
    d0 = D1 if rng.random() < 0.1 else min(D1 + float(rng.uniform(0.0, 1.2)) * (D2 - D1), hi)
    scale = L * float(rng.uniform(0.2, 3.0))
    span = D2 + min(h * T, 10 * L) + L
    kind = RECEPTION_KINDS[int(rng.integers(len(RECEPTION_KINDS)))]
    reception = _reception(rng, kind, L, D1, span)
    risk_kind = RISK_KINDS[int(rng.choice(len(RISK_KINDS), p=[0.6, 0.2, 0.2]))]
    risk = _risk(rng, risk_kind, scale, D2)
    reception, risk = _model_variants(seed, index, reception, risk, L)
    eps = float(T * _risk_at(risk, max(d0, D1)) * 10 ** rng.uniform(-1.5, 1.0))
    case: dict[str, Any] = {
        "fields": dict(d0=d0, T=T, N=N, D1=D1, D2=D2, h=h, eps=eps),
        "reception": reception, "risk": risk,
        "n_e": int(rng.integers(1, 5)), "N_e": int(rng.integers(1, 5)),
        "method": None, "mutation": None, "units": None, "seed": seed, "index": index,
    }
    if rng.random() < 0.05:  # a larger class: exact's ground (brute refuses most of them)
        case["n_e"], case["N_e"] = int(rng.integers(5, 11)), int(rng.integers(5, 11))
    if rng.random() < invalid_rate:
        from benchmarks.fuzz import mutate

        mutate(case, rng)
    return case


def random_wide_case(rng: np.random.Generator, invalid_rate: float = 0.0) -> dict[str, Any]:
    """A wide case from ``rng`` (draws the case's own seed from it; see :func:`wide_case`)."""
    return wide_case(int(rng.integers(2**31)), int(rng.integers(2**31)), invalid_rate=invalid_rate)


# -- unit copies --------------------------------------------------------------------------------
_LENGTH_KEYS = {"reciprocal": ("scale",), "exponential": ("length",), "logistic": ("mid", "width"),
                "ramp": ("a", "b"), "step": ("at",), "capped": ("scale", "at")}


def scaled_spec(spec: dict[str, Any], m: float, role: str = "risk") -> dict[str, Any]:
    """``spec`` in a length unit ``m`` times smaller: the same physical model of ``d' = m d``.

    Length parameters are scaled where the formula is scale-free; a reciprocal reception
    ``1/(offset + d)`` (not scale-free) and an acoustic model are wrapped instead.
    """
    if m == 1.0:
        return dict(spec)
    kind = spec["kind"]
    if role == "reception" and kind == "reciprocal":
        return {"kind": "scaled", "base": dict(spec), "factor": m}
    if kind == "table":
        return {**spec, "distance": [m * x for x in spec["distance"]]}
    if kind == "power":  # scale / d**p = (scale m**p) / (m d)**p
        return {**spec, "scale": spec["scale"] * m ** spec["power"]}
    if kind == "logistic_model":
        return {**spec, "midpoint": m * spec["midpoint"], "width": m * spec["width"]}
    if kind in _LENGTH_KEYS:
        return {**spec, **{k: m * spec[k] for k in _LENGTH_KEYS[kind] if k in spec}}
    if kind == "scaled":
        return {**spec, "factor": spec["factor"] * m}
    return {"kind": "scaled", "base": dict(spec), "factor": m}


def unit_copy(case: dict[str, Any], label: str, m: float, s: float) -> dict[str, Any]:
    """``case`` with lengths times ``m`` and times times ``s`` (the same physical problem)."""
    f = dict(case["fields"])
    for k in ("d0", "D1", "D2"):
        f[k] = f[k] * m
    f["T"], f["h"], f["eps"] = f["T"] * s, f["h"] * m / s, f["eps"] * s
    return {**case, "fields": f, "reception": scaled_spec(case["reception"], m, "reception"),
            "risk": scaled_spec(case["risk"], m, "risk"), "units": {"label": label, "m": m, "s": s}}


# -- models from specs --------------------------------------------------------------------------
def _logistic(mid: float, width: float) -> Any:
    def p(d: FloatArray) -> FloatArray:
        return 1.0 / (1.0 + np.exp(np.clip((np.asarray(d) - mid) / width, -700, 700)))

    return p


def _ramp(a: float, b: float, hi: float, lo: float) -> Any:
    def p(d: FloatArray) -> FloatArray:
        return lo + (hi - lo) * np.clip((b - np.asarray(d)) / (b - a), 0.0, 1.0)

    return p


def _step(at: float, hi: float, lo: float) -> Any:
    def p(d: FloatArray) -> FloatArray:
        return np.where(np.asarray(d) < at, hi, lo)

    return p


def _capped(scale: float, at: float) -> Any:
    def c(d: FloatArray) -> FloatArray:
        return scale / np.maximum(np.asarray(d, dtype=float), at)

    return c


def _scaled(base: Any, factor: float) -> Any:
    def f(d: FloatArray) -> FloatArray:
        return np.asarray(base(np.asarray(d) / factor))

    return f


def build_wide_model(role: str, spec: dict[str, Any]) -> Any:
    """A model from a wide spec: callables and unit wrappers here, the rest by ``model_from_dict``.

    Returns
    -------
    optnav.models.Model
        A reception model (``role="reception"``) or a risk model (``role="risk"``); distances in
        the case's length unit.
    """
    kind = spec["kind"]
    cls = optnav.CallableReception if role == "reception" else optnav.CallableRisk
    if kind == "logistic":
        return cls(_logistic(spec["mid"], spec["width"]), name="logistic")
    if kind == "logistic_model":
        return optnav.model_from_dict(role, {**spec, "kind": "logistic"})
    if kind == "ramp":
        return cls(_ramp(spec["a"], spec["b"], spec["hi"], spec["lo"]), name="ramp",
                   breakpoints=[spec["a"], spec["b"]])
    if kind == "step":
        return cls(_step(spec["at"], spec["hi"], spec["lo"]), name="step", breakpoints=[spec["at"]])
    if kind == "capped":
        return cls(_capped(spec["scale"], spec["at"]), name="capped", breakpoints=[spec["at"]])
    if kind == "scaled":
        base = build_wide_model(role, spec["base"])
        m = float(spec["factor"])
        deriv = base.derivative
        return cls(_scaled(base, m), derivative=lambda d: np.asarray(deriv(np.asarray(d) / m)) / m,
                   convex=base.convex, concave=base.concave, name=f"{base!r} in units x{m:g}",
                   breakpoints=[m * b for b in base.breakpoints() if m * b > 0] or None)
    if kind in ("increasing", "above_one", "nan"):
        from benchmarks.fuzz import build_model

        return build_model(role, spec)
    return optnav.model_from_dict(role, spec)


def build_problem(case: dict[str, Any]) -> optnav.DistanceProblem:
    """The case's problem through the data path (``DistanceProblem.from_dict``)."""
    fields = dict(case["fields"])
    fields["reception"] = build_wide_model("reception", case["reception"])
    fields["risk"] = build_wide_model("risk", case["risk"])
    return optnav.DistanceProblem.from_dict(fields)


def reproducer(case: dict[str, Any], method: str, options: dict[str, Any]) -> str:
    """One line of Python that rebuilds ``case`` and calls ``method`` on it."""
    opts = "".join(f", {k}={v!r}" for k, v in options.items())
    units = case.get("units")
    if case.get("seed") is not None and case.get("mutation") is None:
        src = f"wide_case({case['seed']}, {case['index']})"
        if units is not None:
            src = f"unit_copy({src}, {units['label']!r}, {units['m']!r}, {units['s']!r})"
        src = f"build_problem({src})"
    else:
        src = f"build_problem({_short(case)!r})"
    return ("from benchmarks.fuzz_wide_cases import build_problem, unit_copy, wide_case; import optnav; "
            f"optnav.solve({src}, method={method!r}{opts})")


def _short(case: dict[str, Any]) -> dict[str, Any]:
    return {k: case[k] for k in ("fields", "reception", "risk")}
