"""The random numbers of one simulation run, drawn segment by segment (bounded memory).

Each disturbance source (the AUV's ``[dx/dt, dy/dt, dtheta/dt, dz/dt]``, the USV's
``[dx/dt, dy/dt, dtheta/dt, v_s]`` shared with the NL1 baseline, the extra speed noise
``M(t)``) has its own stream, spawned from the run's seed, and yields zero-order-hold white
noise: one ``N(0, variance)`` sample every ``hold`` integrator steps (``hold = 1`` when the noise
is drawn every step). :meth:`RunNoise.segment` draws only the samples a segment of the timeline
needs, in time order, so a run never holds more than one segment's noise: memory does not grow
with the number of integrator steps of the whole run. The uniform numbers of the message
realisation (one pair per sample instant, ``K N + 1`` of them) are drawn at once from a second,
independent stream.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from optnav._types import FloatArray

__all__ = ["RunNoise"]


class _Source:
    """One zero-order-hold noise source: its stream, its variances and the last sample drawn."""

    def __init__(self, rng: np.random.Generator, var: Any, hold: int) -> None:
        self.rng = rng
        self.std = np.sqrt(np.atleast_1d(np.asarray(var, dtype=float)))
        self.hold = hold
        self.next = 0  # index of the next hold sample to draw
        self.last = np.zeros(self.std.size)

    def take(self, a: int, b: int) -> list[list[float]]:
        """Per-step values over steps ``a .. b-1`` (segments must come in time order)."""
        h0, h1 = a // self.hold, (b - 1) // self.hold
        rows = []
        if h0 < self.next:  # the sample held across the segment boundary
            rows.append(self.last[None, :])
        new = h1 + 1 - max(h0, self.next)
        if new > 0:
            fresh = self.rng.standard_normal((new, self.std.size)) * self.std
            rows.append(fresh)
            self.last = fresh[-1]
            self.next = h1 + 1
        samples = np.concatenate(rows, axis=0)
        per_step = np.repeat(samples, self.hold, axis=0)[a - h0 * self.hold : b - h0 * self.hold]
        return [per_step[:, j].tolist() for j in range(self.std.size)]


class RunNoise:
    """The disturbances and message numbers of one run (see the module docstring).

    Parameters
    ----------
    cfg : ScenarioConfig
    seed : int
        Spawns two independent streams: disturbances (one child per source) and messages.

    Attributes
    ----------
    u_tx, u_rx : (K*N + 1,) ndarray
        Uniform numbers deciding transmission and reception at each sample instant.
    """

    def __init__(self, cfg: Any, seed: int) -> None:
        noise_seq, msg_seq = np.random.SeedSequence(int(seed)).spawn(2)  # (estimation: child 2)
        msg_rng = np.random.default_rng(msg_seq)
        hold = max(1, round(cfg.noise_hold / cfg.dt))
        streams = [np.random.default_rng(s) for s in noise_seq.spawn(3)]
        self._sources: list[_Source | None] = [
            _Source(rng, var, hold) if np.any(np.asarray(var, dtype=float) > 0) else None
            for rng, var in zip(
                streams, (cfg.auv_noise_var, cfg.usv_noise_var, cfg.usv_speed_noise_var), strict=True
            )
        ]
        n_samples = cfg.K * cfg.N + 1
        self.u_tx: FloatArray = msg_rng.random(n_samples)
        self.u_rx: FloatArray = msg_rng.random(n_samples)
        self._key: tuple[int, int] | None = None
        self._seg: tuple[Any, Any, Any] = (None, None, None)

    def segment(
        self, a: int, b: int
    ) -> tuple[list[list[float]] | None, list[list[float]] | None, list[float] | None]:
        """``(auv, usv, speed)`` noise over steps ``a .. b-1``, indexed by ``i - a``.

        ``auv`` and ``usv`` are 4 lists (one per component), ``speed`` one list; ``None`` for a
        source without noise. Asking again for the same segment returns the same numbers.
        """
        if self._key != (a, b):
            wa, wu, wm = (None if s is None else s.take(a, b) for s in self._sources)
            self._seg = (wa, wu, None if wm is None else wm[0])
            self._key = (a, b)
        return self._seg
