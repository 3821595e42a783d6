"""The ROS 2 node for real: rclpy, Fast DDS on loopback, a private domain per test run.

* live equals offline: the node started as its own process the way `ros2 run` finds it, the
  bundled sample published into it, every output compared with `replay`'s;
* parameters: params files that must stop start-up, live changes accepted or refused;
* bad input through the node: it survives, counts it in /diagnostics, and its state is the one
  it would have had without the bad messages.
"""

import math
import signal
import time

import numpy as np
from scipy.spatial.transform import Rotation
import pytest

from bagtools import imu_raw, mag_raw
from conftest import import_rclpy, import_tf2_msgs, install_env, ros2_run_path
from orientation_estimator.ros import cdr
from orientation_estimator.tools.demo import SAMPLE
from orientation_estimator.eval.live import play, read_raw, spin_until, start_node
from orientation_estimator.ros.params import (load_params_file, ros_params_files,
                                              shipped_params_file)
from orientation_estimator.ros.pipeline import Pipeline
from orientation_estimator.tools.playback import replay_bag

rclpy = import_rclpy()

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu, MagneticField  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from orientation_estimator.ros.node import (QUEUE_DEPTH, OrientationEstimatorNode,  # noqa: E402
                                            StartupError, exit_summary, make_executor)

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module', autouse=True)
def _isolated(isolated_ros):
    """Every test here runs in the module's own ROS domain (see conftest.isolated_ros)."""


def run_live(install, bag, timeout=60, extra=()):
    """Start the installed node the way `ros2 run` does, play ``bag`` into it, stop it."""
    env = install_env(install)
    exe = ros2_run_path(env, 'orientation_estimator', 'orientation_estimator_node')
    params = install / 'share/orientation_estimator/config/orientation_estimator.yaml'
    msgs = read_raw(bag)
    proc = start_node(exe, params, env, extra)
    try:
        live = play(msgs, window=50, timeout=timeout)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    return msgs, live, params, out


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_live_node_equals_offline_replay(colcon_install, executor):
    # The `executor` parameter: both executors answer every message, as replay does, and stop
    # cleanly on SIGINT (run_live asserts exit code 0).
    msgs, live, params, out = run_live(colcon_install, SAMPLE,
                                       extra=['-p', f'executor:={executor}'])
    assert f'spinning on the {executor} executor' in out, out
    n = sum(1 for t, _ in msgs if t == '/imu/data_raw')
    assert live.imu_sent == n and len(live.imu_out) == n and live.odom_out == n, out
    offline = replay_bag(SAMPLE, load_params_file(params))
    q_live = np.array([cdr.decode_imu_orientation(r)[1] for r in live.imu_out])
    stamps = [cdr.decode_imu_orientation(r)[0] for r in live.imu_out]
    assert stamps == offline.stamps_ns
    # Same code, same order of fusion: equal to the last bit, not only to 1e-9.
    assert np.array_equal(q_live, np.array(offline.q))


# --- in-process nodes with a private context -----------------------------------------------

class Harness:
    """The node and a test peer in one executor, talking over DDS."""

    def __init__(self, args=None):
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=args)
        self.node = None
        self.node = OrientationEstimatorNode(params_files=ros_params_files(args or []),
                                             context=self.ctx)
        self.peer = rclpy.create_node('peer', context=self.ctx)
        # The executor the node's process uses (the `executor` parameter: events by default).
        self.ex = make_executor(self.node.pipeline.values['executor'], self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.peer)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_imu = self.peer.create_publisher(Imu, '/imu/data_raw', qos)
        self.pub_mag = self.peer.create_publisher(MagneticField, '/imu/mag', qos)
        self.out = []
        self.diag = []
        self.peer.create_subscription(Imu, '/imu/data', self.out.append, qos, raw=True)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, 10)
        self.wait(lambda: self.pub_imu.get_subscription_count() > 0
                  and self.peer.count_subscribers('/imu/data_raw') > 0, 10)

    def wait(self, cond, timeout=5.0):
        return spin_until(self.ex, cond, timeout)

    def send(self, items):
        """Publish (topic, raw) pairs one at a time, letting the node take each."""
        for topic, raw in items:
            (self.pub_imu if topic == 'imu' else self.pub_mag).publish(raw)
            before = self.node.pipeline.imu_in + self.node.pipeline.mag_in
            self.wait(lambda: self.node.pipeline.imu_in + self.node.pipeline.mag_in > before, 2)

    def close(self):
        self.ex.shutdown()
        if self.node is not None:
            self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def params_args(tmp_path, body, section='/**'):
    f = tmp_path / 'p.yaml'
    f.write_text(section + ':\n  ros__parameters:\n' + body)
    return ['--ros-args', '--params-file', str(f)]


