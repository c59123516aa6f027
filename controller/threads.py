"""How many threads the numeric libraries may use: one, for the project's small networks.

The networks here are tiny (4–32 hidden units, a few hundred rows). A second thread buys
nothing, and where the other core is busy (another program, or the demo's own worker process)
every operation waits for a thread that is not scheduled. Measured on 2 cores under load:
PyTorch on two threads trained the demo's GRU 4× and rolled programs out 60× slower than on
one (bench/RESULTS.md, "Demo time"); numpy's OpenBLAS on two threads took 150 ms per
`ensemble.loss_and_grads` call of the 10-colour on-line learner against 4.6 ms on one
(issue 15, K = 10). Both with the same numbers to the last bit.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def compute_threads(n: int) -> Iterator[None]:
    """PyTorch's intra-op threads and the BLAS behind numpy limited to `n` inside the block."""
    import torch
    from threadpoolctl import threadpool_limits

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        with threadpool_limits(limits=n, user_api="blas"):
            yield
    finally:
        torch.set_num_threads(before)
