"""`compute_threads` limits both thread pools inside the block and gives them back after."""

from __future__ import annotations

import torch
from threadpoolctl import threadpool_info

from controller.threads import compute_threads


def _blas_threads() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_one_thread_inside_the_block_and_the_old_counts_after() -> None:
    import numpy as np

    np.ones((4, 4)) @ np.ones((4, 4))  # numpy's BLAS loaded, so threadpoolctl sees it
    torch.set_num_threads(2)
    blas_before = _blas_threads()
    assert blas_before, "numpy's BLAS is not visible to threadpoolctl"
    with compute_threads(1):
        assert torch.get_num_threads() == 1
        assert _blas_threads() == [1] * len(blas_before)
    assert torch.get_num_threads() == 2
    assert _blas_threads() == blas_before
