"""The tick's scalar rewrite gives the bits of the numpy expression it replaces.

``matrix_from_quat_wxyz`` works on Python floats where it worked on numpy scalars; it is
compared, byte for byte, with that expression written plainly here, on random inputs
(runs stay bit-identical: ``benchmarks/sim_digest.py``).
"""

from __future__ import annotations

import numpy as np

from ecmp_viz.spatial import matrix_from_quat_wxyz

RNG = np.random.default_rng(17)


def test_matrix_from_quat_is_the_numpy_scalar_expression():
    for _ in range(2000):
        q = RNG.normal(size=4)
        for normalize in (True, False):
            w, x, y, z = q / np.linalg.norm(q) if normalize else q  # numpy scalars
            want = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                ]
            )
            assert matrix_from_quat_wxyz(q, normalize).tobytes() == want.tobytes()