@pytest.mark.parametrize('body,needle', [
    ('    gyro_noise_densty: 0.004\n', 'gyro_noise_densty'),
    ("    gyro_noise_density: 'fast'\n", 'gyro_noise_density'),
    ('    max_dt: 1000.0\n', 'max_dt'),
    ('    world_frame: nue\n', 'world_frame'),
    ('    use_mag: 3\n', 'use_mag'),
])
def test_bad_params_file_stops_startup_naming_the_key(tmp_path, body, needle):
    ctx = Context()
    args = params_args(tmp_path, body, section='orientation_estimator')
    rclpy.init(context=ctx, args=args)
    try:
        with pytest.raises(StartupError, match=needle):
            OrientationEstimatorNode(params_files=ros_params_files(args), context=ctx)
    finally:
        rclpy.try_shutdown(context=ctx)


def test_bad_params_file_exits_nonzero(colcon_install, tmp_path):
    env = install_env(colcon_install)
    exe = ros2_run_path(env, 'orientation_estimator', 'orientation_estimator_node')
    proc = start_node(exe, None, env, params_args(tmp_path, '    acc_noise_densty: 1.0\n',
                                                  '/**/orientation_estimator')[1:])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 1
    assert 'acc_noise_densty' in out


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_sigterm_stops_the_node_cleanly(colcon_install, executor):
    # launch escalates to SIGTERM; on either executor the node exits 0 and says what it did.
    env = install_env(colcon_install)
    exe = ros2_run_path(env, 'orientation_estimator', 'orientation_estimator_node')
    proc = start_node(exe, None, env, ['-p', f'executor:={executor}'])
    deadline = time.monotonic() + 30
    out = ''
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        out += line
        if 'spinning on the' in line:
            break
    proc.send_signal(signal.SIGTERM)
    rest, _ = proc.communicate(timeout=15)
    out += rest
    assert proc.returncode == 0, out
    assert f'spinning on the {executor} executor' in out and 'estimates out' in out, out


def test_live_parameter_changes(tmp_path):
    h = Harness(params_args(tmp_path, '    use_mag: true\n'))
    try:
        n = h.node
        r = n.set_parameters_atomically([Parameter('acc_noise_density', value=0.2),
                                         Parameter('mag_noise_density', value=2e-6)])
        assert r.successful
        assert n.pipeline.ekf.params.acc_noise_density == 0.2
        assert n.pipeline.ekf.params.mag_noise_density == 2e-6
        before = n.pipeline.ekf.params.acc_noise_density
        r = n.set_parameters_atomically([Parameter('acc_noise_density', value=0.3),
                                         Parameter('gyro_noise_density', value=-1.0)])
        assert not r.successful                           # one bad value refuses the batch
        assert n.pipeline.ekf.params.acc_noise_density == before
        r = n.set_parameters([Parameter('world_frame', value='ned')])[0]
        assert not r.successful and 'read-only' in r.reason
        r = n.set_parameters([Parameter('max_dt', value=1e9)])[0]
        assert not r.successful
    finally:
        h.close()


def test_mag_reference_dip_live_is_exactly_minus_100_or_a_dip():
    """Review ux21 L1: -50 was accepted (and meant "learn"), -2 refused against the range."""
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    try:
        n = OrientationEstimatorNode(context=ctx)
        d = n.describe_parameter('mag_reference_dip')
        assert d.additional_constraints == 'exactly -100 (learn it) or in [-1.5708, 1.5708]'
        assert d.floating_point_range[0].from_value == -100.0
        for bad in (-50.0, -2.0):
            r = n.set_parameters([Parameter('mag_reference_dip', value=bad)])[0]
            assert not r.successful and 'or exactly -100: learn it' in r.reason, r.reason
        assert n.set_parameters([Parameter('mag_reference_dip', value=1.1)])[0].successful
        assert n.pipeline.ekf.params.mag_reference_dip == 1.1
        assert n.set_parameters([Parameter('mag_reference_dip', value=-100.0)])[0].successful
        assert math.isnan(n.pipeline.ekf.params.mag_reference_dip)
        n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def good_stream(n=600, rate=100.0, t0=1_700_000_000_000_000_000):
    """Return a level, still IMU with a magnetometer, as (topic, raw) pairs."""
    out = []
    for k in range(n):
        ns = t0 + int(k * 1e9 / rate)
        out.append(('imu', imu_raw(ns, 'imu_link', [0.001, -0.002, 0.0005], [0.0, 0.0, 9.81])))
        out.append(('mag', mag_raw(ns, 'imu_link', [0.0, 19e-6, -44e-6])))
    return out


