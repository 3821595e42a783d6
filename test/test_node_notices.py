"""The node's outputs and messages that review ux23 found misleading, through real rclpy.

* M4: rigid_body's odometry before its first alignment;
* the log lines and diagnostics messages a user reads (frames, sim time, resets, refusals).
"""

import contextlib
import math

import pytest

from bagtools import imu_raw
from conftest import import_rclpy
import test_node as tn                               # (a module: its tests are not re-collected)

rclpy = import_rclpy()

from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from orientation_estimator.ros.odometry import UNKNOWN_VARIANCE  # noqa: E402
from orientation_estimator.ros import cdr  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module', autouse=True)
def _isolated(isolated_ros):
    """Every test here runs in the module's own ROS domain (see conftest.isolated_ros)."""


def imu_stream(n, rate=100.0, t0=1_700_000_000_000_000_000, gyr=(0.001, -0.002, 0.0005)):
    """Return ``n`` level IMU messages as (topic, raw) pairs."""
    return [('imu', imu_raw(t0 + int(k * 1e9 / rate), 'imu_link', list(gyr), [0.0, 0.0, 9.81]))
            for k in range(n)]


class _Log:
    """A stand-in for the node's logger that keeps what it is given."""

    def __init__(self):
        self.lines = []

    def info(self, m):
        self.lines.append(('info', m))

    def warning(self, m):
        self.lines.append(('warning', m))


@contextlib.contextmanager
def _bare_node(args=(), **kwargs):
    """Yield ``(node, log)``: a node on a private Context, its log lines kept in ``log``."""
    from rclpy.context import Context
    from orientation_estimator.ros.node import OrientationEstimatorNode
    ctx = Context()
    rclpy.init(context=ctx, args=list(args))
    try:
        n = OrientationEstimatorNode(context=ctx, **kwargs)
        log = _Log()
        n.get_logger = lambda: log
        try:
            yield n, log
        finally:
            n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_rigid_body_position_is_unknown_until_navigation_starts(tmp_path):
    """Review ux23 M4: before alignment the held origin was published with 1e-6 m²."""
    from nav_msgs.msg import Odometry
    h = tn.Harness(tn.params_args(tmp_path, '    use_mag: false\n    model: rigid_body\n'))
    try:
        odom = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        h.peer.create_subscription(Odometry, '/odometry/imu', odom.append, qos)
        assert h.wait(lambda: h.node.pub_odom.get_subscription_count() > 0, 5)
        h.send(imu_stream(400))
        assert h.wait(lambda: len(odom) >= 400 and len(h.out) >= 400, 10)
        assert h.node.pipeline.ekf.state.navigating
        valid = [cdr.decode_imu_orientation(r)[2][0] != -1.0 for r in h.out]
        before = [m for m, ok in zip(odom, valid) if not ok]
        after = [m for m, ok in zip(odom, valid) if ok]
        assert before and after
        for m in before:
            c = m.pose.covariance
            assert (c[0], c[7], c[14]) == (UNKNOWN_VARIANCE,) * 3, c[:15]
            assert all(c[6 * i + j] == 0.0 for i in range(6) for j in range(6)
                       if (i < 3 or j < 3) and i != j)             # no position cross terms
            assert (m.pose.pose.position.x, m.pose.pose.position.y) == (0.0, 0.0)
        # Navigating: the filter's own, finite and small at rest (the origin is set there).
        c = after[-1].pose.covariance
        assert 0.0 < c[0] < 1.0 and math.isfinite(c[14]), c[:15]
    finally:
        h.close()


@pytest.mark.parametrize('body,warned', [
    ('    world_frame: ned\n', True),
    ('    world_frame: nwu\n', True),
    ('    world_frame: ned\n    fixed_frame: odom_ned\n', False),
    ('    world_frame: nwu\n    fixed_frame: odom_ned\n', True),      # the wrong suffix
    ('    world_frame: ned\n    publish_tf: false\n', True),    # the odometry header too
    ('    world_frame: enu\n', False),
])
def test_non_enu_world_under_an_enu_frame_name_is_warned(tmp_path, body, warned):
    """Review ux23 M5: world_frame ned kept fixed_frame odom and broadcast NED on it, silently."""
    from orientation_estimator.ros.params import ros_params_files
    args = tn.params_args(tmp_path, body + '    use_mag: false\n')
    with _bare_node(args, params_files=ros_params_files(args)) as (n, _):
        w = n.frame_warning
        if warned:
            axes = n.pipeline.values['world_frame']
            frame = n.pipeline.values['fixed_frame']
            assert w is not None and f"'_{axes}' suffix" in w, w
            assert f'set fixed_frame: {frame}_{axes}' in w, w
        else:
            assert w is None, w


