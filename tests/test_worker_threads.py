"""Under pytest-xdist (`make test`) every worker computes with one BLAS / OpenMP / torch
thread (tests/conftest.py): the workers already fill the cores."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.skipif(not os.environ.get("PYTEST_XDIST_WORKER"), reason="only under xdist")
def test_an_xdist_worker_and_its_subprocesses_use_one_math_thread():
    import torch
    from threadpoolctl import threadpool_info

    blas = [p for p in threadpool_info() if p["user_api"] == "blas"]
    assert blas and all(p["num_threads"] == 1 for p in blas)
    assert torch.get_num_threads() == 1
    code = "from threadpoolctl import threadpool_info; import numpy; print(max(p['num_threads'] for p in threadpool_info() if p['user_api'] == 'blas'))"  # noqa: E501
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"
