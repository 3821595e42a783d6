"""What every model shares, composed into each one: :class:`FrontEnd`.

Input checks (NaN, zero vectors, time order, gaps), calibration, the stand-still detector, the
accelerometer's world-frame tilt innovation with its low-pass, and the magnetometer's reference
learning, norm/dip tests, disturbance hold and heading gate. A model owns its nominal state and
covariance; the front end calls it back through the hooks of :class:`~.filter.Filter`
(``align``, ``realign``, ``attitude_variances``, ``heading_prior``, ``heading_fuse``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from numpy.typing import ArrayLike

from .estimate import Reject, Status
from .iron import apply_calibration, online_iron_tests
from .magdelay import DELAY_STD_DONE, learn_delay, rotate_on
from .magrest import MagRestCheck
from .restbias import RestBiasCheck
from .params import IDENTITY3, EkfCoefficients, EkfParams
from .rotation import up_body

if TYPE_CHECKING:                                  # only for the annotations
    from .filter import Filter

MAG_GATE_TAU = 0.4
"""Time constant (s) of the low-passed heading innovation that the magnetometer gate tests."""

MAG_REPEAT_WINDOW = 0.1
"""Seconds a reading bit-identical to the previous one is skipped as a repeat (a driver holds a
slower magnetometer's reading for one of its periods: 10 Hz and faster); unchanged for longer,
it is new: a constant field (a still sensor, quantised or noiseless) is still measured."""

MAG_FROZEN_TURN = 0.5
"""Radians the body may turn while the reading stays bit-identical before it is taken for a
frozen driver, no longer fused (a real field turns with the body: 45 µT over 0.5 rad is ~20 µT,
thousands of quantisation steps); reported in the diagnostics."""


@dataclass
class FrontState:
    """What the front end keeps between samples (time, detectors, magnetometer reference)."""

    status: Status = Status.UNINITIALISED
    t: float = math.nan
    dt: float = 0.01
    t_mag: float = math.nan
    t_mag_fused: float = -math.inf
    t_mag_disturbed: float = -math.inf
    mag_z_lp: float = 0.0
    dt_mag_last: float = 0.01
    gyr_lp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    acc_lp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rest_time: float = 0.0
    tilt_lp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    tilt_lp_ok: bool = False
    at_rest: bool = False
    acc_rejected: bool = False
    mag_rejected: bool = False
    mag_ref_norm: float = 0.0
    mag_ref_dip: float = math.nan
    mag_ref_sum: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    mag_ref_ok: bool = False
    mag_last: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # T, raw, the last
    t_mag_fresh: float = -math.inf           # s, when mag_last was taken as a new reading
    t_mag_seen: float = -math.inf            # s, the last magnetometer message
    mag_frozen_turn: float = 0.0             # rad the body turned since the reading changed
    counters: list[int] = field(default_factory=lambda: [0] * len(Reject))
    acc_nis_sum: float = 0.0
    acc_updates: int = 0
    mag_nis_sum: float = 0.0
    mag_updates: int = 0
    mag_delay: float = 0.0                   # s, the delay in use (parameter or estimate)
    delay_est: float = math.nan              # s, the online estimate once usable
    delay_std: float = math.inf              # s, standard error of the online estimate
    # t, the last raw field and rate, the time of the last restart, the low-passed r and g
    delay_lp: list[float] = field(default_factory=lambda: [math.nan] * 14)
    delay_off: tuple[float, float, float] = (0.0, 0.0, 0.0)   # the iron offset of delay_lp
    # the block's r·g, g·g, time; over the blocks: Σw, Σw·d, Σw·d², count (w = g·g)
    delay_sums: list[float] = field(default_factory=lambda: [0.0] * 7)
    mag_rest: MagRestCheck = field(default_factory=MagRestCheck)   # the field's rest check
    rest_bias: RestBiasCheck = field(default_factory=RestBiasCheck)   # the bias's rest check
    mag_online_changes: int = 0              # online iron corrections applied, changed, dropped


class FrontEnd:
    """The checks and detectors every model runs, with their state (:class:`FrontState`)."""

    def __init__(self, params: EkfParams) -> None:
        self.params = params
        self.state = FrontState()
        self.reset()

    def reset(self) -> None:
        """Forget everything but the parameters."""
        p = self.params
        self.state = s = FrontState()
        self.hard_iron = None
        self.ellipsoid = None
        self.set_params(p)
        s.mag_ref_norm = p.mag_reference_norm
        s.mag_ref_dip = p.mag_reference_dip
        s.mag_ref_ok = p.mag_reference_norm > 0 and not math.isnan(p.mag_reference_dip)

    def set_params(self, p: EkfParams) -> None:
        """Derive what the hot path needs from ``p`` (coefficients, calibration)."""
        self.params = p
        self.coef = EkfCoefficients.of(p)
        self.acc_cal = (p.acc_offset, p.acc_matrix) if (
            any(p.acc_offset) or p.acc_matrix != IDENTITY3) else None
        self.gyr_cal = ((0.0, 0.0, 0.0), p.gyro_matrix) if p.gyro_matrix != IDENTITY3 else None
        cal = (tuple(p.mag_hard_iron), tuple(p.mag_soft_iron)) if (
            any(p.mag_hard_iron) or tuple(p.mag_soft_iron) != IDENTITY3) else None
        # A new calibration: the online tests' samples and corrections, and the reference, were
        # of the field the old one gave (its online correction, set as these parameters while
        # applied, would otherwise apply twice).
        new_cal, self.mag_cal = cal != getattr(self, 'mag_cal', cal), cal
        self.hard_iron, self.ellipsoid, relearn = online_iron_tests(
            p, None if new_cal else getattr(self, 'hard_iron', None),
            None if new_cal else getattr(self, 'ellipsoid', None), self.state.mag_ref_ok)
        relearn = relearn or (new_cal and self.state.mag_ref_ok)
        s = self.state
        s.mag_delay = (s.delay_est if p.mag_delay_online and not math.isnan(s.delay_est)
                       else p.mag_delay)
        if relearn and (p.mag_reference_norm <= 0 or math.isnan(p.mag_reference_dip)):
            self._clear_reference()
        s.mag_online_changes += 1

    def accept_imu(self, model: Filter, t: float, gyr: ArrayLike, acc: ArrayLike | None
                   ) -> tuple[float, ...] | bool:
        """Apply the checks every model shares to one IMU sample (calibration, NaN, time).

        Returns ``(dt, gx, gy, gz, ax, ay, az, |acc|²)`` to go on with, or the bool that
        ``update_imu`` returns: the first sample aligns ``model``, a gap re-aligns it.
        """
        s = self.state
        gx, gy, gz = float(gyr[0]), float(gyr[1]), float(gyr[2])
        if self.gyr_cal is not None:
            gx, gy, gz = apply_calibration(self.gyr_cal, gx, gy, gz)
        if acc is None:
            if s.status == Status.UNINITIALISED:
                return False
            ax = ay = az = 0.0
        else:
            ax, ay, az = float(acc[0]), float(acc[1]), float(acc[2])
            if self.acc_cal is not None:
                ax, ay, az = apply_calibration(self.acc_cal, ax, ay, az)
        if not math.isfinite(gx + gy + gz + ax + ay + az + t):
            s.counters[Reject.NON_FINITE] += 1
            return False
        an2 = ax * ax + ay * ay + az * az
        if s.status == Status.UNINITIALISED:
            if an2 < 1e-6:
                s.counters[Reject.ZERO_VECTOR] += 1
                return False
            model.align(t, (gx, gy, gz), (ax, ay, az))
            s.t = t
            s.acc_lp = [ax, ay, az]
            s.gyr_lp = [gx, gy, gz]
            s.status = Status.ALIGNING
            return True
        dt = t - s.t
        if not dt > 0.0:
            s.counters[Reject.TIME_NOT_INCREASING] += 1
            return False
        if dt > self.params.max_dt:
            s.counters[Reject.GAP] += 1
            model.realign(t, (gx, gy, gz), (ax, ay, az))
            s.t = t
            s.rest_time = 0.0
            s.at_rest = False
            s.tilt_lp_ok = False
            s.status = Status.ALIGNING
            s.acc_lp = [ax, ay, az]
            s.gyr_lp = [gx, gy, gz]
            return True
        return dt, gx, gy, gz, ax, ay, az, an2

    def detect_rest(self, dt: float, gx: float, gy: float, gz: float, ax: float, ay: float,
                    az: float, b: list[float], bias_var: Callable | None = None) -> None:
        """Advance the stand-still detector by one sample (rad/s, m/s²; ``b`` the gyro bias).

        Sets ``state.at_rest`` after ``rest_min_duration`` below the thresholds, the bias's check
        passed (core/restbias.py; ``bias_var`` the model's bias variances) and in 9D the field's
        direction still (core/magrest.py); a sample without acceleration: gyro alone.
        """
        s, p = self.state, self.params
        s.dt = dt
        alpha = dt / (p.rest_filter_tau + dt)
        gl, al = s.gyr_lp, s.acc_lp
        gl[0] += alpha * (gx - gl[0])
        gl[1] += alpha * (gy - gl[1])
        gl[2] += alpha * (gz - gl[2])
        thg = p.rest_gyro_threshold * p.rest_gyro_threshold
        tha = p.rest_acc_threshold * p.rest_acc_threshold
        dg = (gx - gl[0]) ** 2 + (gy - gl[1]) ** 2 + (gz - gl[2]) ** 2
        if ax or ay or az:
            al[0] += alpha * (ax - al[0])
            al[1] += alpha * (ay - al[1])
            al[2] += alpha * (az - al[2])
            da = (ax - al[0]) ** 2 + (ay - al[1]) ** 2 + (az - al[2]) ** 2
        else:
            da = 0.0
        ng = (gl[0] - b[0]) ** 2 + (gl[1] - b[1]) ** 2 + (gl[2] - b[2]) ** 2
        if dg < thg and ng < thg and da < tha:
            s.rest_time += dt
            s.rest_bias.add(dt, gx, gy, gz, s.rest_time)
        else:
            s.rest_time = 0.0
        s.at_rest = s.rest_time >= p.rest_min_duration and (
            not (p.use_mag and p.rest_mag_check) or s.mag_rest.confirms(s.t, p.max_dt))
        if s.at_rest and not s.rest_bias.allows(
                b, bias_var, self.coef.rest_var, p, s.t, s.status == Status.RUNNING):
            s.rest_time, s.at_rest = 0.0, False      # a turn, not a rest (core/restbias.py)

    def tilt_innovation(self, dt: float, missing: bool, an2: float, ax: float, ay: float,
                        az: float, r00: float, r01: float, r02: float, r10: float, r11: float,
                        r12: float, r20: float, r21: float, r22: float
                        ) -> tuple[float, float, bool] | None:
        """Return the tilt innovation ``(z0, z1, low-passed)`` (rad, world x/y) or None.

        The specific force rotated into the world by ``R_wb`` (rows ``r..``) over g: its
        horizontal part is the tilt error for small errors, linear in the acceleration so that
        linear accelerations average out (and the 2nd-order low-pass removes the rest). None
        (counted) when the sample is missing, zero or fails the norm test.
        """
        s, p = self.state, self.params
        s.acc_rejected = True
        an = math.sqrt(an2)
        if missing:
            return None
        if an < 1e-3:
            s.counters[Reject.ZERO_VECTOR] += 1
            return None
        if abs(an - p.gravity) > p.acc_norm_tolerance:
            s.counters[Reject.ACC_NORM] += 1
            return None
        s.acc_rejected = False
        ig = self.coef.inv_gravity
        ux = (r00 * ax + r01 * ay + r02 * az) * ig
        uy = (r10 * ax + r11 * ay + r12 * az) * ig
        if s.status != Status.RUNNING:
            # Large errors while aligning: the exact rotation taking u onto +z.
            uz = (r20 * ax + r21 * ay + r22 * az) * ig
            sh = math.sqrt(ux * ux + uy * uy)
            scale = math.atan2(sh, uz) / sh if sh > 1e-9 else 1.0
            ux, uy = ux * scale, uy * scale
        z0, z1 = uy, -ux                           # rotation vector taking u onto +z
        lowpass = p.acc_lowpass_tau > 0.0 and s.status == Status.RUNNING
        if lowpass:
            lp = s.tilt_lp
            if not s.tilt_lp_ok:            # start the filter at the current signal
                lp[0] = lp[2] = z0
                lp[1] = lp[3] = z1
                s.tilt_lp_ok = True
            al = dt / (p.acc_lowpass_tau + dt)
            lp[0] += al * (z0 - lp[0])
            lp[1] += al * (z1 - lp[1])
            lp[2] += al * (lp[0] - lp[2])
            lp[3] += al * (lp[1] - lp[3])
            z0, z1 = lp[2], lp[3]
        return z0, z1, lowpass

    def tilt_lowpass_correct(self, d0: float, d1: float) -> None:
        """Correct the filtered tilt error by the applied correction (same world frame)."""
        lp = self.state.tilt_lp
        lp[0] -= d0
        lp[1] -= d1
        lp[2] -= d0
        lp[3] -= d1

    def update_status(self, model: Filter) -> None:
        """ALIGNING → RUNNING once the tilt (and in 9D the heading and the field) are known."""
        s, p = self.state, self.params
        if s.status != Status.ALIGNING:
            return
        vx, vy, vz = model.attitude_variances()
        lim = p.aligned_tilt_std ** 2
        ok = vx < lim and vy < lim
        if p.use_mag:
            ok = ok and vz < p.aligned_heading_std ** 2 and s.mag_ref_ok
        if ok:
            s.status = Status.RUNNING

    def update_mag(self, model: Filter, t: float, mag: ArrayLike) -> bool:
        """Test one magnetometer sample ``mag`` (T, body); fuse its heading into ``model``.

        Returns whether it was used; the reasons for not using it are counted.
        """
        s, p = self.state, self.params
        if not p.use_mag:
            return False
        mx, my, mz = float(mag[0]), float(mag[1]), float(mag[2])
        if not math.isfinite(mx + my + mz):
            s.counters[Reject.NON_FINITE] += 1
            return False
        if mx * mx + my * my + mz * mz < 1e-18:
            # A zero reading is a sensor or driver fault, tested before the calibration and the
            # online corrections turn it into their offset (-M b: then counted by the norm test,
            # or before the reference was learnt, learnt into it), and before the repeat test.
            s.counters[Reject.ZERO_VECTOR] += 1
            return False
        # A value bit-identical to the previous one is no new measurement (a driver repeating a
        # slower magnetometer at the IMU rate: 29 % of BROAD's samples): fused again it counts
        # twice and, in motion, is stale by its age (folded into the delay estimate then). A
        # field unchanged while the sensor turned is a frozen driver, not a field.
        repeat = mx == s.mag_last[0] and my == s.mag_last[1] and mz == s.mag_last[2]
        if repeat:
            w = model.state.omega
            dtm = t - s.t_mag_seen
            if 0.0 < dtm <= p.max_dt:
                s.mag_frozen_turn += math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * dtm
        else:
            s.mag_last = (mx, my, mz)
            s.mag_frozen_turn = 0.0
        s.t_mag_seen = t
        if repeat and (0.0 <= t - s.t_mag_fresh < MAG_REPEAT_WINDOW
                       or s.mag_frozen_turn > MAG_FROZEN_TURN):
            s.counters[Reject.MAG_REPEATED] += 1
            return False
        s.t_mag_fresh = t
        if p.rest_mag_check and s.mag_rest.update(t, mx, my, mz, s.rest_time, p.max_dt):
            s.rest_time, s.at_rest = 0.0, False      # a turn, not a rest (core/magrest.py)
        if self.mag_cal is not None:
            mx, my, mz = apply_calibration(self.mag_cal, mx, my, mz)
        raw = (mx, my, mz)
        ell = self.ellipsoid
        nonzero = mx * mx + my * my + mz * mz > 1e-18     # the iron tests skip a zero sample
        if ell is not None and nonzero:
            # A body-fixed ellipsoid (soft and hard iron), where evidenced (BodyEllipsoidTest);
            # update() returns at once between its samples (10 per second).
            if t >= ell.t_next and s.status != Status.UNINITIALISED:
                if ell.update(t, raw, model.state.q):
                    s.delay_lp[0] = math.nan           # the field jumped: differentiate afresh
                    s.mag_online_changes += 1
                if ell.relearn > 0.0:
                    # A new correction: the sphere test starts afresh on the corrected field
                    # and the reference is learnt again from it.
                    if self.hard_iron is not None:
                        self.hard_iron = self.hard_iron.fresh()
                    self._forget_reference(model, ell.relearn)
            if ell.cal_rows is not None:
                mx, my, mz = apply_calibration(ell.cal_rows, mx, my, mz)
        iron_in = (mx, my, mz)
        iron = self.hard_iron
        if iron is not None and nonzero:
            # A body-fixed offset, where the windowed sphere fits evidence one (BodyIronTest).
            # Between its samples (20 per second) inside a window, update() returns at once.
            if not (t < iron.t_next and t < iron.t0 + iron.window):
                o, ro = iron.offset, iron.ref_offset
                iron.update(t, (mx, my, mz), s.mag_ref_norm if s.mag_ref_ok else 0.0,
                            up_body(model.state.q))
                if (iron.offset != o and any(iron.offset) and ell is not None
                        and not ell.supports(iron.offset)):
                    # Not evidenced beside the ellipsoid: the offset before it stays.
                    iron = self.hard_iron = iron.fresh()
                    iron.offset, iron.ref_offset = o, ro
                if iron.relearn > 0.0:
                    self._forget_reference(model, iron.relearn)
            o = iron.offset
            mx, my, mz = mx - o[0], my - o[1], mz - o[2]
            if o != s.delay_off:
                s.delay_off = (o[0], o[1], o[2])
                s.mag_online_changes += 1
                s.delay_lp[0] = math.nan           # the field jumped: differentiate afresh
        if (p.mag_delay_online and s.delay_std >= DELAY_STD_DONE
                and s.status != Status.UNINITIALISED):
            if s.at_rest:
                s.delay_lp[0] = math.nan           # no information at rest: restart after it
            else:
                learn_delay(s, p, model.state.omega, t, mx, my, mz)
        if s.mag_delay != 0.0:
            mx, my, mz = rotate_on(s.mag_delay, model.state.omega, mx, my, mz)
        mn = math.sqrt(mx * mx + my * my + mz * mz)
        if mn < 1e-9:
            s.counters[Reject.ZERO_VECTOR] += 1
            return False
        if s.status == Status.UNINITIALISED:
            s.counters[Reject.MAG_BEFORE_ALIGNED] += 1
            return False
        q0, q1, q2, q3 = model.state.q
        # World-frame field: rows of R_wb applied to m.
        wx = ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * mx + 2 * (q1 * q2 - q0 * q3) * my
              + 2 * (q1 * q3 + q0 * q2) * mz)
        wy = (2 * (q1 * q2 + q0 * q3) * mx + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * my
              + 2 * (q2 * q3 - q0 * q1) * mz)
        wz = (2 * (q1 * q3 - q0 * q2) * mx + 2 * (q2 * q3 + q0 * q1) * my
              + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * mz)
        hn = math.sqrt(wx * wx + wy * wy)
        dip = math.atan2(-wz, hn)
        s.mag_rejected = True
        if not s.mag_ref_ok:
            vx, vy, _ = model.attitude_variances()
            lim = p.aligned_tilt_std ** 2
            if not (vx < lim and vy < lim):
                s.counters[Reject.MAG_BEFORE_ALIGNED] += 1
                return False
            self._learn_mag_reference(mn, dip)
            if iron is not None:
                iron.note_reference(iron_in)
            if ell is not None:
                ell.note_reference(raw)
        elif abs(mn / s.mag_ref_norm - 1.0) > p.mag_norm_tolerance:
            s.counters[Reject.MAG_NORM] += 1
            s.t_mag_disturbed = t
            return False
        elif abs(dip - s.mag_ref_dip) > p.mag_dip_tolerance:
            s.counters[Reject.MAG_DIP] += 1
            s.t_mag_disturbed = t
            return False
        elif t - s.t_mag_disturbed < p.mag_disturbance_hold:
            # Norm and dip look right again, but the field was disturbed a moment ago.
            s.counters[Reject.MAG_HOLD] += 1
            return False
        if hn < 1e-9:
            return False
        # Heading error: the world z rotation taking the horizontal field onto north (+y).
        z = math.atan2(wx, wy)
        dt_m = self._mag_interval(t)
        r = self.coef.mag_var / (dt_m * hn * hn)
        # H = [jx, jy, 1, 0, ...]: through the dip, a tilt error moves the horizontal field
        # too (tilt along the field's horizontal direction n: jx, jy = tan(dip) n). Once the
        # reference is known, H is taken there (north along +y, the reference dip) rather than
        # at the estimated field: at the estimate, a heading error leaks into jx and the filter
        # gains tilt information it does not have; with rigid_body (whose tilt is held only
        # weakly) the Monte Carlo attitude NEES was 10.6 that way and 2.7 this way.
        if s.mag_ref_ok:
            hph = model.heading_prior(0.0, math.tan(s.mag_ref_dip))
        else:
            tn = -wz / (hn * hn)
            hph = model.heading_prior(tn * wx, tn * wy)
        sv = hph + r
        nis = z * z / sv
        if p.mag_heading_gate > 0 and s.status == Status.RUNNING:
            # The gate looks at the heading innovation low-passed over about a second: a
            # consistent offset is a disturbed field that passed the norm and dip tests, while
            # sample-to-sample noise is not. Beyond the gate (or 3σ of the heading, if larger)
            # the sample is not fused; after mag_gate_timeout without a fused sample the gate
            # opens, so that a heading that really drifted can be corrected.
            zl = s.mag_z_lp + dt_m / (MAG_GATE_TAU + dt_m) * (z - s.mag_z_lp)
            s.mag_z_lp = zl
            if (zl * zl > max(self.coef.heading_gate2, 9.0 * hph)
                    and t - s.t_mag_fused < p.mag_gate_timeout):
                s.counters[Reject.MAG_GATE] += 1
                return False
        else:
            s.mag_z_lp = 0.0
        d2 = model.heading_fuse(z, sv)
        s.mag_rejected = False
        s.t_mag_fused = t
        s.mag_z_lp -= d2
        s.mag_nis_sum += nis
        s.mag_updates += 1
        if s.status != Status.RUNNING:
            self.update_status(model)
        return True

    def _mag_interval(self, t: float) -> float:
        """Return the time since the previous magnetometer sample (the IMU's dt if unknown)."""
        s = self.state
        dt = t - s.t_mag
        s.t_mag = t
        if not (dt > 0.0) or dt > self.params.max_dt:
            dt = s.dt
        s.dt_mag_last = dt
        return dt

    def _forget_reference(self, model: Filter, variance: float) -> None:
        """Learn the reference again, corrected: it was learnt with a distortion now found.

        The heading was aligned to the disturbed field: its variance is widened by
        ``variance`` (rad²), the heading change the correction can have caused, so that the
        corrected field is followed at once instead of being gated as a disturbance.
        """
        model.widen_heading(variance)
        self._clear_reference()

    def _clear_reference(self) -> None:
        """Forget the reference and the iron tests' samples of it (learnt anew from the next)."""
        s = self.state
        for test in (self.hard_iron, self.ellipsoid):
            if test is not None:
                test.relearn = 0.0
                test.ref_sum = [0.0, 0.0, 0.0, 0.0]
        s.mag_ref_sum = [0.0, 0.0, 0.0]
        s.mag_ref_ok = False

    def _learn_mag_reference(self, norm: float, dip: float) -> None:
        s, p = self.state, self.params
        acc = s.mag_ref_sum
        acc[0] += norm
        acc[1] += dip
        acc[2] += 1.0
        s.mag_ref_norm = p.mag_reference_norm if p.mag_reference_norm > 0 else acc[0] / acc[2]
        s.mag_ref_dip = acc[1] / acc[2] if math.isnan(p.mag_reference_dip) else p.mag_reference_dip
        if acc[2] >= max(1.0, p.mag_reference_time / s.dt_mag_last):
            s.mag_ref_ok = True
