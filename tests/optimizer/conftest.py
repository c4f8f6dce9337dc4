"""One BLAS thread while the optimizer tests run: their matrices are small, and on a shared 2-core
machine OpenBLAS threads spin-wait on each other (see simreal.optimizer.threads). Restored afterwards."""
import pytest

from simreal.optimizer.threads import blas_threads, limit_blas_threads


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    before = blas_threads()
    limit_blas_threads(1)
    yield
    limit_blas_threads(max(before) if before else 1)