def test_bad_input_is_counted_and_never_corrupts_the_state(tmp_path):
    h = Harness(params_args(tmp_path, '    diagnostics_period: 0.2\n'))
    try:
        good = good_stream()
        t_bad = 1_700_000_000_000_000_000 + int(3.005e9)
        nan = math.nan
        bad = [
            ('imu', imu_raw(t_bad, 'imu_link', [nan, 0.0, 0.0], [0.0, 0.0, 9.81])),
            ('imu', imu_raw(t_bad, 'imu_link', [1e300, 0.0, 0.0], [0.0, 0.0, 9.81])),
            ('imu', imu_raw(t_bad, 'imu_link', [0.0, 1e6, 0.0], [0.0, 0.0, 9.81])),
            ('imu', imu_raw(t_bad, 'imu_link', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81],
                            gyr_cov0=-1.0)),
            ('imu', imu_raw(t_bad, 'other_frame', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81])),
            ('imu', imu_raw(0, 'imu_link', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81])),
            ('imu', imu_raw(t_bad - int(20e6), 'imu_link', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81])),
            ('mag', mag_raw(t_bad, 'imu_link', [0.0, 19.0, -44.0])),          # µT, not T
            ('mag', mag_raw(t_bad, 'imu_link', [0.0, 0.0, 0.0])),
            ('mag', mag_raw(t_bad, 'imu_link', [nan, 0.0, 0.0])),
            ('imu', b'\x00\x01\x00\x00garbage'),
        ]
        h.send(good[:600] + bad + good[600:])
        assert h.wait(lambda: len(h.out) >= 600, 10)
        ref = Pipeline(load_params_file(shipped_params_file()) | {'diagnostics_period': 0.2})
        for topic, raw in good:
            (ref.on_imu if topic == 'imu' else ref.on_mag)(raw)
        assert h.node.pipeline.ekf.state.q == ref.ekf.state.q
        assert h.node.pipeline.ekf.state.P == ref.ekf.state.P
        c = h.node.pipeline.counts
        for key in ('non_finite', 'implausible_value', 'no_angular_velocity',
                    'unexpected_frame', 'zero_stamp',
                    'out_of_order', 'mag_units', 'mag_zero', 'mag_non_finite', 'malformed'):
            assert c[key] >= 1, (key, dict(c))
        # Zero acceleration and acceleration "not provided" are gyro-only steps, not drops.
        # (Next on the timeline: 0.11 s after the last sample would be held, > 5 periods.)
        h.send([('imu', imu_raw(1_700_000_006_000_000_000, 'imu_link', [0.0, 0.0, 0.0],
                                [0.0, 0.0, 0.0])),
                ('imu', imu_raw(1_700_000_006_010_000_000, 'imu_link', [0.0, 0.0, 0.0],
                                [0.0, 0.0, 9.81], acc_cov0=-1.0))])
        assert h.wait(lambda: len(h.out) >= 602, 5)
        assert c['zero_acc'] == 1 and c['no_linear_acceleration'] == 1
        n = len(h.diag)
        assert h.wait(lambda: len(h.diag) > n, 5)
        # The window that saw the µT message says so; the totals keep it.
        seen = [d.status[0] for d in h.diag
                if 'window_mag_units' in {kv.key for kv in d.status[0].values}]
        assert len(seen) == 1 and seen[0].level == seen[0].WARN
        vals = {kv.key: kv.value for kv in h.diag[-1].status[0].values}
        assert int(vals['dropped_mag_units']) >= 1 and vals['status'] == 'running'
        for raw in h.out:
            _, q, _ = cdr.decode_imu_orientation(raw)
            assert all(math.isfinite(x) for x in q)
    finally:
        h.close()


def test_an_exception_in_a_callback_is_counted_and_the_node_keeps_running(tmp_path):
    h = Harness(params_args(tmp_path, '    use_mag: false\n'))
    try:
        pl = h.node.pipeline
        on_imu = pl.on_imu

        def broken(raw):                               # a bug hit by one message
            if pl.imu_in == 100:
                pl.imu_in += 1
                raise ZeroDivisionError('injected')
            return on_imu(raw)
        pl.on_imu = broken
        h.send([x for x in good_stream(200) if x[0] == 'imu'])
        assert pl.counts['internal_error'] == 1 and pl.imu_in == 200
        assert h.wait(lambda: len(h.out) == 199, 5), len(h.out)
    finally:
        h.close()


