"""The small interface every model implements (:class:`Filter`), and what it does for all.

A model (:mod:`.models`) owns its nominal state and covariance and implements ``update_imu``,
``estimate``, and the hooks its :class:`~.frontend.FrontEnd` calls back: ``align`` and
``realign`` (first sample, after a gap), ``attitude_variances`` (for the status and the
magnetometer), ``heading_prior`` and ``heading_fuse`` (the heading update), ``widen_heading``
(the magnetometer's reference re-learnt).
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .estimate import Estimate, Health, Status
from .frontend import MAG_FROZEN_TURN, FrontEnd
from .iron import compose_calibration
from .params import IDENTITY3, EkfParams

Array = NDArray[np.float64]


class Filter(ABC):
    """One estimator: feed samples with :meth:`update_imu` and :meth:`update_mag`.

    Example (no ROS needed)::

        f = make_filter(EkfParams(use_mag=False))
        for t, gyr, acc in samples:
            f.update_imu(t, gyr, acc)
        e = f.estimate()                  # q_wb, covariances, rate, ...
    """

    state: Any
    """The model's own state (nominal values and covariance); layout private to the model."""

    def __init__(self, params: EkfParams | None = None) -> None:
        self.params = params if params is not None else EkfParams()
        self.params.validate()
        self.front = FrontEnd(self.params)
        # The front end's update_mag bound to this model (no wrapper frame on the hot path).
        self.update_mag = partial(self.front.update_mag, self)      # type: ignore[method-assign]
        self.reset()

    # -- the interface -------------------------------------------------------------------------

    @abstractmethod
    def update_imu(self, t: float, gyr: ArrayLike, acc: ArrayLike | None) -> bool:
        """Process one IMU sample: time ``t`` (s), ``gyr`` (rad/s, body), ``acc`` (m/s², body).

        ``acc=None`` (not provided) propagates with the gyroscope only. Returns whether the
        sample was used. A non-finite value or a time that does not increase rejects the sample
        (counted in :attr:`counters`) and leaves the state unchanged.
        """

    def update_mag(self, t: float, mag: ArrayLike) -> bool:
        """Fuse one magnetometer sample ``mag`` (T, body) at the current state (heading only).

        Returns whether it was used; the reasons for not using it are counted.
        """
        return self.front.update_mag(self, t, mag)

    @abstractmethod
    def estimate(self) -> Estimate:
        """Return the estimate after the latest IMU sample."""

    def reset(self) -> None:
        """Forget everything but the parameters: the next IMU sample re-aligns."""
        self.front.reset()
        self.state = self._initial_state()

    def set_params(self, params: EkfParams) -> None:
        """Apply new parameters atomically (validated first; the state is kept)."""
        params.validate()
        if params.use_mag != self.params.use_mag:
            raise ValueError('use_mag cannot change while running; create a new filter')
        self.params = params
        self.front.set_params(params)
        s = self.front.state
        if params.mag_reference_norm > 0 and not math.isnan(params.mag_reference_dip):
            s.mag_ref_norm, s.mag_ref_dip, s.mag_ref_ok = (
                params.mag_reference_norm, params.mag_reference_dip, True)

    def health(self) -> Health:
        """Return what the diagnostics report (status, counters, NIS sums, references)."""
        s = self.front.state
        return Health(status=Status(s.status), at_rest=s.at_rest,
                      gyro_bias=tuple(self.state.b), counters=tuple(s.counters),
                      acc_nis_sum=s.acc_nis_sum, acc_updates=s.acc_updates,
                      mag_nis_sum=s.mag_nis_sum, mag_updates=s.mag_updates,
                      mag_reference_norm=s.mag_ref_norm, mag_reference_dip=s.mag_ref_dip,
                      mag_delay=s.mag_delay, mag_delay_estimate=s.delay_est,
                      mag_delay_std=s.delay_std, mag_frozen_turn=s.mag_frozen_turn,
                      mag_frozen=s.mag_frozen_turn > MAG_FROZEN_TURN,
                      rest_mag_ends=s.mag_rest.ends, rest_bias_refusals=s.rest_bias.refusals,
                      mag_online_offset=(self.front.hard_iron.offset
                                         if self.front.hard_iron is not None else (0.0, 0.0, 0.0)),
                      mag_online_ellipsoid=self.mag_online_state()[1])

    def mag_calibration(self) -> tuple[tuple[float, float, float], tuple[float, ...]] | None:
        """Return the magnetometer calibration in use, online corrections included, or None.

        ``(mag_hard_iron, mag_soft_iron)`` (T, row-major): set as parameters with the online
        corrections off, they correct the field as the parameters and the online corrections
        do now. None while no online correction applies.
        """
        online = self._mag_online()
        if not online:
            return None
        mag_cal = self.front.mag_cal
        return compose_calibration(([mag_cal] if mag_cal else []) + online)

    def mag_online_state(self) -> tuple[bool, bool]:
        """Return whether an online correction applies, and whether the ellipsoid does."""
        ell = self.front.ellipsoid
        return bool(self._mag_online()), ell is not None and ell.cal_rows is not None

    def _mag_online(self) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """Return the online corrections that apply, in the order applied (T, row-major)."""
        ell, iron = self.front.ellipsoid, self.front.hard_iron
        return [c for c in (ell and ell.cal_rows,
                            iron and any(iron.offset) and (iron.offset, IDENTITY3)) if c]

    @property
    def counters(self) -> list[int]:
        """Rejections so far, indexed by :class:`~.estimate.Reject`."""
        return self.front.state.counters

    @property
    def status(self) -> Status:
        """The filter's :class:`~.estimate.Status`."""
        return self.front.state.status

    @property
    def at_rest(self) -> bool:
        """Whether the rest detector reports a stand-still after the latest IMU sample."""
        return self.front.state.at_rest

    @property
    def aligned(self) -> bool:
        """Whether the estimate is good enough to publish."""
        return self.front.state.status == Status.RUNNING

    def get_state(self) -> tuple[Any, Any]:
        """Return a deep copy of ``(model state, front-end state)``."""
        return copy.deepcopy((self.state, self.front.state))

    def set_state(self, state: tuple[Any, Any]) -> None:
        """Replace the state with one from :meth:`get_state` (a copy is taken)."""
        self.state, self.front.state = copy.deepcopy(state)

    def checkpoint(self) -> tuple[Any, Any, Any, Any]:
        """Return a copy of everything that decides the next outputs, for :meth:`restore`.

        :meth:`get_state` and the online iron tests' samples, sums and decisions.
        """
        f = self.front
        return copy.deepcopy((self.state, f.state, f.hard_iron, f.ellipsoid))

    def restore(self, checkpoint: tuple[Any, Any, Any, Any]) -> None:
        """Go back to a :meth:`checkpoint` (a copy is taken)."""
        f = self.front
        self.state, f.state, f.hard_iron, f.ellipsoid = copy.deepcopy(checkpoint)

    # -- array views of the estimate -----------------------------------------------------------

    def quaternion(self) -> Array:
        """Return ``q_wb`` as ``[w, x, y, z]``."""
        return np.array(self.state.q)

    def gyro_bias(self) -> Array:
        """Return the gyroscope-bias estimate (rad/s, body frame)."""
        return np.array(self.state.b)

    def angular_rate(self) -> Array:
        """Return the latest bias-corrected body rate (rad/s)."""
        return np.array(self.state.omega)

    def orientation_covariance(self) -> Array:
        """Return the 3×3 covariance (rad²) of the attitude error about the world x, y, z axes."""
        return np.array(self.attitude_cov_rows())

    # -- hooks (called by the front end and run_batch) -----------------------------------------

    @abstractmethod
    def _initial_state(self) -> Any:
        """Return the model's state before the first sample."""

    @abstractmethod
    def align(self, t: float, gyr: tuple[float, float, float],
              acc: tuple[float, float, float]) -> None:
        """Start from the first sample (rad/s, m/s²): attitude from ``acc``, prior covariance."""

    @abstractmethod
    def realign(self, t: float, gyr: tuple[float, float, float],
                acc: tuple[float, float, float]) -> None:
        """After a gap: keep the nominal state and the biases' variances, widen the rest."""

    @abstractmethod
    def attitude_variances(self) -> tuple[float, float, float]:
        """Return the variances (rad²) of the attitude error about world x, y, z."""

    @abstractmethod
    def attitude_cov_rows(self) -> Any:
        """Return the 3×3 attitude covariance as rows (what ``numpy`` assigns from)."""

    @abstractmethod
    def heading_prior(self, jx: float, jy: float) -> float:
        """Return ``H P Hᵀ`` (rad²) of the heading row ``H = [jx, jy, 1, 0, …]``; keep ``P Hᵀ``."""

    @abstractmethod
    def widen_heading(self, var: float) -> None:
        """Add ``var`` (rad²) to the heading's variance (the reference field was re-learnt)."""

    @abstractmethod
    def heading_fuse(self, z: float, sv: float) -> float:
        """Fuse the heading innovation ``z`` (rad, variance ``sv``); return its correction (rad).

        A Schmidt ("consider") update: the tilt is not corrected by the magnetometer (heading
        only), yet its uncertainty is counted in ``sv``.
        """
