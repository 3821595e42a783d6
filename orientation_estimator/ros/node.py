"""``orientation_estimator_node``: the ROS 2 node, a thin rclpy layer over :mod:`.pipeline`.

Subscribes ``imu/data_raw`` (sensor_msgs/Imu) and ``imu/mag`` (sensor_msgs/MagneticField),
publishes ``imu/data`` (sensor_msgs/Imu), ``odometry/imu`` (nav_msgs/Odometry) and
``/diagnostics``; the names match imu_filter_madgwick's, so the node drops in for it. Messages
are taken and published as serialised bytes, through the same code as ``replay``.

    ros2 run orientation_estimator orientation_estimator_node --ros-args \
        --params-file config/orientation_estimator.yaml
"""

from __future__ import annotations

from . import blas_threads  # noqa: F401 (before numpy: one BLAS thread, see the module)

import array
import signal
import sys
import time
from collections import deque
from typing import Any, Callable, Sequence

import numpy as np

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (FloatingPointRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import Imu, MagneticField
from std_srvs.srv import Trigger

from .diagnostics import Diagnostics
from .params import (BY_NAME, NODE_NAME, ROS_KEYS, SCHEMA, ParameterError, defaults,
                     file_entries, file_sources, resolve, ros_params_files, validate)
from .pipeline import Pipeline
from .schema import AT_ALIGNMENT, READ_BY, RESET_HINT, alignment_notes
from .tf import make_broadcaster, transform
from .timeline import BACKWARDS_RESET_NS
from .world import frame_convention_warning

QUEUE_DEPTH = 200
"""Depth of the input and output queues (messages)."""

CLOCK_CHECK_EVERY = 50
"""IMU messages between two readings of the ROS clock until it has started (sim time)."""


class StartupError(RuntimeError):
    """Parameters that prevent the node from starting; the message names the key."""


def _descriptor(p) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.read_only:
        d.description += f' (read-only: set at start-up, -p {p.name}:=... or a params file)'
    elif p.name in AT_ALIGNMENT:
        d.description += f' (a live change applies at {AT_ALIGNMENT[p.name]})'
    if isinstance(p.default, list):
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    elif isinstance(p.default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(p.default, str):
        d.type = ParameterType.PARAMETER_STRING
        if p.choices:
            d.additional_constraints = 'one of: ' + ', '.join(p.choices)
    else:
        d.type = ParameterType.PARAMETER_DOUBLE
        if p.low is not None and p.high is not None:
            # rcl has one interval: it spans the "learn" value, the node's check does the rest
            low = p.low if p.learn is None else min(p.low, p.learn)
            d.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                         to_value=float(p.high), step=0.0)]
            if p.learn is not None:
                d.additional_constraints = (f'exactly {p.learn:g} (learn it) or in '
                                            f'[{p.low:g}, {p.high:g}]')
    return d


def _sensor_qos() -> QoSProfile:
    """Return the input subscriptions' QoS, sensor data's, at ``QUEUE_DEPTH``.

    A new profile per subscription: rclpy applies a QoS override to the object it is given.
    """
    return QoSProfile(depth=QUEUE_DEPTH, reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability,
                      history=qos_profile_sensor_data.history)


def _plain(v: Any) -> Any:
    """Return a parameter value with its array (rclpy's array.array, a tuple) as a list."""
    return list(v) if isinstance(v, (array.array, list, tuple)) else v