def test_time_going_backwards_resets_and_realigns(tmp_path):
    h = Harness(params_args(tmp_path, '    use_mag: false\n'))
    try:
        h.send([x for x in good_stream(300) if x[0] == 'imu'])
        assert h.node.pipeline.ekf.aligned
        h.send([x for x in good_stream(10, t0=1_600_000_000_000_000_000) if x[0] == 'imu'])
        assert h.node.pipeline.counts['resets'] == 1
        # the first RESTART_CONFIRM - 1 messages of the new timeline confirm it, then are
        # published late, before the fifth
        assert h.wait(lambda: len(h.out) == 310, 5), len(h.out)
        assert h.node.pipeline.counts['published_late'] == 4
        _, _, cov = cdr.decode_imu_orientation(h.out[300])
        assert cov[0] == -1.0                               # re-aligning: covariance unknown
    finally:
        h.close()


def test_sim_clock_jumping_back_resets(tmp_path):
    from rosgraph_msgs.msg import Clock
    h = Harness(params_args(tmp_path, '    use_sim_time: true\n    use_mag: false\n'))
    try:
        pub_clock = h.peer.create_publisher(Clock, '/clock', 10)
        h.wait(lambda: pub_clock.get_subscription_count() > 0, 5)
        # 0.5 s back (a /clock publisher's jitter, below BACKWARDS_RESET_NS): no reset; then
        # the bag looped: 102 s back, a reset.
        for ns, resets in ((1000 * 10**9, 0), (1002 * 10**9, 0), (1001_500_000_000, 0),
                           (900 * 10**9, 1)):
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(ns, 10**9)
            pub_clock.publish(c)
            h.wait(lambda: h.node.get_clock().now().nanoseconds == ns, 2)
            assert h.node.get_clock().now().nanoseconds == ns
            assert h.node.pipeline.counts['resets'] == resets, ns
    finally:
        h.close()


def test_reset_service_and_burst(tmp_path):
    h = Harness(params_args(tmp_path, '    use_mag: false\n'))
    try:
        cli = h.peer.create_client(Trigger, '/orientation_estimator/reset')
        assert cli.wait_for_service(timeout_sec=5)
        stream = [x for x in good_stream(3000, rate=1000.0) if x[0] == 'imu']
        for _, raw in stream:                           # a burst, faster than the filter
            h.pub_imu.publish(raw)
        pl = h.node.pipeline
        # The node's input queue keeps the newest QUEUE_DEPTH messages of the burst; each
        # message taken is answered, in stamp order, with the bytes the Pipeline gives offline
        # for the same messages, to the last bit.
        h.wait(lambda: False, 1.0)                      # let every queued message through
        n = len(h.out)
        assert QUEUE_DEPTH // 2 <= n <= QUEUE_DEPTH and pl.imu_in == pl.imu_out == n
        stamps = [cdr.decode_imu(bytes(m)).stamp_ns for m in h.out]
        by_stamp = {cdr.decode_imu(raw).stamp_ns: raw for _, raw in stream}
        assert stamps == sorted(stamps) and set(stamps) <= set(by_stamp)
        ref = Pipeline(pl.values)
        assert [ref.on_imu(by_stamp[t])[0] for t in stamps] == [bytes(m) for m in h.out]
        assert pl.ekf.estimate() == ref.ekf.estimate()
        fut = cli.call_async(Trigger.Request())
        assert h.wait(fut.done, 5)
        assert fut.result().success
        assert not h.node.pipeline.ekf.aligned and h.node.pipeline.counts['resets'] == 1
    finally:
        h.close()


def test_odometry_is_published_only_while_subscribed(tmp_path):
    from nav_msgs.msg import Odometry
    h = Harness(params_args(tmp_path, '    use_mag: false\n'))
    try:
        stream = [x for x in good_stream(400, rate=200.0) if x[0] == 'imu']
        ref = Pipeline(h.node.pipeline.values)
        expected = [ref.on_imu(raw) for _, raw in stream]
        h.send(stream[:200])                            # nobody subscribes to the odometry
        odom = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        h.peer.create_subscription(Odometry, '/odometry/imu', odom.append, qos, raw=True)
        assert h.wait(lambda: h.node.pub_odom.get_subscription_count() > 0, 5)
        assert odom == []
        h.send(stream[200:])
        h.wait(lambda: len(odom) >= 200, 5)
        # Not encoded while unsubscribed, yet the Imu output and the state are the same, and
        # from the subscription on every message has its odometry, byte for byte.
        assert [bytes(m) for m in h.out] == [e[0] for e in expected]
        assert [bytes(m) for m in odom] == [e[1] for e in expected[200:]]
        assert h.node.pipeline.ekf.estimate() == ref.ekf.estimate()
    finally:
        h.close()