def capture_warnings(node):
    """Record the pipeline's warnings (still logged) and return the list."""
    seen, log = [], node.pipeline._warn_cb
    node.pipeline._warn_cb = lambda m: (seen.append(m), log(m))
    return seen


@pytest.mark.parametrize('nan_burst', [True, False])
def test_step_after_dropped_messages_is_not_called_a_stall(tmp_path, nan_burst):
    """Review ux23 L3: a NaN-gyro burst was then logged as "a stalled driver, a pause"."""
    h = tn.Harness(tn.params_args(tmp_path, '    use_mag: false\n'))
    try:
        warns = capture_warnings(h.node)
        stream = imu_stream(500)
        burst = [('imu', imu_raw(cdr.decode_imu(raw).stamp_ns, 'imu_link',
                                 [math.nan, 0.0, 0.0], [0.0, 0.0, 9.81]))
                 for _, raw in stream[200:400]]
        h.send(stream[:200] + (burst if nan_burst else []) + stream[400:410])
        assert h.node.pipeline.counts['non_finite'] == (200 if nan_burst else 0)
        # (README: NaN input is dropped before the filter, so the filter counts none)
        summary = h.node.pipeline.summary()
        assert summary['filter_non_finite'] == 0
        assert summary.get('dropped_non_finite', 0) == (200 if nan_burst else 0)
        assert summary['event_gap'] == summary['filter_gap'] == 1      # the same event
        step = [w for w in warns if w.startswith('IMU stamps stepped ahead by 2.010 s')]
        assert len(step) == 1, warns
        if nan_burst:
            assert 'over 200 IMU messages dropped in between' in step[0], step[0]
            assert 'not a stall' in step[0] and 'stalled driver' not in step[0], step[0]
        else:
            assert 'a stalled driver, a pause' in step[0], step[0]
    finally:
        h.close()


@pytest.mark.parametrize('sim_time', [True, False])
def test_sim_time_without_clock_is_warned(tmp_path, sim_time):
    """Review ux23 L1: under use_sim_time with no /clock the node said nothing."""
    from rosgraph_msgs.msg import Clock
    h = tn.Harness(tn.params_args(tmp_path, f'    use_sim_time: {str(sim_time).lower()}\n'
                                            '    use_mag: false\n'))
    try:
        warns = capture_warnings(h.node)
        stream = imu_stream(300)
        h.send(stream[:100])
        no_clock = [w for w in warns if 'no /clock is received' in w]
        assert len(no_clock) == (1 if sim_time else 0), warns
        if sim_time:
            assert 'ROS clock is still at 0' in no_clock[0]
            pub_clock = h.peer.create_publisher(Clock, '/clock', 10)
            h.wait(lambda: pub_clock.get_subscription_count() > 0, 5)
            c = Clock()
            c.clock.sec = 1_700_000_000
            pub_clock.publish(c)
            assert h.wait(lambda: h.node.get_clock().now().nanoseconds > 0, 5)
            h.send(stream[100:200])
            assert h.node._clock_started
    finally:
        h.close()


def test_resets_are_named_in_the_diagnostics_and_counted_in_the_log(tmp_path, monkeypatch):
    """Review ux23 L2: resets unnamed in the diagnostics, uncounted in the log.

    After ~/reset the diagnostics said only "aligning"; the throttled reset warning had no
    "(N so far)"; the count was published as dropped_resets.
    """
    from std_srvs.srv import Trigger
    from orientation_estimator.ros import pipeline
    monkeypatch.setattr(pipeline, 'WARN_PERIOD', 0.0)       # every warning reaches the log
    h = tn.Harness(tn.params_args(tmp_path, '    use_mag: false\n    diagnostics_period: 0.2\n'))
    try:
        warns = capture_warnings(h.node)
        cli = h.peer.create_client(Trigger, '/orientation_estimator/reset')
        assert cli.wait_for_service(timeout_sec=5)
        stream = imu_stream(300)
        h.send(stream[:100])
        for _ in range(2):
            fut = cli.call_async(Trigger.Request())
            assert h.wait(fut.done, 5) and fut.result().success
        assert [w for w in warns if w.startswith('filter reset')] == [
            'filter reset: reset service called',
            'filter reset: reset service called (2 so far)'], warns
        h.diag.clear()
        assert h.wait(lambda: len(h.diag) > 0, 5)
        st = h.diag[-1].status[0]
        assert st.level == st.WARN
        assert '2 filter resets, the last: reset service called' in st.message, st.message
        vals = {kv.key: kv.value for kv in st.values}
        assert vals['event_resets'] == '2' and 'dropped_resets' not in vals, vals
        h.send(stream[100:300])                     # the next windows: no reset, no reason
        h.diag.clear()
        assert h.wait(lambda: len(h.diag) > 0, 5)
        assert 'filter reset' not in h.diag[-1].status[0].message
    finally:
        h.close()


