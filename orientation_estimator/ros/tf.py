"""The TF broadcast of the estimate: ``tf2_msgs/TFMessage`` on ``/tf``.

Through tf2_ros's ``TransformBroadcaster`` where it is importable; else a plain publisher of
the same message with the same QoS (tf2_ros is not on PyPI, tf2_msgs is a small message
package). Neither installed: :func:`make_broadcaster` returns None and the node warns.
"""

from __future__ import annotations

from typing import Any, Callable

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile

TF_QOS = QoSProfile(depth=100)
"""tf2_ros's default for /tf: reliable, volatile, keep last 100."""


def make_broadcaster(node: Node) -> Callable[[Any], None] | None:
    """Return a function sending one ``TransformStamped`` on ``/tf``, or None if impossible."""
    try:
        from tf2_ros import TransformBroadcaster
    except ImportError:
        pass
    else:
        return TransformBroadcaster(node, qos=TF_QOS).sendTransform
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    pub = node.create_publisher(TFMessage, '/tf', TF_QOS)

    def send(transform: Any) -> None:
        pub.publish(TFMessage(transforms=[transform]))
    return send


def transform(stamp_ns: int, parent: str, child: str, p_pc: tuple[float, ...],
              q_pc: tuple[float, ...], reverse: bool = False,
              out: TransformStamped | None = None) -> TransformStamped:
    r"""Return the ``TransformStamped`` of the pose ``(p_pc, q_pc)`` of ``child`` in ``parent``.

    ``q_pc`` is ``[w, x, y, z]``; with ``reverse`` the transform is the inverse, from ``child``
    to ``parent``: :math:`q^{-1}`, :math:`-R(q)^\top p` (imu_filter_madgwick's ``reverse_tf``).
    ``out`` is filled in and returned instead of a new message (the node keeps one).
    """
    w, x, y, z = q_pc
    px, py, pz = p_pc
    if reverse:
        parent, child = child, parent
        # -Rᵀ p with R the matrix of q
        tx = -((1 - 2 * (y * y + z * z)) * px + 2 * (x * y + w * z) * py
               + 2 * (x * z - w * y) * pz)
        ty = -(2 * (x * y - w * z) * px + (1 - 2 * (x * x + z * z)) * py
               + 2 * (y * z + w * x) * pz)
        tz = -(2 * (x * z + w * y) * px + 2 * (y * z - w * x) * py
               + (1 - 2 * (x * x + y * y)) * pz)
        px, py, pz = tx, ty, tz
        x, y, z = -x, -y, -z
    t = TransformStamped() if out is None else out
    t.header.stamp.sec, t.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    t.header.frame_id = parent
    t.child_frame_id = child
    tr, rot = t.transform.translation, t.transform.rotation
    tr.x, tr.y, tr.z = float(px), float(py), float(pz)
    rot.w, rot.x, rot.y, rot.z = float(w), float(x), float(y), float(z)
    return t
