"""The numerical libraries' thread counts of a process this one starts (no ROS)."""

import os

BLAS_THREADS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def one_blas_thread(env: dict | None = None) -> None:
    """BLAS and OpenMP on one thread in `env` (default os.environ), a value set outside kept:
    each process is one loop, and an idle BLAS worker spinning on another core takes that
    core from a neighbour (the graph's nodes, a campaign's workers)."""
    env = os.environ if env is None else env
    for name in BLAS_THREADS:
        env.setdefault(name, '1')
