"""A physical acoustic link: packet-reception probability from the passive sonar equation.

The reception probability of an ``L``-bit packet sent over a distance ``d`` (metres) is

    P(d) = (1 - BER(gamma(d)))**L,    gamma = Eb/N0 = SNR(d) * B / R,

with the signal-to-noise ratio over the receiver band (all levels in dB)

    SNR(d) = SL - TL(d, f) - (NL(f) + 10*log10(B)) - margin,
    TL(d, f) = 10*k*log10(d / 1 m) + alpha(f) * d / 1000,

where ``SL`` is the source level (dB re 1 uPa at 1 m), ``k`` the spreading exponent (1 spherical...
2 cylindrical; 1.5 "practical"), ``alpha`` Thorp's absorption (dB/km, ``f`` in kHz),
``NL(f)`` the ambient-noise power spectral density (dB re 1 uPa^2/Hz, "dB re uPa per Hz"),
``B`` the bandwidth in Hz, ``R`` the bit rate in bit/s and ``margin`` an implementation /
fading margin in dB. By default the band is represented by its centre frequency (the
narrowband approximation used by Stojanovic 2007, eq. 4); ``band_method="band"`` instead
integrates signal and noise over ``[f_c - B/2, f_c + B/2]`` with a flat source spectrum.

Sources (checked for this module)
---------------------------------
- Absorption: Thorp's formula in the dB/km form of M. Stojanovic, "On the relationship between
  capacity and distance in an underwater acoustic communication channel", ACM SIGMOBILE Mobile
  Computing and Communications Review 11(4):34-43, 2007, eq. (3):
  ``alpha = 0.11 f^2/(1+f^2) + 44 f^2/(4100+f^2) + 2.75e-4 f^2 + 0.003`` dB/km, valid above a
  few hundred Hz. The relaxation terms are W. H. Thorp, "Analytic description of the
  low-frequency attenuation coefficient", J. Acoust. Soc. Am. 42(1):270, 1967, there in dB per
  kiloyard (0.1 and 40; times 1.0936 gives 0.109 and 43.7 dB/km); the pure-water and
  low-frequency terms 2.75e-4 f^2 + 0.003 are as in R. J. Urick, *Principles of Underwater
  Sound*, 3rd ed., 1983 (quoted in dB/kyd there). At 10 kHz the formula gives 1.187 dB/km.
- Ambient noise: the empirical spectra of R. Coates, *Underwater Acoustic Systems*, 1990, as
  summarised by Stojanovic 2007, eqs. (6)-(7) (``f`` in kHz, dB re 1 uPa per Hz):
  turbulence ``17 - 30 log f``; shipping ``40 + 20 (s - 0.5) + 26 log f - 60 log(f + 0.03)``
  with activity ``s`` in [0, 1]; wind-driven waves ``50 + 7.5 sqrt(w) + 20 log f - 40 log(f + 0.4)``
  with wind speed ``w`` in m/s; thermal ``-15 + 20 log f``. The four are summed as powers.
  The same coefficients are used by the ns-3 UAN module (``UanNoiseModelDefault``).
- Bit error rates over additive white Gaussian noise (J. G. Proakis, *Digital Communications*):
  coherent BPSK ``0.5 erfc(sqrt(gamma))``; non-coherent binary FSK ``0.5 exp(-gamma / 2)``.

The model ignores multipath, Doppler and fading except through ``margin_db``; the presets set
that margin so the 50 % range equals the nominal range of the modem class.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav._validate import integer, real
from optnav.errors import InvalidParameterError
from optnav.models.base import ReceptionModel, register_model

__all__ = [
    "PRESETS",
    "AcousticReception",
    "ambient_noise_db",
    "bit_error_rate",
    "thorp_absorption_db_per_km",
    "transmission_loss_db",
]


_LN10 = math.log(10.0)
#: Distances below this (metres) are evaluated at this value (the model is meant for d >> 1 m).
_MIN_DISTANCE = 1e-9
#: Gauss-Legendre nodes over the band for ``band_method="band"``.
_BAND_NODES = np.polynomial.legendre.leggauss(16)

MODULATIONS = ("bpsk", "bfsk")
BAND_METHODS = ("narrowband", "band")


def thorp_absorption_db_per_km(f_khz: ArrayLike) -> FloatArray:
    """Thorp's absorption coefficient of sea water (Stojanovic 2007, eq. 3).

    Parameters
    ----------
    f_khz : array_like
        Frequency, kHz (> 0).

    Returns
    -------
    ndarray
        Absorption, dB/km; ``1.187`` at 10 kHz.
    """
    f2 = np.square(np.asarray(f_khz, dtype=np.float64))
    return 0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003


def transmission_loss_db(d: ArrayLike, f_khz: ArrayLike, spreading: float = 1.5) -> FloatArray:
    """Transmission loss ``10 k log10(d) + alpha(f) d / 1000`` (dB re 1 m).

    Parameters
    ----------
    d : array_like
        Range, metres (> 0).
    f_khz : array_like
        Frequency, kHz.
    spreading : float, default 1.5
        Spreading exponent ``k`` (1 cylindrical, 1.5 practical, 2 spherical).
    """
    x = np.maximum(np.asarray(d, dtype=np.float64), _MIN_DISTANCE)
    return 10.0 * spreading * np.log10(x) + thorp_absorption_db_per_km(f_khz) * x / 1000.0


def ambient_noise_db(f_khz: ArrayLike, shipping: float = 0.5, wind_speed: float = 0.0) -> FloatArray:
    """Ambient-noise power spectral density (Coates 1990 via Stojanovic 2007, eqs. 6-7).

    Parameters
    ----------
    f_khz : array_like
        Frequency, kHz (> 0).
    shipping : float, default 0.5
        Shipping activity in [0, 1] (0 low, 1 high).
    wind_speed : float, default 0.0
        Wind speed, m/s (>= 0).

    Returns
    -------
    ndarray
        Noise level, dB re 1 uPa^2 per Hz: the turbulence, shipping, wind and thermal spectra
        summed as powers.
    """
    f = np.asarray(f_khz, dtype=np.float64)
    lf = np.log10(f)
    turbulence = 17.0 - 30.0 * lf
    ship = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * np.log10(f + 0.03)
    wind = 50.0 + 7.5 * math.sqrt(wind_speed) + 20.0 * lf - 40.0 * np.log10(f + 0.4)
    thermal = -15.0 + 20.0 * lf
    total = sum(10.0 ** (x / 10.0) for x in (turbulence, ship, wind, thermal))
    return 10.0 * np.log10(total)


def bit_error_rate(gamma: ArrayLike, modulation: str = "bpsk") -> FloatArray:
    """Bit error rate over AWGN at ``Eb/N0 = gamma`` (linear, not dB).

    ``"bpsk"``: coherent BPSK ``0.5 erfc(sqrt(gamma))``; ``"bfsk"``: non-coherent binary FSK
    ``0.5 exp(-gamma / 2)``.
    """
    g = np.maximum(np.asarray(gamma, dtype=np.float64), 0.0)
    if modulation == "bpsk":
        from scipy import special  # imported on first use: import optnav stays light

        return 0.5 * special.erfc(np.sqrt(g))
    if modulation == "bfsk":
        return 0.5 * np.exp(-0.5 * g)
    raise InvalidParameterError("reception.modulation", modulation, f"must be one of {list(MODULATIONS)}")


def _dber_dgamma(gamma: FloatArray, modulation: str) -> FloatArray:
    g = np.maximum(gamma, 1e-300)
    if modulation == "bpsk":
        return -np.exp(-g) / (2.0 * np.sqrt(math.pi * g))
    return -0.25 * np.exp(-0.5 * g)


class _Interval:
    """Element-wise intervals ``[lo, hi]`` (arrays) with the products the bounds need."""

    def __init__(self, lo: FloatArray, hi: FloatArray) -> None:
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)

    def __add__(self, other: _Interval) -> _Interval:
        return _Interval(self.lo + other.lo, self.hi + other.hi)

    def __mul__(self, other: _Interval) -> _Interval:
        c = np.stack([self.lo * other.lo, self.lo * other.hi, self.hi * other.lo, self.hi * other.hi])
        c = np.where(np.isnan(c), 0.0, c)  # 0 * inf: one factor is exactly 0 there
        return _Interval(c.min(axis=0), c.max(axis=0))

    def scale(self, s: float) -> _Interval:
        """``s * self`` for ``s >= 0``."""
        return _Interval(s * self.lo, s * self.hi)

    def power(self, e: float) -> _Interval:
        """``self**e`` for ``self >= 0`` and ``e >= 0`` (increasing)."""
        return _Interval(np.maximum(self.lo, 0.0) ** e, np.maximum(self.hi, 0.0) ** e)


def _unimodal(f: Any, g1: FloatArray, g2: FloatArray, peak: float) -> _Interval:
    """Range of a function increasing below ``peak`` and decreasing above it on ``[g1, g2]``."""
    f1, f2 = f(g1), f(g2)
    top = np.where((g1 <= peak) & (peak <= g2), f(np.full(np.shape(g1), peak)), np.maximum(f1, f2))
    return _Interval(np.minimum(f1, f2), top)


def _gamma_for_ber(ber: float, modulation: str) -> float:
    """Inverse of :func:`bit_error_rate`: the ``Eb/N0`` (linear) giving ``ber``."""
    if modulation == "bpsk":
        from scipy import special

        return float(special.erfcinv(2.0 * ber)) ** 2
    return -2.0 * math.log(2.0 * ber)


#: Modem classes (see :meth:`AcousticReception.preset` and docs/models.md). ``nominal_range``
#: (metres) is the range at which the preset's reception probability is 0.5; the preset
#: computes the ``margin_db`` that achieves it. Numbers are representative of a class of
#: published datasheets, not of one product.
PRESETS: dict[str, dict[str, Any]] = {
    # High-frequency short-range data modems: datasheet classes around a 48-78 kHz band,
    # ~1 km nominal range, tens of kbit/s (e.g. the EvoLogics S2C R 48/78 class; from memory of
    # the public datasheet, not re-checked); coherent PSK at 1 bit/s/Hz, a 128-byte packet.
    "short-range-hf": dict(
        frequency_khz=63.0,
        bandwidth_khz=30.0,
        source_level_db=175.0,
        bit_rate_bps=None,
        modulation="bpsk",
        packet_bits=1024,
        shipping=0.5,
        wind_speed=5.0,
        nominal_range=1000.0,
    ),
    # Medium-range telemetry modems around 25 kHz (WHOI Micro-Modem class: bands from 3 to
    # 30 kHz, PSK bandwidth 5 kHz, 80-5400 bit/s; acomms.whoi.edu/micro-modem), here its coherent
    # PSK mode at 5000 bit/s with a 128-byte frame.
    "medium-range-telemetry": dict(
        frequency_khz=25.0,
        bandwidth_khz=5.0,
        source_level_db=185.0,
        bit_rate_bps=5000.0,
        modulation="bpsk",
        packet_bits=1024,
        shipping=0.5,
        wind_speed=5.0,
        nominal_range=3000.0,
    ),
    # Long-range low-frequency modems: 9-14 kHz class bands, several km, robust non-coherent
    # FSK at a few hundred bit/s (the low-frequency band options of commercial telemetry modems).
    "long-range-lf": dict(
        frequency_khz=11.5,
        bandwidth_khz=5.0,
        source_level_db=185.0,
        bit_rate_bps=800.0,
        modulation="bfsk",
        packet_bits=256,
        shipping=0.5,
        wind_speed=5.0,
        nominal_range=6000.0,
    ),
}


class AcousticReception(ReceptionModel):
    """Packet-reception probability of an acoustic modem link (an S-shaped ``P(d)``).

    See the module docstring for the formulas and their sources.

    Parameters
    ----------
    frequency_khz : float, default 25.0
        Centre frequency ``f_c``, kHz (> 0).
    bandwidth_khz : float, default 5.0
        Receiver bandwidth ``B``, kHz (> 0; ``band_method="band"`` needs ``B < 2 f_c``).
    source_level_db : float, default 180.0
        Source level ``SL``, dB re 1 uPa at 1 m.
    spreading : float, default 1.5
        Spreading exponent ``k`` (1 to 2; 1.5 is "practical" spreading).
    shipping : float, default 0.5
        Shipping activity ``s`` in [0, 1].
    wind_speed : float, default 0.0
        Wind speed ``w``, m/s (>= 0).
    packet_bits : int, default 256
        Packet length ``L``, bits (>= 1).
    modulation : {"bpsk", "bfsk"}, default "bpsk"
        Coherent BPSK or non-coherent binary FSK.
    bit_rate_bps : float, optional
        Bit rate ``R``, bit/s; ``Eb/N0 = SNR * B / R``. Default ``B`` in Hz (1 bit/s/Hz, so
        ``Eb/N0 = SNR``).
    margin_db : float, default 0.0
        Implementation / fading margin subtracted from the SNR, dB.
    detection_threshold_db : float, optional
        SNR (dB, after the margin) below which a packet is not detected at all: ``P = 0``
        there (a jump, listed in :meth:`breakpoints`).
    band_method : {"narrowband", "band"}, default "narrowband"
        ``"narrowband"``: signal and noise at ``f_c`` (``SNR = SL - TL(d, f_c) - NL(f_c) -
        10 log10 B``); ``"band"``: a flat source spectrum over ``[f_c - B/2, f_c + B/2]``,
        signal and noise powers integrated by 16-point Gauss-Legendre quadrature.
    preset : str, optional
        Start from :data:`PRESETS` (``"short-range-hf"``, ``"medium-range-telemetry"``,
        ``"long-range-lf"``); explicit arguments override the preset's values. Prefer
        :meth:`preset`.
    nominal_range : float, optional
        Metres: calibrate ``margin_db`` so that ``P(nominal_range) = 0.5`` (a preset's own
        nominal range is used when ``preset`` is given and ``margin_db`` is not). Not stored:
        :meth:`to_dict` records the resulting ``margin_db``.

    Notes
    -----
    ``P`` is non-increasing in ``d`` and neither convex nor concave (``convex = concave =
    None``): near 1 at short range, a steep fall where ``Eb/N0`` crosses the packet's
    threshold, a tail near 0. :meth:`derivative` is exact (chain rule through the SNR).
    Distances are in metres; ``d <= 0`` is evaluated at ``1e-9`` m (``P`` close to 1).
    """

    kind: ClassVar[str] = "acoustic"
    convex = None
    concave = None
    exact_integral = False

    _DEFAULTS: ClassVar[dict[str, Any]] = dict(
        frequency_khz=25.0,
        bandwidth_khz=5.0,
        source_level_db=180.0,
        spreading=1.5,
        shipping=0.5,
        wind_speed=0.0,
        packet_bits=256,
        modulation="bpsk",
        bit_rate_bps=None,
        margin_db=0.0,
        detection_threshold_db=None,
        band_method="narrowband",
    )

    def __init__(
        self,
        *,
        frequency_khz: float | None = None,
        bandwidth_khz: float | None = None,
        source_level_db: float | None = None,
        spreading: float | None = None,
        shipping: float | None = None,
        wind_speed: float | None = None,
        packet_bits: int | None = None,
        modulation: str | None = None,
        bit_rate_bps: float | None = None,
        margin_db: float | None = None,
        detection_threshold_db: float | None = None,
        band_method: str | None = None,
        preset: str | None = None,
        nominal_range: float | None = None,
    ) -> None:
        given = dict(
            frequency_khz=frequency_khz,
            bandwidth_khz=bandwidth_khz,
            source_level_db=source_level_db,
            spreading=spreading,
            shipping=shipping,
            wind_speed=wind_speed,
            packet_bits=packet_bits,
            modulation=modulation,
            bit_rate_bps=bit_rate_bps,
            margin_db=margin_db,
            detection_threshold_db=detection_threshold_db,
            band_method=band_method,
        )
        params = dict(self._DEFAULTS)
        nominal = None
        if preset is not None:
            if not isinstance(preset, str) or preset not in PRESETS:
                raise InvalidParameterError("reception.preset", preset, f"must be one of {sorted(PRESETS)}")
            spec = dict(PRESETS[preset])
            nominal = spec.pop("nominal_range")
            params.update(spec)
        if nominal_range is not None:
            if margin_db is not None:
                raise InvalidParameterError(
                    "reception.nominal_range",
                    nominal_range,
                    "cannot be combined with margin_db",
                    context=f"margin_db={margin_db!r}",
                )
            nominal = real("reception.nominal_range", nominal_range, lo=0.0, lo_open=True)
        params.update({k: v for k, v in given.items() if v is not None})
        self.frequency_khz = real("reception.frequency_khz", params["frequency_khz"], lo=0.0, lo_open=True)
        self.bandwidth_khz = real("reception.bandwidth_khz", params["bandwidth_khz"], lo=0.0, lo_open=True)
        self.source_level_db = real("reception.source_level_db", params["source_level_db"])
        self.spreading = real("reception.spreading", params["spreading"], lo=1.0, hi=2.0)
        self.shipping = real("reception.shipping", params["shipping"], lo=0.0, hi=1.0)
        self.wind_speed = real("reception.wind_speed", params["wind_speed"], lo=0.0)
        bits = params["packet_bits"]
        integer("reception.packet_bits", bits, lo=1, reason="must be an integer >= 1")
        self.packet_bits = int(bits)
        if params["modulation"] not in MODULATIONS:
            raise InvalidParameterError(
                "reception.modulation", params["modulation"], f"must be one of {list(MODULATIONS)}"
            )
        self.modulation: str = params["modulation"]
        rate = params["bit_rate_bps"]
        self.bit_rate_bps = (
            None if rate is None else real("reception.bit_rate_bps", rate, lo=0.0, lo_open=True)
        )
        self.margin_db = real("reception.margin_db", params["margin_db"])
        thr = params["detection_threshold_db"]
        self.detection_threshold_db = None if thr is None else real("reception.detection_threshold_db", thr)
        if params["band_method"] not in BAND_METHODS:
            raise InvalidParameterError(
                "reception.band_method", params["band_method"], f"must be one of {list(BAND_METHODS)}"
            )
        self.band_method: str = params["band_method"]
        if self.band_method == "band" and self.bandwidth_khz >= 2.0 * self.frequency_khz:
            raise InvalidParameterError(
                "reception.bandwidth_khz",
                self.bandwidth_khz,
                "must be < 2 * frequency_khz for band_method='band' (the band must stay above 0 Hz)",
                context=f"frequency_khz={self.frequency_khz!r}",
            )
        self._setup()
        if nominal is not None and margin_db is None:
            # Calibrate the margin so that P(nominal_range) = 0.5 exactly.
            self.margin_db = float(self.snr_db(nominal) - self.required_snr_db(0.5))
            self._setup()

    # -- construction helpers --------------------------------------------------------------
    @classmethod
    def preset(cls, name: str, **overrides: Any) -> AcousticReception:
        """A documented modem class (:data:`PRESETS`), with optional overrides.

        The preset's ``margin_db`` is calibrated so that ``P = 0.5`` at the class's nominal
        range (unless ``margin_db`` is overridden).

        Parameters
        ----------
        name : {"short-range-hf", "medium-range-telemetry", "long-range-lf"}
        **overrides
            Any constructor argument, e.g. ``source_level_db=160.0`` (a low-power setting) or
            ``nominal_range=60.0`` (re-calibrate the margin for a harsher site).
        """
        return cls(preset=name, **overrides)

    def _setup(self) -> None:
        b_hz = 1000.0 * self.bandwidth_khz
        self._ebn0_factor = b_hz / (b_hz if self.bit_rate_bps is None else self.bit_rate_bps)
        if self.band_method == "narrowband":
            self._freqs = np.array([self.frequency_khz])
            self._weights = np.array([1.0])
        else:
            nodes, weights = _BAND_NODES
            self._freqs = self.frequency_khz + 0.5 * self.bandwidth_khz * nodes
            self._weights = 0.5 * weights  # sum to 1: a mean over the band
        self._alpha = thorp_absorption_db_per_km(self._freqs)
        noise_psd = 10.0 ** (ambient_noise_db(self._freqs, self.shipping, self.wind_speed) / 10.0)
        # Noise power over the band, dB re 1 uPa^2: mean PSD times bandwidth in Hz.
        self._noise_db = 10.0 * math.log10(float(np.dot(self._weights, noise_psd)) * b_hz)
        # Signal power at 1 m over the band is SL; SNR(d) = SL - noise - margin + 10 log10(mean 10^(-TL/10)).
        self._snr0 = self.source_level_db - self._noise_db - self.margin_db
        object.__setattr__(self, "_table", None)  # drop any cached quadrature table

    # -- link budget ---------------------------------------------------------------------
    def _mean_gain(self, d: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``G(d) = mean over the band of 10^(-TL/10)`` and ``G'(d) / G(d)`` (per metre)."""
        x = np.maximum(d, _MIN_DISTANCE)[..., None]
        tl = 10.0 * self.spreading * np.log10(x) + self._alpha * x / 1000.0
        if self.band_method == "narrowband":
            log_g = -tl[..., 0] * (_LN10 / 10.0)
            dlog = -(self.spreading / x[..., 0] + self._alpha[0] * _LN10 / 10000.0)
            return log_g, dlog
        # log-sum-exp for the band mean, and the weighted mean of d(log g_i)/dd.
        lg = -tl * (_LN10 / 10.0) + np.log(self._weights)
        m = lg.max(axis=-1, keepdims=True)
        p = np.exp(lg - m)
        s = p.sum(axis=-1)
        log_g = m[..., 0] + np.log(s)
        dl = -(self.spreading / x + self._alpha * _LN10 / 10000.0)
        dlog = (p * dl).sum(axis=-1) / s
        return log_g, dlog

    def snr_db(self, d: ArrayLike) -> FloatArray:
        """SNR over the band after the margin, dB, at range ``d`` (metres)."""
        log_g, _ = self._mean_gain(np.asarray(d, dtype=np.float64))
        return self._snr0 + log_g * (10.0 / _LN10)

    def ebn0(self, d: ArrayLike) -> FloatArray:
        """``Eb/N0 = SNR * B / R`` (linear) at range ``d`` (metres)."""
        return 10.0 ** (self.snr_db(d) / 10.0) * self._ebn0_factor

    def bit_error_rate(self, d: ArrayLike) -> FloatArray:
        """Bit error rate at range ``d`` (metres)."""
        return bit_error_rate(self.ebn0(d), self.modulation)

    def required_snr_db(self, probability: float) -> float:
        """The SNR (dB, after the margin) at which the packet success probability equals
        ``probability`` (in (0, 1))."""
        p = real("probability", probability, lo=0.0, lo_open=True)
        if p >= 1.0:
            raise InvalidParameterError("probability", probability, "must be < 1")
        ber = -math.expm1(math.log(p) / self.packet_bits)
        gamma = _gamma_for_ber(ber, self.modulation)
        return 10.0 * math.log10(gamma / self._ebn0_factor)

    def range_at(self, probability: float, *, lo: float = 1e-3, hi: float = 1e7) -> float:
        """Range (metres) at which ``P`` falls to ``probability`` (bisection on the SNR).

        Raises
        ------
        InvalidParameterError
            If ``P`` does not cross ``probability`` within ``[lo, hi]``.
        """
        target = self.required_snr_db(probability)
        return self._snr_crossing(target, lo, hi, "probability", probability)

    def _snr_crossing(self, target: float, lo: float, hi: float, name: str, value: Any) -> float:
        f_lo, f_hi = float(self.snr_db(lo)) - target, float(self.snr_db(hi)) - target
        if f_lo < 0 or f_hi > 0:
            raise InvalidParameterError(name, value, f"is not reached between {lo:g} m and {hi:g} m")
        a, b = math.log(lo), math.log(hi)
        for _ in range(200):
            m = 0.5 * (a + b)
            if float(self.snr_db(math.exp(m))) - target >= 0:
                a = m
            else:
                b = m
            if b - a < 1e-14:
                break
        return math.exp(0.5 * (a + b))

    # -- the model -----------------------------------------------------------------------
    def __call__(self, d: ArrayLike) -> FloatArray:
        x = np.asarray(d, dtype=np.float64)
        snr = self.snr_db(x)
        with np.errstate(over="ignore"):  # an SNR beyond 3000 dB is inf: BER 0, P = 1
            gamma = 10.0 ** (snr / 10.0) * self._ebn0_factor
        ber = bit_error_rate(gamma, self.modulation)
        with np.errstate(divide="ignore"):
            p = np.exp(self.packet_bits * np.log1p(-ber))
        if self.detection_threshold_db is not None:
            p = np.where(snr >= self.detection_threshold_db, p, 0.0)
        return np.clip(p, 0.0, 1.0)

    def derivative(self, d: ArrayLike) -> FloatArray:
        """Exact ``dP/dd`` (per metre); zero where the detection threshold sets ``P = 0``."""
        x = np.asarray(d, dtype=np.float64)
        log_g, dlog = self._mean_gain(x)
        snr = self._snr0 + log_g * (10.0 / _LN10)
        gamma = 10.0 ** (snr / 10.0) * self._ebn0_factor
        ber = bit_error_rate(gamma, self.modulation)
        L = self.packet_bits
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            pm1 = np.exp((L - 1) * np.log1p(-ber))  # (1 - BER)^(L-1)
            out = -L * pm1 * _dber_dgamma(gamma, self.modulation) * gamma * dlog
        out = np.where(np.isfinite(out), out, 0.0)
        out = np.where(np.asarray(x) > _MIN_DISTANCE, out, 0.0)
        if self.detection_threshold_db is not None:
            out = np.where(snr >= self.detection_threshold_db, out, 0.0)
        return out

    def second_derivative_bound(self, lo: ArrayLike,
                                hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Rigorous range of ``P''`` (per square metre) on each ``[lo, hi]`` (metres).

        Narrowband links only (``band_method="band"`` returns ``(-inf, inf)``: unknown). With
        ``v = ln(Eb/N0) = c - k ln d - a d`` (``k`` the spreading exponent, ``a`` the
        absorption per metre), ``gamma = e^v`` and ``q = 1 - BER(gamma)``:

            P'' = v'^2 L q^(L-2) u ((L-1) u + q l) + v'' L q^(L-1) u,

        where ``u = -gamma BER'(gamma) >= 0`` is unimodal in ``gamma`` (``sqrt(gamma)
        e^-gamma / (2 sqrt pi)`` for BPSK, maximal at ``1/2``; ``gamma e^(-gamma/2)/4`` for
        BFSK, maximal at 2) and ``l`` is linear and decreasing (``1/2 - gamma``; ``1 -
        gamma/2``). Each factor's range on the cell follows from monotonicity (``gamma``
        falls with ``d``, ``v'^2`` and ``v''`` too), and interval products of the ranges
        bound ``P''``; the result is padded by 1e-10 relative. Where the detection threshold
        cuts ``P`` to 0 the range includes 0.
        """
        a_, b_ = np.broadcast_arrays(np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))
        if self.band_method != "narrowband":
            return np.full(a_.shape, -np.inf), np.full(a_.shape, np.inf)
        a_ = np.maximum(a_, _MIN_DISTANCE)
        b_ = np.maximum(b_, a_)
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            g1, g2 = self.ebn0(b_), self.ebn0(a_)  # gamma on the cell: [g1, g2]
            k, a = self.spreading, float(self._alpha[0]) * _LN10 / 10000.0
            v1 = _Interval((k / b_ + a) ** 2, (k / a_ + a) ** 2)  # v'^2
            v2 = _Interval(k / b_**2, k / a_**2)  # v''
            q = _Interval(1.0 - bit_error_rate(g1, self.modulation),
                          1.0 - bit_error_rate(g2, self.modulation))
            if self.modulation == "bpsk":
                u = _unimodal(lambda g: np.sqrt(g) * np.exp(-g) / (2.0 * math.sqrt(math.pi)),
                              g1, g2, 0.5)
                ell = _Interval(0.5 - g2, 0.5 - g1)
            else:
                u = _unimodal(lambda g: 0.25 * g * np.exp(-0.5 * g), g1, g2, 2.0)
                ell = _Interval(1.0 - 0.5 * g2, 1.0 - 0.5 * g1)
            L = float(self.packet_bits)
            qL2 = q.power(L - 2.0)
            qL1 = q.power(L - 1.0)
            inner = u.scale(L - 1.0) + q * ell
            out = v1 * (qL2 * u * inner).scale(L) + v2 * (qL1 * u).scale(L)
            lower, upper = out.lo, out.hi
            if self.detection_threshold_db is not None:
                cut = self.snr_db(b_) < self.detection_threshold_db
                lower = np.where(cut, np.minimum(lower, 0.0), lower)
                upper = np.where(cut, np.maximum(upper, 0.0), upper)
        pad = 1e-10 * np.maximum(np.abs(lower), np.abs(upper))
        lower = np.where(np.isfinite(lower), lower - pad, -np.inf)
        upper = np.where(np.isfinite(upper), upper + pad, np.inf)
        return lower, upper

    def breakpoints(self) -> tuple[float, ...]:
        """The detection-threshold range (metres), where ``P`` jumps to 0, if any."""
        if self.detection_threshold_db is None:
            return ()
        try:
            return (
                self._snr_crossing(
                    self.detection_threshold_db,
                    1e-6,
                    1e8,
                    "detection_threshold_db",
                    self.detection_threshold_db,
                ),
            )
        except InvalidParameterError:
            return ()

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind}
        for key in self._DEFAULTS:
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


register_model("reception", AcousticReception.kind, AcousticReception)
