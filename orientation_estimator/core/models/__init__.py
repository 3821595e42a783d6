"""The models, siblings of one interface (:class:`~..filter.Filter`), and :func:`make_filter`.

* :mod:`.orientation`: ``q_wb`` and the gyroscope bias, the gyroscope as input (the default);
* :mod:`.orientation_rate`: the double-integrated quaternion, the gyroscope as a measurement;
* :mod:`.rigid_body`: the slides' 22-state rigid body (position, velocity, acceleration too).

A new model is a module here with a :class:`~..filter.Filter` subclass, its name in
:data:`~..params.MODELS` and in :data:`FILTERS`.
"""

from __future__ import annotations

from .orientation import OrientationEKF
from .orientation_rate import OrientationRateEKF
from .rigid_body import RigidBodyEKF
from ..filter import Filter
from ..params import MODELS, EkfParams

FILTERS: dict[str, type[Filter]] = {
    'orientation': OrientationEKF,
    'orientation_rate': OrientationRateEKF,
    'rigid_body': RigidBodyEKF,
}
"""The class of each value of the ``model`` parameter."""

assert tuple(FILTERS) == MODELS


def make_filter(params: EkfParams | None = None) -> Filter:
    """Return the filter of ``params.model`` (see :data:`~..params.MODELS`)."""
    p = params if params is not None else EkfParams()
    p.validate()                                  # names the parameter if the model is unknown
    return FILTERS[p.model](p)


__all__ = ['FILTERS', 'OrientationEKF', 'OrientationRateEKF', 'RigidBodyEKF', 'make_filter']