@pytest.mark.parametrize('bad,reason', [
    (math.nan, 'must be finite (it has a NaN or an infinity)'),
    (math.inf, 'must be finite (it has a NaN or an infinity)'),
    (20.0, 'has a value outside [-10.0, 10.0]'),
])
def test_gyro_matrix_refusal_names_the_reason(bad, reason):
    """Review ux23 L6: a NaN in gyro_matrix was refused as "outside [-10, 10]"."""
    from rclpy.parameter import Parameter
    with _bare_node() as (n, _):
        m = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, bad]
        r = n.set_parameters([Parameter('gyro_matrix', value=m)])[0]
        assert not r.successful and reason in r.reason, r.reason
        assert list(n.get_parameter('gyro_matrix').value) == n.pipeline.values['gyro_matrix']


@pytest.mark.parametrize('model', ['orientation', 'rigid_body'])
def test_a_live_change_the_model_does_not_read_is_noted(model):
    """Review ux23 L7: jerk_noise_density under model orientation: 'parameters changed' only."""
    from rclpy.parameter import Parameter
    with _bare_node(['--ros-args', '-p', f'model:={model}']) as (n, log):
        r = n.set_parameters_atomically([Parameter('jerk_noise_density', value=5.0),
                                         Parameter('acc_lowpass_tau', value=1.0),
                                         Parameter('gyro_noise_density', value=0.01)])
        assert r.successful
        notes = [m for level, m in log.lines if level == 'warning']
        if model == 'orientation':
            assert notes == ['the running model orientation does not read jerk_noise_density '
                             '(read by rigid_body): accepted, no effect'], log.lines
        else:
            assert notes == ['the running model rigid_body does not read acc_lowpass_tau '
                             '(read by orientation and orientation_rate): accepted, no '
                             'effect'], log.lines


def test_a_read_only_parameter_says_how_to_set_it():
    """Review ux23 L10: `ros2 param set ... model orientation` got rclpy's reason only."""
    from rclpy.parameter import Parameter
    with _bare_node() as (n, log):
        r = n.set_parameters([Parameter('model', value='rigid_body')])[0]
        assert not r.successful and 'read-only' in r.reason          # still refused (rclpy)
        assert n.pipeline.model == n.get_parameter('model').value
        assert ('warning', 'model is read-only (structural, read at start-up): restart the '
                'node with -p model:=rigid_body (or set it in its params file)') in log.lines
        assert '-p model:=... or a params file' in n.describe_parameter('model').description
        assert n.describe_parameter('model').read_only
        assert n.set_parameters([Parameter('gyro_noise_density', value=0.01)])[0].successful
        assert not [m for _, m in log.lines if 'read-only' in m and 'gyro' in m]
        # review23b: `ros2 param load` of the node's own params file sets every read-only key
        # to the value it has: 21 "restart the node" warnings, none needed
        log.lines.clear()
        n.set_parameters([Parameter('model', value=n.get_parameter('model').value),
                          Parameter('imu_topic', value=n.get_parameter('imu_topic').value)])
        assert not [m for _, m in log.lines if 'read-only' in m], log.lines


@pytest.mark.parametrize('model,expected', [('orientation', '0'), ('orientation_rate', '0'),
                                            ('rigid_body', 'nan')])
def test_acc_nis_mean_of_noiseless_input_is_zero_not_nan(tmp_path, model, expected):
    """Review ux23 L11: acc_nis_mean read nan when its sum was exactly 0 (noiseless input).

    rigid_body without acc_gate_chi2 computes no accelerometer NIS: NaN there is right.
    """
    h = tn.Harness(tn.params_args(tmp_path, f'    use_mag: false\n    model: {model}\n'
                                            '    diagnostics_period: 0.2\n'))
    try:
        h.send(imu_stream(200, gyr=(0.0, 0.0, 0.0)))
        assert h.node.pipeline.ekf.health().acc_updates > 0
        h.diag.clear()
        assert h.wait(lambda: len(h.diag) > 0, 5)
        vals = {kv.key: kv.value for kv in h.diag[-1].status[0].values}
        assert vals['acc_nis_mean'] == expected, vals['acc_nis_mean']
    finally:
        h.close()