@pytest.mark.broad
@pytest.mark.slow
def test_whole_broad_trial_live(colcon_install, broad_dir):
    bag = broad_dir / '01_undisturbed_slow_rotation_A'
    # Reliable subscriptions (qos_overrides): best effort lost 4 of 56940 messages once on a
    # loaded machine, and this test is about the node, not about DDS.
    rel = [f'qos_overrides./imu/{t}.subscription.reliability:=reliable'
           for t in ('data_raw', 'mag')]
    _, live, params, out = run_live(colcon_install, bag, timeout=120,
                                    extra=['-p', rel[0], '-p', rel[1]])
    assert len(live.imu_out) == live.imu_sent == 56940, out
    offline = replay_bag(bag, load_params_file(params))
    q_live = np.array([cdr.decode_imu_orientation(r)[1] for r in live.imu_out])
    q_off = np.array(offline.q)
    if "'mag_late'" not in out:
        assert np.array_equal(q_live, q_off), out
    else:
        # DDS does not order two topics: under load a magnetometer message can arrive after the
        # next IMU message, and the node (counting it as mag_late) fuses it one step later than
        # replay does. Then equal to well within the noise, not to the last bit.
        diff = np.abs(np.abs(np.einsum('ij,ij->i', q_live, q_off)) - 1.0).max()
        assert diff < 1e-9, out


def test_qos_overrides_apply():
    # qos_overrides.* were accepted and ignored: now they set the QoS (here: a reliable IMU
    # subscription, for a replay that must not lose a message), and the default stays best
    # effort, as sensor data are.
    from rclpy.qos import ReliabilityPolicy
    ctx = Context()
    override = 'qos_overrides./imu/data_raw.subscription.reliability:=reliable'
    rclpy.init(context=ctx, args=['--ros-args', '-p', override])
    try:
        n = OrientationEstimatorNode(context=ctx)
        assert n.sub_imu.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert n.sub_mag.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_namespace_and_remapping_apply_to_every_topic(tmp_path):
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '-r', '__ns:=/robot', '-r',
                                  'imu/data_raw:=driver/imu'])
    try:
        n = OrientationEstimatorNode(context=ctx)
        assert n.sub_imu.topic_name == '/robot/driver/imu'
        assert n.sub_mag.topic_name == '/robot/imu/mag'
        assert n.pub_imu.topic_name == '/robot/imu/data'
        assert n.pub_odom.topic_name == '/robot/odometry/imu'
        assert n.resolve_service_name(n.srv_reset.srv_name) == '/robot/orientation_estimator/reset'
        # Two nodes in two namespaces: distinct diagnostics names (a diagnostic_aggregator
        # keys on them), and the exit line names the node as such.
        assert n.diagnostic_status().name == '/robot/orientation_estimator: orientation filter'
        assert exit_summary(n).startswith('[/robot/orientation_estimator] 0 IMU and 0 ')
        n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_use_sim_time_drives_the_diagnostics_from_clock(tmp_path):
    from rosgraph_msgs.msg import Clock
    h = Harness(params_args(tmp_path, '    use_sim_time: true\n    diagnostics_period: 0.5\n'))
    try:
        assert h.node.get_parameter('use_sim_time').value is True
        pub_clock = h.peer.create_publisher(Clock, '/clock', 10)
        h.wait(lambda: pub_clock.get_subscription_count() > 0, 5)
        h.diag.clear()
        h.wait(lambda: False, 1.0)                 # no /clock yet: the timer does not fire
        assert not h.diag
        for k in range(1, 30):                      # 0.1 s of simulated time per step
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(1_700_000_000 * 10 + k, 10)
            c.clock.nanosec *= 100_000_000
            pub_clock.publish(c)
            h.wait(lambda: False, 0.02)
        assert h.wait(lambda: len(h.diag) > 0, 2)
        stamp = h.diag[-1].header.stamp
        assert 1_700_000_000 <= stamp.sec <= 1_700_000_003          # simulated, not wall time
        h.send(good_stream(200)[:200])                # the filter runs on header stamps
        assert h.wait(lambda: len(h.out) >= 100, 5)
    finally:
        h.close()


