"""ROS-free estimation core: numpy and scipy only (conventions in :mod:`.conventions`)."""

from .ekf import MODELS, EkfParams, Reject, Status, make_filter, run_batch

__all__ = ['MODELS', 'EkfParams', 'Reject', 'Status', 'make_filter', 'run_batch']
