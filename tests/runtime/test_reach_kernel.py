"""runtime/reach_kernel.py against graspdb/balance.py load_beyond_reach, which it compiles:
the same answer (whether any load is beyond reach) on random grasps and loads."""

import numpy as np
import pytest

pytest.importorskip("numba")


def test_the_compiled_reach_test_finds_what_the_numpy_one_finds():
    """Three or four contacts at random on a 4 cm sphere, random μ and force limits, the
    weight along gravity and ±x, ±y, ±z at random centres of mass: beyond reach in both or
    in neither, and both find loads and pass others (the comparison is not vacuous)."""
    from graspdb.balance import load_beyond_reach as reference
    from graspdb.quality import load_wrenches
    from graspdb.runtime.reach_kernel import load_beyond_reach
    from graspdb.runtime.closure_tests import DIRECTIONS as _DIRECTIONS

    rng = np.random.default_rng(11)
    found = passed = 0
    for _ in range(300):
        f = int(rng.integers(3, 5))
        out = rng.normal(size=(f, 3))
        out /= np.linalg.norm(out, axis=1, keepdims=True)
        points = 0.04 * out
        dirs = np.vstack([[0, 0, -1.0], np.eye(3), -np.eye(3)])
        loads = load_wrenches(rng.uniform(0.5, 30.0), dirs, rng.normal(size=3) * 0.01)
        args = (points, -out, rng.uniform(0.2, 1.0), rng.uniform(5.0, 20.0), loads, 0.05,
                _DIRECTIONS)
        a, b = reference(*args), load_beyond_reach(*args)
        assert (a is None) == (b is None)
        if a is None:
            passed += 1
        else:
            found += 1
            assert 0 <= b < len(loads)
    assert found >= 20 and passed >= 20
