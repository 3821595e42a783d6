"""Bit-for-bit comparison of pipeline states (the tests and ``bench/fuzz.py`` use it)."""

from __future__ import annotations

import dataclasses
import struct
from typing import Any

import numpy as np


def bit_equal(a: Any, b: Any) -> bool:
    """Return whether two states are equal to the bit, recursively (NaN equals NaN).

    Dataclasses field by field, ``__slots__`` objects slot by slot, sequences, dicts and numpy
    arrays element by element, floats by their IEEE bytes (so ``-0.0 != 0.0``).
    """
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return struct.pack('<d', a) == struct.pack('<d', b)
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(bit_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(bit_equal(a[k], b[k]) for k in a)
    if dataclasses.is_dataclass(a):
        return all(bit_equal(getattr(a, f.name), getattr(b, f.name))
                   for f in dataclasses.fields(a))
    slots = getattr(type(a), '__slots__', None)
    if isinstance(slots, tuple):               # the front end's rest checks (core/magrest.py)
        return all(bit_equal(getattr(a, n), getattr(b, n)) for n in slots)
    return bool(a == b)
