"""The tick's scalar rewrites give the bits of the numpy expressions they replace.

Each hot helper that does per component in Python floats what an array expression did
is compared, byte for byte, with that array expression written plainly here, on random
inputs (runs stay bit-identical: ``benchmarks/sim_digest.py``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ecmp_viz.control.swing import _linspace_to
from ecmp_viz.spatial import matrix_from_quat_wxyz
from ecmp_viz.wbc.balance import base_torque_command

RNG = np.random.default_rng(17)


def test_linspace_to_is_numpys_linspace():
    for i in range(3000):
        T = float(RNG.uniform(0.0, 2.0)) if i % 3 else float(10 ** RNG.uniform(-300, 2))
        n = int(RNG.integers(2, 40)) if i % 4 else 24
        assert _linspace_to(T, n).tobytes() == np.linspace(T / n, T, n).tobytes(), (T, n)


def test_base_torque_command_is_the_array_expression():
    for i in range(2000):
        R = pin.exp3(RNG.normal(size=3) * (1e-3 if i % 2 else 1.0))
        R_ref = pin.exp3(RNG.normal(size=3) * 0.1) if i % 3 == 0 else np.eye(3)
        w, l_c = RNG.normal(size=3), RNG.normal(size=3) * 10.0
        k, d, kl = (float(x) for x in RNG.uniform(0.0, 300.0, 3))
        want = -k * pin.log3(R @ R_ref.T) - d * w - kl * l_c
        got = base_torque_command(R, w, R_ref, l_c, k, d, kl)
        assert got.dtype == np.float64 and got.tobytes() == want.tobytes()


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
