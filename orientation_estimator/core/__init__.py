"""ROS-free estimation core: numpy and scipy only (conventions in :mod:`.conventions`).

The public names below are what the ROS layer and the tools use; everything else is internal.
"""

from . import conventions, rotation
from .batch import BatchResult, run_batch
from .estimate import Estimate, Health, Reject, Status
from .filter import Filter
from .iron import CalibrationNotices, format_calibration
from .models import FILTERS, make_filter
from .params import MAG_DELAY_RANGE, MODELS, EkfParams

__all__ = ['BatchResult', 'CalibrationNotices', 'EkfParams', 'Estimate', 'FILTERS', 'Filter',
           'Health', 'MAG_DELAY_RANGE', 'MODELS', 'Reject', 'Status', 'conventions',
           'format_calibration', 'make_filter', 'rotation', 'run_batch']