class OrientationEstimatorNode(Node):
    """The estimator node; construct it after ``rclpy.init``.

    ``params_files`` are the ``--params-file`` paths of its command line (see
    :func:`~.params.ros_params_files`): they tell keys addressed to this node by name (an
    unknown one stops start-up) from keys of a wildcard section (an unknown one is warned
    about). The values themselves come from rcl, as for any node.
    """

    def __init__(self, params_files: Sequence[str] = (), **kwargs: Any) -> None:
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        super().__init__(NODE_NAME, **kwargs)
        self._params_files = list(params_files)
        values = self._declare_all()
        self._tf = None
        self.pipeline = Pipeline(values, warn=self.get_logger().warning)
        v = self.pipeline.values
        # ROS's QoS overrides apply (qos_overrides.<topic>.<publisher|subscription>.<policy>,
        # e.g. reliability: reliable for a lossless replay), read once at start-up.
        qov = QoSOverridingOptions.with_default_policies
        self.pub_imu = self.create_publisher(Imu, v['output_imu_topic'], QUEUE_DEPTH,
                                             qos_overriding_options=qov())
        self.pub_odom = self.create_publisher(Odometry, v['odometry_topic'], QUEUE_DEPTH,
                                              qos_overriding_options=qov())
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # The magnetometer subscription is made first: when both have messages waiting, the
        # executor takes the magnetometer's first, so a magnetometer sample is never fused
        # later than in replay (the pipeline holds it until the next IMU sample).
        self.sub_mag = None
        if v['use_mag']:
            self.sub_mag = self.create_subscription(MagneticField, v['mag_topic'], self._on_mag,
                                                    _sensor_qos(), raw=True,
                                                    qos_overriding_options=qov())
        self.sub_imu = self.create_subscription(Imu, v['imu_topic'], self._on_imu, _sensor_qos(),
                                                raw=True, qos_overriding_options=qov())
        self.srv_reset = self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_pre_set_parameters_callback(self._before_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.diag = Diagnostics(self.pipeline, self.get_clock().now().nanoseconds,
                                v['expected_imu_rate'], v['mag_timeout'],
                                self.sub_mag.topic_name if self.sub_mag else v['mag_topic'])
        self._imu_topic = self.sub_imu.topic_name
        self._latency_ns: deque[int] = deque(maxlen=100_000)
        self._clock_started = False                  # the ROS clock seen past 0 (sim time)
        self.timer = self.create_timer(v['diagnostics_period'], self._publish_diagnostics)
        # Under use_sim_time a looped bag turns the ROS clock back: reset at once (a smaller
        # step back, /clock jitter, does not: the same threshold as the stamps).
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None,
                          min_backward=Duration(nanoseconds=-BACKWARDS_RESET_NS),
                          on_clock_change=False), post_callback=self._on_clock_jump)
        if v['publish_tf']:
            self._setup_tf()
        # (not in startup_warnings: those are the params files' reading, shared with replay)
        self.frame_warning = frame_convention_warning(v)
        if self.frame_warning:
            self.get_logger().warning(self.frame_warning)
        self.get_logger().info(
            f'estimating on {self.sub_imu.topic_name}'
            + (f' + {self.sub_mag.topic_name}' if self.sub_mag else ' (6D, no magnetometer)')
            + f' → {self.pub_imu.topic_name}, {self.pub_odom.topic_name}')

    # -- parameters ----------------------------------------------------------------------------

    def _declare_all(self) -> dict[str, Any]:
        """Check every override through :func:`~.params.resolve`, then declare the schema."""
        fqn = self.get_fully_qualified_name()
        wildcard, named = set(), set()
        holders: dict[str, list[str]] = {}           # key: the files that hold it
        for f in self._params_files:
            try:
                entries = file_entries(f, fqn, require=False)
            except ParameterError as exc:
                raise StartupError(str(exc)) from exc
            for k, _, by_name in entries:
                (named if by_name else wildcard).add(k)
                holders.setdefault(k, []).append(f)
        overrides = {}
        for name in self.list_parameters([], 0).names:
            if name in ROS_KEYS or name.startswith('qos_overrides.'):
                continue
            v = self.get_parameter(name).value
            overrides[name] = _plain(v)
        entries = [(k, v, k in named or k not in wildcard) for k, v in overrides.items()]
        sources = {k: 'command line (-p)' for k in overrides} | file_sources(holders)
        self.startup_warnings: list[str] = []

        def warn(message: str) -> None:
            self.startup_warnings.append(message)
            self.get_logger().warning(message)
        try:
            values = resolve(entries, warn, ', '.join(self._params_files), sources)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        for name in overrides:                       # re-declared below with descriptors
            self.undeclare_parameter(name)
        for p in SCHEMA:
            self.declare_parameter(p.name, values.get(p.name, p.default), _descriptor(p),
                                   ignore_override=True)
        return validate({**defaults(), **values})

    def _before_set_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """Log how to change a read-only parameter; rclpy then refuses it with its own reason."""
        for p in params:
            spec = BY_NAME.get(p.name)
            if spec is None or not spec.read_only:
                continue
            # (ros2 param load of the params file the node runs sets every key: no word then)
            if (self.has_parameter(p.name)
                    and _plain(self.get_parameter(p.name).value) == _plain(p.value)):
                continue
            self.get_logger().warning(
                f'{p.name} is read-only (structural, read at start-up): restart the node '
                f'with -p {p.name}:={p.value} (or set it in its params file)')
        return params

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in ROS_KEYS:
                continue
            spec = BY_NAME.get(p.name)
            if spec is None:
                return SetParametersResult(successful=False, reason=f'unknown parameter {p.name}')
            if spec.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} is read-only (structural)')
            changes[p.name] = list(p.value) if isinstance(spec.default, list) else p.value
        if not changes:
            return SetParametersResult(successful=True)
        before = self.pipeline.values
        try:
            self.pipeline.set_tunables(changes)
        except (ParameterError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.get_logger().info(f'parameters changed: {changes}')
        # (ros2 param load of the file the node runs sets every key: a note for changes only)
        changed = {k: v for k, v in changes.items() if _plain(before[k]) != _plain(v)}
        model = self.pipeline.model
        unread = sorted(k for k in changed if model not in READ_BY.get(k, (model,)))
        notes = []
        if unread:
            notes.append(f'the running model {model} does not read ' + ', '.join(
                f'{k} (read by {" and ".join(READ_BY[k])})' for k in unread)
                + ': accepted, no effect')
        later = alignment_notes({k: v for k, v in changed.items() if k not in unread},
                                self.pipeline.values)
        if later:
            notes.append('; '.join(later) + '; '
                         + RESET_HINT.format(node=self.get_fully_qualified_name()))
        for note in notes:
            self.get_logger().warning(note)
        self._set_notes = '; '.join(notes)
        return SetParametersResult(successful=True, reason=self._set_notes)

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Set parameters as rclpy does; a success's reason is the notes of the change.

        rclpy 7.1 returns a successful on-set callback's result without its reason, and its
        parameter services (``ros2 param set``, ``load``) call this method.
        """
        self._set_notes = ''
        result = super().set_parameters_atomically(parameter_list)
        if result.successful and self._set_notes:
            result.reason = self._set_notes
        return result

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """Set each parameter on its own, as rclpy does, with :meth:`set_parameters_atomically`."""
        return [self.set_parameters_atomically([p]) for p in parameter_list]

    # -- callbacks -----------------------------------------------------------------------------

    def _guarded(self, what: str, work: Callable[..., None], *args: Any) -> None:
        """Run one callback's work through :meth:`Pipeline.guarded`.

        A callback that raises would leave the executor and end the process.
        """
        self.pipeline.guarded(what, work, *args)

    def _on_imu(self, raw: bytes) -> None:
        self._guarded('IMU', self._imu, raw)

    def _on_mag(self, raw: bytes) -> None:
        self._guarded('magnetometer', self._mag, raw)

    def _on_clock_jump(self, jump: TimeJump) -> None:
        self._guarded('clock jump', self._clock_jump, jump)

    def _publish_diagnostics(self) -> None:
        self._guarded('diagnostics timer', self._diagnostics)

    def _imu(self, raw: bytes) -> None:
        pl = self.pipeline
        # Odometry only while someone subscribes to it (asking costs 0.7 µs, less than encoding
        # and publishing it): the estimate and /tf are the same either way.
        pl.want_odometry = self.pub_odom.get_subscription_count() > 0
        if not self._clock_started and pl.imu_in % CLOCK_CHECK_EVERY == 0:
            self._check_clock()
        # (a fault while fusing a held message is caught per message in the pipeline, so the
        # ones already fused are still published, as replay writes them)
        self._publish(pl.on_imu(raw))

    def _check_clock(self) -> None:
        """Warn (throttled) while IMU messages arrive and the ROS clock stays at 0.

        Under ``use_sim_time`` without ``/clock`` (``ros2 bag play`` without ``--clock``) the
        estimates come out but the diagnostics timer, on the ROS clock, never fires.
        """
        if self.get_clock().now().nanoseconds != 0:
            self._clock_started = True
            return
        self.pipeline.warn('no_clock', 'IMU messages arrive but the ROS clock is still at 0: '
                           'use_sim_time is true and no /clock is received (ros2 bag play '
                           'without --clock?); estimates are published, /diagnostics waits '
                           'for the clock')

    def _publish(self, out: tuple[bytes, bytes | None] | None) -> None:
        """Publish the messages released by the last pipeline call, then ``out`` and /tf."""
        pl = self.pipeline
        for _, early, _, _ in pl.released:           # held until a new timeline was confirmed
            self.pub_imu.publish(early[0])
            if early[1] is not None:
                self.pub_odom.publish(early[1])
        if out is None:
            return
        self.pub_imu.publish(out[0])
        if out[1] is not None:
            self.pub_odom.publish(out[1])
        # Input stamp to publish, where the stamps are wall-clock times (live drivers).
        lat = time.time_ns() - (self.pipeline.last_imu_ns or 0)
        if 0 <= lat < 1_000_000_000:
            self._latency_ns.append(lat)
        if self._tf is not None:
            self._broadcast_tf()

    def _mag(self, raw: bytes) -> None:
        self.pipeline.on_mag(raw)

    def _clock_jump(self, jump: TimeJump) -> None:
        self._publish(self.pipeline.on_time_jump(
            f'ROS clock jumped back by {-jump.delta.nanoseconds * 1e-9:.3f} s (use_sim_time)'))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self.pipeline.reset('reset service called')
        response.success = True
        response.message = 'filter reset; re-aligning on the next IMU messages'
        return response

    # -- TF ------------------------------------------------------------------------------------

    def _setup_tf(self) -> None:
        self._tf = make_broadcaster(self)
        self._tf_msg = TransformStamped()            # filled in for every broadcast
        if self._tf is None:
            self.get_logger().warning('publish_tf is true but neither tf2_ros nor tf2_msgs is '
                                      'importable; no TF will be broadcast')

    def _broadcast_tf(self) -> None:
        pl = self.pipeline
        if not pl.ekf.aligned:                       # no transform before alignment
            return
        v = pl.values
        position, q = pl.last_pose                   # as published (world_frame axes)
        self._tf(transform(pl.last_imu_ns or 0, v['fixed_frame'],
                           v['child_frame'] or (pl.frame_id or ''), position, q,
                           v['reverse_tf'], out=self._tf_msg))

    # -- diagnostics ---------------------------------------------------------------------------

    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the current diagnostic status (also published on /diagnostics)."""
        pl = self.pipeline
        now = self.get_clock().now().nanoseconds
        self.diag.note_inputs(now)                   # (no clock reading per message)
        rep = self.diag.report(now)
        if rep.message.startswith('9D'):
            pl.warn('no_mag', rep.message)
        v = pl.values
        hw = v['hardware_id'] or v['expected_frame_id'] or pl.frame_id or self._imu_topic
        # The fully qualified name: nodes in two namespaces must not share a status name.
        st = DiagnosticStatus(level=bytes([rep.level]), name=f'{self.get_fully_qualified_name()}'
                              ': orientation filter', message=rep.message, hardware_id=hw)
        lat = np.array(self._latency_ns, dtype=float)
        self._latency_ns.clear()
        if len(lat):
            lat_p50, lat_p99, lat_max = (float(x) * 1e-6
                                         for x in np.percentile(lat, [50, 99, 100]))
        else:
            lat_p50 = lat_p99 = lat_max = float('nan')
        vals = {**rep.values, 'latency_p50_ms': lat_p50, 'latency_p99_ms': lat_p99,
                'latency_max_ms': lat_max, 'latency_samples': len(lat),
                'last_imu_stamp_ns': pl.last_imu_ns or 0, 'last_mag_stamp_ns': pl.last_mag_ns or 0,
                **pl.summary()}
        st.values = [KeyValue(key=k, value=(f'{v:.6g}' if isinstance(v, float) else str(v)))
                     for k, v in vals.items()]
        return st

    def _diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.diagnostic_status()]
        self.pub_diag.publish(arr)