@pytest.mark.parametrize('reverse', [False, True])
def test_tf_is_broadcast_on_slash_tf_once_aligned(tmp_path, reverse):
    """A real /tf subscriber: one transform per aligned estimate, none before alignment."""
    TFMessage = import_tf2_msgs().TFMessage
    # publish_tf is left at its default (true, as in imu_filter_madgwick)
    h = Harness(params_args(tmp_path, f'    reverse_tf: {str(reverse).lower()}\n'))
    tfs = []
    try:
        h.peer.create_subscription(TFMessage, '/tf', tfs.append, QoSProfile(depth=1000))
        assert h.wait(lambda: h.peer.count_publishers('/tf') > 0, 5)
        h.send(good_stream(300))
        assert h.wait(lambda: len(h.out) >= 300, 10)
        aligned = [cdr.decode_imu_orientation(r) for r in h.out]
        aligned = [(ns, q) for ns, q, cov in aligned if cov[0] != -1.0]
        assert 0 < len(aligned) < 300                    # some estimates before alignment
        assert h.wait(lambda: len(tfs) >= len(aligned), 5)
        assert len(tfs) == len(aligned)
        parent, child = ('imu_link', 'odom') if reverse else ('odom', 'imu_link')
        for (ns, (w, x, y, z)), m in zip(aligned, tfs):
            t = m.transforms[0]
            assert (t.header.frame_id, t.child_frame_id) == (parent, child)
            assert t.header.stamp.sec * 10**9 + t.header.stamp.nanosec == ns
            r = t.transform.rotation
            sign = -1.0 if reverse else 1.0                  # the inverse: the conjugate
            assert (r.w, r.x, r.y, r.z) == (w, sign * x, sign * y, sign * z)
    finally:
        h.close()


def test_tf_reverse_is_the_inverse_transform():
    from scipy.spatial.transform import Rotation
    from orientation_estimator.ros.tf import transform
    q = Rotation.from_euler('xyz', [0.3, -0.5, 2.0])
    p = np.array([1.0, -2.0, 0.5])
    w_x_y_z = tuple(q.as_quat(scalar_first=True))
    t = transform(5, 'odom', 'imu', tuple(p), w_x_y_z, reverse=True)
    tr, rot = t.transform.translation, t.transform.rotation
    inv = Rotation.from_quat([rot.x, rot.y, rot.z, rot.w])
    assert np.allclose((inv * q).as_quat(canonical=True), [0, 0, 0, 1], atol=1e-12)
    assert np.allclose([tr.x, tr.y, tr.z], -q.inv().apply(p), atol=1e-12)
    assert (t.header.frame_id, t.child_frame_id) == ('imu', 'odom')


