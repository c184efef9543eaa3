"""The worker side of the executors: what a worker process sets up before its first unit."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# run in a fresh interpreter: IPOPT and its BLAS must not be loaded before _init_process
_PROBE = r"""
import ctypes
from graspdb.builder.executor import _init_process
_init_process()
import casadi as ca
x = ca.MX.sym("x", 2)
s = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x - 1), "g": x[0] + x[1]},
              {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False})
s(x0=[3, 2], lbg=0, ubg=1)  # IPOPT, MUMPS and CasADi's OpenBLAS are loaded now
path = next(line.split()[-1] for line in open("/proc/self/maps")
            if "casadi-tp-openblas" in line)
print(ctypes.CDLL(path).openblas_get_num_threads())
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="reads /proc/self/maps")
def test_a_worker_keeps_casadis_own_openblas_to_one_thread():
    """threadpoolctl does not see the OpenBLAS CasADi ships for MUMPS; a worker that no
    LocalPool started (Dask, a bench's pool) gets one thread only from the environment its
    _init_process sets before IPOPT loads. (On a one-core machine this holds either way.)"""
    pytest.importorskip("casadi")
    from graspdb.builder.executor import THREAD_ENV

    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV}
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "1"