@pytest.mark.parametrize('wall_stamps', [True, False])
def test_latency_is_measured_only_on_wall_clock_stamps(tmp_path, wall_stamps):
    """Review ux23 L9: what README says of latency_*: NaN (no sample) on bag-time stamps."""
    import time
    h = tn.Harness(tn.params_args(tmp_path, '    use_mag: false\n    diagnostics_period: 0.2\n'))
    try:
        for k in range(100):                        # stamped as sent (a live driver) or not
            ns = time.time_ns() if wall_stamps else 1_600_000_000_000_000_000 + k * 10**7
            h.send([('imu', imu_raw(ns, 'imu_link', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81]))])
        h.wait(lambda: False, 0.5)                  # the ticks after the last message
        vals = [{kv.key: kv.value for kv in d.status[0].values} for d in h.diag]
        assert sum(int(v['latency_samples']) for v in vals) == (100 if wall_stamps else 0)
        for v in vals:
            if v['latency_samples'] == '0':
                assert v['latency_p50_ms'] == v['latency_max_ms'] == 'nan', v
            else:
                assert 0.0 <= float(v['latency_p50_ms']) <= float(v['latency_max_ms']) < 1000.0
    finally:
        h.close()


def test_a_live_change_read_only_at_alignment_says_when_it_applies():
    """Review ux24 M1: `ros2 param set gyro_bias_init` said "successful" and changed nothing."""
    from rclpy.parameter import Parameter
    with _bare_node() as (n, log):
        r = n.set_parameters([Parameter('gyro_bias_init', value=[0.1, 0.0, 0.0])])[0]
        assert r.successful
        assert r.reason == ('gyro_bias_init applies at the next reset (a re-alignment keeps the '
                            'bias estimate); call the reset service to apply now (ros2 service '
                            'call /orientation_estimator/reset std_srvs/srv/Trigger)'), r.reason
        assert ('warning', r.reason) in log.lines
        r = n.set_parameters([Parameter('init_tilt_std', value=0.1)])[0]
        assert 'init_tilt_std applies at the next reset or re-alignment' in r.reason
        log.lines.clear()
        for p in (Parameter('gyro_noise_density', value=0.01),        # applies at once
                  Parameter('gyro_bias_init', value=[0.1, 0.0, 0.0])):  # unchanged
            r = n.set_parameters([p])[0]
            assert r.successful and r.reason == '', r.reason
        assert [m for level, m in log.lines if level == 'warning'] == []
        r = n.set_parameters([Parameter('mag_reference_norm', value=5e-5)])[0]
        assert 'mag_reference_norm applies at the next reset' in r.reason
        r = n.set_parameters([Parameter('mag_reference_dip', value=1.0)])[0]   # now both given
        assert r.successful and r.reason == '', r.reason


ALIGNMENT_CASES = [
    ('init_tilt_std', 'orientation'), ('init_heading_std', 'orientation_rate'),
    ('gyro_bias_init', 'orientation'), ('gyro_bias_init_std', 'rigid_body'),
    ('acc_bias_init_std', 'rigid_body'), ('mag_reference_time', 'orientation')]


@pytest.mark.parametrize('name,model', ALIGNMENT_CASES)
def test_alignment_keys_change_nothing_live_and_apply_at_a_reset(name, model):
    """The table behind the M1 note: a live change of each key has no effect until a reset."""
    import numpy as np
    from orientation_estimator.core import make_filter, run_batch
    from orientation_estimator.ros.params import defaults, ekf_params, validate
    from orientation_estimator.ros.schema import AT_ALIGNMENT
    from orientation_estimator.tools.sim import SimConfig, simulate
    assert name in AT_ALIGNMENT
    rec = simulate(SimConfig(duration=8.0, seed=2, translation=0.5))
    assert sorted(AT_ALIGNMENT) == sorted(n for n, _ in ALIGNMENT_CASES)
    base = validate({**defaults(), 'model': model})
    d = base[name]
    changed = validate({**base, name: [0.02, -0.01, 0.01] if isinstance(d, list) else 0.2 * d})
    half = len(rec.t) // 2                          # (the magnetometer at the IMU's stamps)

    def run(live, reset):
        f = make_filter(ekf_params(base))
        run_batch(f.params, rec.t[:half], rec.gyr[:half], rec.acc[:half], rec.t[:half],
                  rec.mag[:half], ekf=f)
        f.set_params(ekf_params(live))
        if reset:
            f.reset()
        r = run_batch(f.params, rec.t[half:], rec.gyr[half:], rec.acc[half:], rec.t[half:],
                      rec.mag[half:], ekf=f)
        return np.concatenate([np.asarray(r.q).ravel(), np.asarray(r.cov).ravel(),
                               np.asarray(r.bias).ravel()])
    # (a change re-discretises the process noise at once: equal to rounding, not bit for bit)
    assert np.allclose(run(changed, False), run(base, False), rtol=0.0, atol=1e-12)
    assert not np.allclose(run(changed, True), run(base, True), rtol=0.0, atol=1e-6)
