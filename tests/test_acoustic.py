"""The physical acoustic reception model: published values, shape, derivative, presets, TOML."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

import optnav
import optnav.io
from optnav.errors import InvalidParameterError
from optnav.models.acoustic import (
    PRESETS,
    AcousticReception,
    ambient_noise_db,
    bit_error_rate,
    thorp_absorption_db_per_km,
    transmission_loss_db,
)


# -- published values --------------------------------------------------------------------------
def test_thorp_at_10_khz_is_about_1_2_db_per_km():
    # Stojanovic 2007 eq. (3) at 10 kHz: 0.10891 + 1.04762 + 0.0275 + 0.003 = 1.18703 dB/km.
    assert thorp_absorption_db_per_km(10.0) == pytest.approx(1.18703, abs=1e-5)
    assert abs(thorp_absorption_db_per_km(10.0) - 1.2) < 0.05


@pytest.mark.parametrize(
    "f_khz, expected",
    [
        (1.0, 0.0690041),  # ~0.07 dB/km at 1 kHz (boric-acid relaxation region)
        (25.0, 6.104805),  # 0.109824 + 5.820106 + 0.171875 + 0.003
        (63.0, 22.847),  # 0.109972 + 21.642707 + 1.091475 + 0.003
    ],
)
def test_thorp_reference_values(f_khz, expected):
    assert thorp_absorption_db_per_km(f_khz) == pytest.approx(expected, rel=1e-3)


def test_transmission_loss_practical_spreading():
    # 1 km at 10 kHz: 15*log10(1000) = 45 dB spreading + 1.187 dB absorption.
    assert transmission_loss_db(1000.0, 10.0) == pytest.approx(46.18703, abs=1e-5)
    assert transmission_loss_db(1000.0, 10.0, spreading=2.0) == pytest.approx(61.18703, abs=1e-5)


def test_ambient_noise_reference_value_and_trends():
    # 10 kHz, s = 0.5, w = 0: turbulence -13, shipping 5.922, wind 29.320, thermal 5 dB -> 29.355 dB.
    assert ambient_noise_db(10.0, 0.5, 0.0) == pytest.approx(29.3547, abs=1e-3)
    f = np.geomspace(0.01, 1000.0, 200)
    assert np.all(ambient_noise_db(f, 1.0, 0.0) >= ambient_noise_db(f, 0.0, 0.0))
    assert np.all(ambient_noise_db(f, 0.5, 10.0) >= ambient_noise_db(f, 0.5, 0.0))
    # At 1 MHz thermal noise (-15 + 20 log f = 45 dB) dominates.
    assert ambient_noise_db(1000.0, 0.5, 0.0) == pytest.approx(45.0, abs=0.3)
    # At 10 Hz turbulence (17 - 30 log f = 47 dB) dominates.
    assert ambient_noise_db(0.01, 0.0, 0.0) == pytest.approx(77.0, abs=0.5)


def test_bit_error_rate_textbook_points():
    # BPSK reaches 1e-5 at Eb/N0 = 9.6 dB; non-coherent BFSK needs about 13.4 dB.
    assert bit_error_rate(10**0.96, "bpsk") == pytest.approx(1e-5, rel=0.05)
    assert bit_error_rate(10**1.34, "bfsk") == pytest.approx(0.5 * math.exp(-0.5 * 10**1.34))
    assert 5e-6 < float(bit_error_rate(10**1.34, "bfsk")) < 1.5e-5
    assert bit_error_rate(0.0, "bpsk") == pytest.approx(0.5)
    assert bit_error_rate(0.0, "bfsk") == pytest.approx(0.5)
    with pytest.raises(InvalidParameterError, match="modulation"):
        bit_error_rate(1.0, "qam")


# -- the model --------------------------------------------------------------------------------
MODELS = [
    AcousticReception(),
    AcousticReception(modulation="bfsk", bit_rate_bps=200.0, packet_bits=64),
    AcousticReception(band_method="band", frequency_khz=12.0, bandwidth_khz=8.0),
    *(AcousticReception.preset(name) for name in PRESETS),
    AcousticReception.preset("short-range-hf", nominal_range=60.0),
]


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_model_is_a_nonincreasing_probability(model):
    d = np.geomspace(1.0, 3e4, 4000)
    p = model(d)
    assert np.all((p >= 0) & (p <= 1))
    assert np.all(np.diff(p) <= 1e-15)
    model.check(1.0, 3e4)


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_exact_derivative_matches_finite_differences(model):
    r50 = model.range_at(0.5)
    d = np.linspace(0.5 * r50, 1.5 * r50, 301)
    h = 1e-4 * r50
    fd = (model(d + h) - model(d - h)) / (2 * h)
    exact = model.derivative(d)
    scale = np.max(np.abs(fd))
    assert scale > 0
    np.testing.assert_allclose(exact, fd, atol=1e-5 * scale)
    assert np.all(exact <= 0)


@pytest.mark.parametrize("model", MODELS[:4], ids=repr)
def test_s_shape_is_neither_convex_nor_concave(model):
    assert model.convex is None and model.concave is None
    r50 = model.range_at(0.5)
    d = np.linspace(0.2 * r50, 2.0 * r50, 2001)
    second = np.diff(model(d), 2)
    assert second.min() < 0 < second.max()  # concave shoulder, convex tail


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_reach_half_at_their_nominal_range(name):
    m = AcousticReception.preset(name)
    nominal = PRESETS[name]["nominal_range"]
    assert m.range_at(0.5) == pytest.approx(nominal, rel=1e-9)
    assert float(m(nominal)) == pytest.approx(0.5, abs=1e-9)
    assert m.range_at(0.9) < nominal < m.range_at(0.1)
    # to_dict records the calibrated margin, so the round trip reproduces the curve.
    again = optnav.model_from_dict("reception", m.to_dict())
    assert again == m
    np.testing.assert_allclose(again(np.linspace(10, 2 * nominal, 50)), m(np.linspace(10, 2 * nominal, 50)))


def test_required_snr_inverts_the_packet_success():
    m = AcousticReception(packet_bits=128)
    for p in (0.01, 0.5, 0.99):
        d = m.range_at(p)
        assert float(m(d)) == pytest.approx(p, rel=1e-8)
        assert float(m.snr_db(d)) == pytest.approx(m.required_snr_db(p), abs=1e-8)


def test_band_method_close_to_narrowband_for_a_narrow_band():
    narrow = AcousticReception(frequency_khz=25.0, bandwidth_khz=0.5)
    band = AcousticReception(frequency_khz=25.0, bandwidth_khz=0.5, band_method="band")
    d = np.linspace(100, 2000, 50)
    np.testing.assert_allclose(band.snr_db(d), narrow.snr_db(d), atol=0.01)
    # Over a wide band at long range the low-frequency edge carries the signal: band > narrow.
    wide = AcousticReception(frequency_khz=25.0, bandwidth_khz=20.0, band_method="band")
    wide_nb = AcousticReception(frequency_khz=25.0, bandwidth_khz=20.0)
    assert float(wide.snr_db(20000.0)) > float(wide_nb.snr_db(20000.0)) + 1.0


def test_detection_threshold_cuts_to_zero_and_is_a_breakpoint():
    m = AcousticReception(detection_threshold_db=20.0)
    (cut,) = m.breakpoints()
    assert float(m.snr_db(cut)) == pytest.approx(20.0, abs=1e-9)
    assert float(m(cut * (1 - 1e-9))) > 0.99
    assert float(m(cut * (1 + 1e-9))) == 0.0
    assert float(m.derivative(cut * 1.01)) == 0.0
    # The generic antiderivative handles the jump (it is listed as a breakpoint).
    a, b = 0.5 * cut, 1.5 * cut
    ref = integrate.quad(lambda x: float(m(x)), a, b, points=[cut], limit=200)[0]
    assert float(m.integral(a, b)) == pytest.approx(ref, rel=1e-9)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(
    f=st.floats(1.0, 100.0),
    sl=st.floats(140.0, 200.0),
    k=st.floats(1.0, 2.0),
    s=st.floats(0.0, 1.0),
    w=st.floats(0.0, 20.0),
    bits=st.integers(1, 4096),
    mod=st.sampled_from(["bpsk", "bfsk"]),
)
def test_any_valid_parameters_give_a_valid_reception_model(f, sl, k, s, w, bits, mod):
    m = AcousticReception(
        frequency_khz=f,
        source_level_db=sl,
        spreading=k,
        shipping=s,
        wind_speed=w,
        packet_bits=bits,
        modulation=mod,
    )
    d = np.geomspace(1.0, 1e5, 500)
    p = m(d)
    assert np.all(np.isfinite(p)) and np.all((p >= 0) & (p <= 1))
    assert np.all(np.diff(p) <= 1e-15)
    assert np.all(np.isfinite(m.derivative(d)))


@pytest.mark.parametrize(
    "kwargs, parameter",
    [
        ({"frequency_khz": 0.0}, "frequency_khz"),
        ({"frequency_khz": -5.0}, "frequency_khz"),
        ({"frequency_khz": float("nan")}, "frequency_khz"),
        ({"bandwidth_khz": float("inf")}, "bandwidth_khz"),
        ({"bandwidth_khz": 0.0}, "bandwidth_khz"),
        ({"source_level_db": float("nan")}, "source_level_db"),
        ({"source_level_db": "loud"}, "source_level_db"),
        ({"spreading": 0.5}, "spreading"),
        ({"spreading": 2.5}, "spreading"),
        ({"shipping": 1.5}, "shipping"),
        ({"shipping": -0.1}, "shipping"),
        ({"wind_speed": -1.0}, "wind_speed"),
        ({"packet_bits": 0}, "packet_bits"),
        ({"packet_bits": 2.5}, "packet_bits"),
        ({"packet_bits": True}, "packet_bits"),
        ({"modulation": "qam"}, "modulation"),
        ({"bit_rate_bps": 0.0}, "bit_rate_bps"),
        ({"margin_db": float("inf")}, "margin_db"),
        ({"detection_threshold_db": float("nan")}, "detection_threshold_db"),
        ({"band_method": "wideband"}, "band_method"),
        ({"band_method": "band", "frequency_khz": 2.0, "bandwidth_khz": 4.0}, "bandwidth_khz"),
        ({"preset": "no-such-modem"}, "preset"),
        ({"nominal_range": -1.0}, "nominal_range"),
        ({"nominal_range": 100.0, "margin_db": 3.0}, "nominal_range"),
    ],
)
def test_invalid_parameters_are_named(kwargs, parameter):
    with pytest.raises(InvalidParameterError, match=parameter) as info:
        AcousticReception(**kwargs)
    assert parameter in info.value.parameter


def test_unknown_toml_key_is_rejected():
    with pytest.raises(InvalidParameterError, match="unknown or missing keys"):
        optnav.model_from_dict("reception", {"kind": "acoustic", "frequency": 25.0})


def test_toml_problem_with_acoustic_reception(tmp_path):
    path = tmp_path / "modem.toml"
    path.write_text(
        "d0 = 50.0\nT = 50.0\nN = 50\nD1 = 10.0\nD2 = 110.0\nh = 0.3\neps = 0.95\n"
        '[reception]\nkind = "acoustic"\npreset = "short-range-hf"\nnominal_range = 60.0\n'
    )
    problem = optnav.io.load_problem(path)
    assert isinstance(problem.reception, AcousticReception)
    assert problem.reception == AcousticReception.preset("short-range-hf", nominal_range=60.0)
    again = optnav.DistanceProblem.from_dict(problem.to_dict())
    assert again == problem


# -- solvers on the S-shaped model --------------------------------------------------------
@pytest.fixture(scope="module")
def modem_problem():
    return optnav.paper_problem(reception=AcousticReception.preset("short-range-hf", nominal_range=60.0))


def test_discrete_solvers_agree_on_the_acoustic_model(modem_problem):
    brute = optnav.solve_discrete(modem_problem, 4, 4, method="brute")
    brute.verify()
    assert brute.risk <= modem_problem.eps * (1 + 1e-12)
    if "exact" in optnav.DISCRETE_METHODS:
        exact = optnav.solve_discrete(modem_problem, 4, 4, method="exact")
        exact.verify()
        assert exact.value == pytest.approx(brute.value, rel=1e-9, abs=1e-9)


def test_continuous_solver_on_the_acoustic_model(modem_problem):
    solve_continuous = getattr(optnav, "solve_continuous", None)
    if solve_continuous is None:
        pytest.skip("optnav.solve_continuous is not available yet")
    plan = solve_continuous(modem_problem.replace(N=20), tol=1e-4)
    plan.verify()
    brute = optnav.solve_discrete(modem_problem.replace(N=20), 3, 4, method="brute")
    # The continuous supremum is at least the discrete optimum; its bound covers both.
    assert plan.upper_bound >= brute.value - 1e-6


@pytest.mark.parametrize("ratio", [1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 1e-1])
def test_integral_of_a_nearly_flat_interval(ratio: float) -> None:
    """The acoustic model has no closed-form integral: its quadrature keeps full relative
    accuracy on intervals ``[a, a(1 + ratio)]`` where ``P`` falls steeply (the reference: an
    adaptive quadrature to 1e-13 over the same interval)."""
    model = optnav.AcousticReception.preset("medium-range-telemetry")
    a = model.range_at(0.5)
    model.integral(0.5 * a, 2.0 * a)  # a quadrature table covering a cell around a
    b = a * (1 + ratio)
    ref = integrate.quad(lambda x: float(model(x)), a, b, epsabs=0.0, epsrel=1e-13)[0]
    assert float(model.integral(a, b)) == pytest.approx(ref, rel=1e-12)
