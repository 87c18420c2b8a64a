"""The worker's allocator keeps what a request frees: the next request's large maps fault in no new pages."""

import resource
import sys

import numpy as np
import pytest

from app.inference.allocator import keep_freed_memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_freed_full_size_map_is_reused_without_page_faults():
    if not keep_freed_memory():
        pytest.skip("not glibc")
    for _ in range(2):  # the first pass grows the heap
        a = np.ones((3000, 4000), np.float32)
        del a
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a = np.ones((3000, 4000), np.float32)  # 48 MB: it used to get a fresh mapping, 11,700 faults
    del a
    assert resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before < 1000