@pytest.mark.parametrize('model', ['orientation_rate', 'rigid_body'])
def test_every_model_runs_live_and_equals_offline(tmp_path, model):
    """The model parameter through the node: outputs bit-equal to the Pipeline offline."""
    from bagtools import TS, write_sim_bag
    from orientation_estimator.tools.sim import SimConfig

    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=8.0, rate=100.0, translation=0.5,
                                                    seed=3))
    msgs = [('imu' if t == '/imu/data_raw' else 'mag', raw) for t, raw in read_raw(bag)]
    h = Harness(params_args(tmp_path, f'    model: {model}\n    diagnostics_period: 0.2\n'))
    odom = []
    try:
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        from nav_msgs.msg import Odometry
        h.peer.create_subscription(Odometry, '/odometry/imu', odom.append, qos, raw=True)
        h.wait(lambda: h.peer.count_publishers('/odometry/imu') > 0, 5)
        h.send(msgs)
        n = sum(1 for t, _ in msgs if t == 'imu')
        assert h.wait(lambda: len(odom) >= n and len(h.out) >= n, 10), (len(odom), n)
        r = h.node.set_parameters([Parameter('model', value='orientation')])[0]
        assert not r.successful and 'read-only' in r.reason
    finally:
        h.close()
    pipe = Pipeline({'model': model, 'diagnostics_period': 0.2})
    offline = []
    for t, raw in msgs:
        if t == 'imu':
            o = pipe.on_imu(raw)
            if o is not None:
                offline.append(o[1])
        else:
            pipe.on_mag(raw)
    assert [bytes(x) for x in odom] == offline          # the same bytes, to the last bit
    last = TS.deserialize_cdr(bytes(odom[-1]), 'nav_msgs/msg/Odometry')
    pc = np.reshape(last.pose.covariance, (6, 6))
    tc = np.reshape(last.twist.covariance, (6, 6))
    e = pipe.ekf.estimate()
    o = last.pose.pose.orientation
    assert (o.w, o.x, o.y, o.z) == e.q
    R_wb = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()       # scipy: an oracle
    v = last.twist.twist
    if model == 'rigid_body':
        # Pose in the world frame, twist in the body frame (REP-105): v_b = R_wbᵀ v_w, and
        # the twist covariance [δv_b, δω] = B [δv_w, δω] Bᵀ with B = diag(R_wbᵀ, I).
        p = last.pose.pose.position
        assert (p.x, p.y, p.z) == e.position and np.linalg.norm(e.position) > 0.01
        assert np.allclose([v.linear.x, v.linear.y, v.linear.z], R_wb.T @ e.velocity,
                           rtol=0, atol=1e-12)
        assert np.linalg.norm(e.velocity) > 0.01
        assert np.array_equal(pc, e.pose_cov)
        B = np.eye(6)
        B[:3, :3] = R_wb.T
        assert np.allclose(tc, B @ e.twist_cov @ B.T, rtol=1e-9, atol=0)
        assert not np.allclose(tc[:3, :3], e.twist_cov[:3, :3], rtol=1e-3, atol=0)
    else:
        assert pc[0, 0] == pc[1, 1] == pc[2, 2] == tc[0, 0] == 1e6      # not estimated
        assert (v.linear.x, v.linear.y, v.linear.z) == (0.0, 0.0, 0.0)
        c = e.attitude_cov
        assert np.array_equal(pc[3:, 3:], [[c[0], c[1], c[2]], [c[1], c[3], c[4]],
                                           [c[2], c[4], c[5]]])
        assert np.array_equal(tc[3:, 3:].ravel(), e.rate_cov)
    assert (v.angular.x, v.angular.y, v.angular.z) == e.rate


NODE_VS_REPLAY = {
    'int_for_double': ('/**:\n  ros__parameters:\n    max_dt: 1\n    gravity: 10\n', []),
    'namespaced': ('/robot/orientation_estimator:\n  ros__parameters:\n    max_dt: 2.0\n'
                   '/**/orientation_estimator:\n  ros__parameters:\n    use_mag: false\n'
                   '/**:\n  ros__parameters:\n    camera_fps: 30\n', ['-r', '__ns:=/robot']),
    'madgwick': (None, ['-r', '__node:=imu_filter']),
    'typo_by_name': ('/robot/orientation_estimator:\n  ros__parameters:\n    max_dtt: 2.0\n',
                     ['-r', '__ns:=/robot']),
}


@pytest.mark.parametrize('case', sorted(NODE_VS_REPLAY))
def test_node_and_replay_read_params_files_alike(tmp_path, case):
    """One reader: the node and `replay` give the same values, warnings and errors."""
    from test_params import MADGWICK_YAML
    from orientation_estimator.ros.params import ParameterError, defaults, load_params_files
    text, remap = NODE_VS_REPLAY[case]
    f = tmp_path / 'p.yaml'
    f.write_text(text or MADGWICK_YAML)
    fqn = '/imu_filter' if case == 'madgwick' else (
        '/robot/orientation_estimator' if '__ns:=/robot' in remap else '/orientation_estimator')
    offline_warnings = []
    try:
        offline = {**defaults(), **load_params_files([str(f)], fqn, offline_warnings.append)}
    except ParameterError as exc:
        offline = str(exc)
    args = ['--ros-args', '--params-file', str(f), *remap]
    ctx = Context()
    rclpy.init(context=ctx, args=args)
    try:
        try:
            n = OrientationEstimatorNode(params_files=ros_params_files(args), context=ctx)
        except StartupError as exc:
            assert str(exc) == offline
            return
        assert n.get_fully_qualified_name() == fqn
        live = {k: n.get_parameter(k).value for k in defaults()}
        live = {k: list(v) if isinstance(defaults()[k], list) else v for k, v in live.items()}
        assert live == offline and n.pipeline.values == offline
        assert n.startup_warnings == offline_warnings
        n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def diag_status(h):
    return [d.status[0] for d in h.diag]


