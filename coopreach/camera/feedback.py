r"""The camera in a sampled control loop (SPEC §6.3): frames, latency, noise, hold or predict.

A :class:`VisualFeedback` is the camera pipeline a digital controller reads. Frames are
taken at t_f = j/f_cam (f_cam divides the controller's rate), each measuring the features
of both end points, s_i = s(x_i(t_f)) + n (seeded pixel noise σ on the pixel entries), and
arrives L seconds later (latency). At each controller sample the controller reads the newest
frame that has arrived, either

* **held**: s_i as measured at t_f; or
* **predicted from the encoders**: s_i + ŝ(x_i(q_m(t))) − ŝ(x_i(q_m(t_f))), the frame moved
  by the change the encoders saw since it was taken, through the believed cameras ŝ (exact
  when the calibration and the kinematics are).

Before the first frame arrives the controller has no image: it reads ``(None, None)`` and
its image terms apply no force until then (the arms hold still under gravity compensation
and damping).

The target's features s_d are measured once, at t = 0, with the same noise.

:meth:`VisualFeedback.frame` is what a camera thread calls on a robot; the simulator calls it
with the true end points (:func:`coopreach.sampled.simulate_sampled`).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import CameraError, OptionError
from .rig import CameraRig

PREDICTIONS = ("hold", "predict")
"""What the controller does between frames."""
ARRIVAL_TOL = 1e-12
"""A frame due at t + L arrives at the sample t_k if t + L <= t_k + 1e-12 s (round-off of
k T_s)."""
MAX_PERIODS_PER_FRAME = 1e6
"""Controller periods per camera frame at most (a 1 kHz loop with a frame every 1000 s): the
engine counts them in a C int."""
GRID_RTOL = 1e-9
"""Relative tolerance on "the frame period is a whole number of controller periods"."""


class VisualFeedback:
    """Frames of one camera rig seeing both end points, as a sampled controller reads them.

    Parameters
    ----------
    rig : CameraRig
        The cameras (true and believed).
    rate_hz : float
        Frame rate f_cam [Hz], > 0; a whole number of controller periods per frame.
    latency : float
        L >= 0 [s] from a frame's exposure to its arrival.
    pixel_noise : float
        σ >= 0 [px] of the Gaussian noise on every pixel entry.
    seed : int
        Seed of the noise.
    prediction : str
        ``"hold"`` or ``"predict"`` (module docstring).
    """

    def __init__(self, rig: CameraRig, rate_hz: float, latency: float = 0.0,
                 pixel_noise: float = 0.0, seed: int = 0, prediction: str = "hold") -> None:
        for name, value, low in (("camera_rate_hz", rate_hz, "> 0"),
                                 ("camera_latency_s", latency, ">= 0"),
                                 ("pixel_noise_px", pixel_noise, ">= 0")):
            ok = np.isfinite(value) and (value > 0 if low == "> 0" else value >= 0)
            if not ok:
                raise OptionError(f"{name} must be finite and {low}; received {value!r}")
        if prediction not in PREDICTIONS:
            raise OptionError(f"camera_prediction {prediction!r} is unknown; give one of "
                              f"{', '.join(PREDICTIONS)}")
        self.rig = rig
        self.period = 1.0 / float(rate_hz)
        self.latency = float(latency)
        self.pixel_noise = float(pixel_noise)
        self.seed = int(seed)
        self.prediction = prediction
        self.reset()

    def reset(self) -> None:
        """Forget every frame; restart the noise."""
        self._rng = np.random.default_rng(self.seed)
        self._frames: deque[tuple[float, tuple[Vector, Vector]]] = deque()
        self._latest: tuple[float, tuple[Vector, Vector]] | None = None
        self._q_at: dict[float, Vector] = {}
        self.n_frames = 0

    def frames_per(self, controller_period: float) -> int:
        """Controller periods per frame; :class:`OptionError` if not a whole number."""
        r = self.period / controller_period
        if not r < MAX_PERIODS_PER_FRAME:
            raise OptionError(f"the camera's frame period {self.period:g} s is {r:.3g} "
                              f"controller periods, beyond {MAX_PERIODS_PER_FRAME:.0e}; give "
                              "camera_rate_hz of at least 1e-6 of rate_hz")
        n = int(round(r))
        if n < 1 or abs(r - n) > GRID_RTOL * max(1.0, r):
            rate = 1.0 / controller_period
            m = max(1, int(np.floor(r)))
            raise OptionError(f"the camera's frame period {self.period:g} s must be a whole "
                              f"number of controller periods T_s = {controller_period:g} s; "
                              f"use camera_rate_hz = rate_hz / m for a whole m, e.g. "
                              f"{rate / m:.10g} or {rate / (m + 1):.10g} Hz")
        return n

    def measure(self, x: Vector, what: str, t: float) -> Vector:
        """s(x) with noise on the pixel entries; :class:`CameraError` if x is not seen."""
        self.rig.check_visible(x, what, t)
        s = self.rig.features(x)
        if self.pixel_noise > 0:
            mask = self.rig.pixel_rows()
            s = s.copy()
            s[mask] += self.pixel_noise * self._rng.standard_normal(int(mask.sum()))
        return s

    def draws(self, n: int) -> Vector | None:
        """The pixel noise of the next ``n`` frames, shape (n, 2 p) [px], or ``None``.

        Row j holds what :meth:`frame` would add to the left point's p pixel entries, then
        the right's (one ``standard_normal`` stream in the same order): the compiled sampled
        run adds them in C++. The stream advances as those calls would advance it.
        """
        if self.pixel_noise <= 0:
            return None
        p = int(self.rig.pixel_rows().sum())
        return self.pixel_noise * self._rng.standard_normal((n, 2 * p))

    def frame(self, t: float, x_left: Vector, x_right: Vector) -> None:
        """Expose a frame at t [s] of the true end points (it arrives at t + latency)."""
        s = (self.measure(x_left, "left end point", t),
             self.measure(x_right, "right end point", t))
        self._frames.append((t + self.latency, (s, t)))  # type: ignore[arg-type]
        self.n_frames += 1

    def note_reading(self, t: float, q_measured: Vector) -> None:
        """The encoders' reading at a controller sample (for the prediction)."""
        if self.prediction == "predict":
            self._q_at[round(t, 12)] = q_measured
            # keep the readings a pending frame may refer to
            oldest = min([t] + [f[1][1] for f in self._frames]
                         + ([self._latest[1][1]] if self._latest else []))
            for key in [k for k in self._q_at if k < round(oldest, 12)]:
                del self._q_at[key]

    def features(self, t: float, system: Any, q_measured: Vector) -> tuple[Any, Any]:
        """What the controller reads at t [s]: ``(s_left, s_right)``.

        ``(None, None)`` before the first frame arrives.
        """
        while self._frames and self._frames[0][0] <= t + ARRIVAL_TOL:
            self._latest = self._frames.popleft()
        if self._latest is None:
            return None, None
        (s_l, s_r), t_f = self._latest[1]  # type: ignore[misc]
        if self.prediction == "hold":
            return s_l, s_r
        q_f = self._q_at.get(round(t_f, 12))
        if q_f is None:  # pragma: no cover - note_reading keeps it
            raise CameraError(f"no encoder reading at the frame time {t_f:g} s to predict from")
        now, then = system.end_points(q_measured), system.end_points(q_f)
        bel = self.rig.believed_features
        return (s_l + bel(now[0]) - bel(then[0]), s_r + bel(now[1]) - bel(then[1]))

    def describe(self) -> dict[str, Any]:
        """Run metadata."""
        return dict(camera=self.rig.kind, camera_rate_hz=1.0 / self.period,
                    camera_latency_s=self.latency, pixel_noise_px=self.pixel_noise,
                    camera_seed=self.seed, camera_prediction=self.prediction,
                    camera_frames=self.n_frames)