def exit_summary(node: OrientationEstimatorNode) -> str:
    """Return the line the node prints at exit: totals, and counts by reason."""
    pl = node.pipeline
    return (f'[{node.get_fully_qualified_name()}] {pl.imu_in} IMU and {pl.mag_in} magnetometer '
            f'messages in, {pl.imu_out} estimates out; counts by reason (drops, gyro-only '
            f'steps, events): {dict(pl.counts)}')


def make_executor(kind: str, context: Context) -> Executor:
    """Return the ``executor`` parameter's executor: ``events`` or ``single``.

    ``events`` is rclpy's EventsExecutor (``rclpy.experimental``, C++): on it the node costs
    about half the CPU per message it costs on the SingleThreadedExecutor
    (``bench/node_cpu.py``). In rclpy 7.1.6 its ``spin()`` delivers no callback and ignores
    SIGINT, while ``spin_once`` with a timeout does both: spin it with :func:`spin`.
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(node: Node, kind: str, stop: Sequence[int] = ()) -> None:
    """Spin ``node`` on a :func:`make_executor` of ``kind`` until ``stop`` fills or shutdown.

    ``stop`` is the signals :func:`main` has received (its handlers append to it).
    """
    executor = make_executor(kind, node.context)
    executor.add_node(node)
    node.get_logger().info(f'spinning on the {kind} executor ({type(executor).__name__})')
    try:
        while node.context.ok() and not stop:
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:                        # noqa: B902
                # The context shut down between the check and the wait (rclpy.shutdown from
                # elsewhere): the EventsExecutor then raises RCLError ("context is not valid"),
                # not ExternalShutdownException. That is a clean stop; anything else is not.
                if node.context.ok():
                    raise
    finally:
        executor.shutdown()


def main(args: list[str] | None = None) -> int:
    """Run the node until Ctrl-C or shutdown; exit code 1 when the parameters are unusable."""
    files = ros_params_files(sys.argv if args is None else args)
    try:                                 # what rcl would refuse with a traceback, said plainly
        for f in files:
            file_entries(f, require=False)
    except ParameterError as exc:
        print(f'orientation_estimator_node: {exc}', file=sys.stderr)
        return 1
    rclpy.init(args=args)
    # SIGINT and SIGTERM only stop the spin loop (rclpy's handlers, which shut the context down
    # as the signal came, replaced): the executor is torn down while the context is valid, then
    # the node and the context. With rclpy's, the EventsExecutor's teardown failed at times
    # ("Destroying callback manager with callbacks remaining", abort, exit code -6: 3 of 113
    # runs of the SIGTERM test on a loaded machine, and 2 of 2 full test runs on one day). A
    # callback that hangs is then left to launch's SIGKILL.
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    node = None
    code = 0
    try:
        node = OrientationEstimatorNode(params_files=files)
        spin(node, node.pipeline.values['executor'], stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        print(f'orientation_estimator_node: {exc}', file=sys.stderr)
        code = 1
    finally:
        # Ctrl-C in a terminal under `ros2 launch` signals the node twice (terminal and
        # launch): a second SIGINT must not interrupt the clean-up (KeyboardInterrupt inside
        # destroy_node, "process has died ... exit code -2").
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            # The context may already be shut down (Ctrl-C): print, do not log to /rosout.
            print(exit_summary(node), file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