def stream_for(h, seconds, t0, imu=True, mag=True, rate=100.0):
    """Send a still 9D stream in real time for ``seconds``; return the next stamp."""
    end = time.monotonic() + seconds
    k = 0
    while time.monotonic() < end:
        ns = t0 + int(k * 1e9 / rate)
        if imu:
            h.pub_imu.publish(imu_raw(ns, 'imu_link', [0.001, -0.002, 0.0005],
                                      [0.0, 0.0, 9.81]))
        if mag:
            h.pub_mag.publish(mag_raw(ns, 'imu_link', [0.0, 19e-6, -44e-6]))
        h.wait(lambda: False, 1.0 / rate)
        k += 1
    return t0 + int(k * 1e9 / rate)


def test_diagnostics_return_to_ok_when_the_condition_clears(tmp_path):
    h = Harness(params_args(tmp_path, '    diagnostics_period: 0.25\n    use_mag: false\n'
                                      '    expected_frame_id: imu_link\n'))
    try:
        assert h.wait(lambda: len(h.diag) > 0, 5)
        first = h.diag[0].status[0]
        assert first.level == first.WARN and first.hardware_id == 'imu_link'
        t = stream_for(h, 1.5, 1_700_000_000_000_000_000, mag=False)
        assert diag_status(h)[-1].level == first.OK, diag_status(h)[-1]
        h.pub_imu.publish(imu_raw(t, 'imu_link', [math.nan, 0.0, 0.0], [0.0, 0.0, 9.81]))
        n = len(h.diag)
        t = stream_for(h, 1.5, t + 5_000_000, mag=False)
        after = diag_status(h)[n:]
        warned = [st for st in after if 'non_finite 1' in st.message]
        assert len(warned) == 1 and warned[0].level == first.WARN, after
        assert after[-1].level == first.OK, after[-1]                 # not latched
        vals = {kv.key: kv.value for kv in after[-1].values}
        assert vals['dropped_non_finite'] == '1'                     # the total stays
        assert 95.0 < float(vals['expected_imu_rate_hz']) < 105.0    # learned from stamps
    finally:
        h.close()


def test_9d_without_a_magnetometer_says_why(tmp_path):
    h = Harness(params_args(tmp_path, '    diagnostics_period: 0.25\n    mag_timeout: 0.5\n'))
    try:
        stream_for(h, 1.5, 1_700_000_000_000_000_000, mag=False)
        st = diag_status(h)[-1]
        assert st.level == st.WARN, st
        assert '/imu/mag' in st.message and 'use_mag: false' in st.message, st.message
    finally:
        h.close()


def test_every_imu_message_dropped_before_alignment_says_why(tmp_path):
    """Review ux21 M1 (repro B): the level said only "uninitialised"."""
    h = Harness(params_args(tmp_path, '    diagnostics_period: 0.25\n'
                                      '    expected_frame_id: base_imu\n'))
    try:
        stream_for(h, 1.0, 1_700_000_000_000_000_000)          # in imu_link
        st = diag_status(h)[-1]
        assert st.level == st.WARN, st
        assert st.message.startswith('uninitialised (orientation not yet valid); '), st.message
        assert 'input messages dropped' in st.message and 'unexpected_frame' in st.message
        assert 'mag_imu_not_fused' in st.message, st.message
        assert st.name == '/orientation_estimator: orientation filter'
    finally:
        h.close()


def test_stale_check_runs_on_the_node_clock(tmp_path):
    """A bag paused under use_sim_time is not stale: the ROS clock stopped too."""
    from rosgraph_msgs.msg import Clock
    h = Harness(params_args(tmp_path, '    use_sim_time: true\n    diagnostics_period: 0.2\n'
                                      '    use_mag: false\n'))
    try:
        pub_clock = h.peer.create_publisher(Clock, '/clock', 10)
        h.wait(lambda: pub_clock.get_subscription_count() > 0, 5)
        t0 = 1_700_000_000_000_000_000

        def play(k0, n):
            for k in range(k0, k0 + n):                  # 100 Hz of bag time
                ns = t0 + k * 10_000_000
                c = Clock()
                c.clock.sec, c.clock.nanosec = divmod(ns, 10**9)
                pub_clock.publish(c)
                h.pub_imu.publish(imu_raw(ns, 'imu_link', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81]))
                h.wait(lambda: False, 0.005)
        play(0, 100)
        h.wait(lambda: False, 2.0)                      # paused: 2 s of wall time
        n = len(h.diag)
        play(100, 60)
        assert len(h.diag) > n
        assert all(st.level != st.ERROR for st in diag_status(h)[n:]), diag_status(h)[n:]
    finally:
        h.close()
