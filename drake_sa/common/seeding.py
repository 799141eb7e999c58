"""Independent random streams derived from one scenario seed.

Each consumer (the layout, the user's goal, the user's noise...) draws from its own named
stream, so adding randomness in one place never shifts the numbers of another.
"""

from __future__ import annotations

import zlib

import numpy as np


def random_stream(seed: int, name: str) -> np.random.Generator:
    """The generator of stream ``name`` for ``seed`` (stable across runs and platforms)."""
    return np.random.default_rng([seed, zlib.crc32(name.encode())])
