"""The worker's allocator: the memory a request frees stays in the process for the next one.

glibc gives every allocation above its mmap threshold (32 MiB at most, adjusted as it goes) a mapping of its
own and unmaps it again when it is freed, so a 12-MP request faults in each of its full-size float maps
(48 MiB each) anew: on the 2-core machine 77,000 page faults and 0.15-0.25 s of every 12-MP
``/v1/disparity`` and ``/v1/bokeh`` (docs/working-resolution.md). With large blocks taken from the heap and
the heap never trimmed, the next request reuses what the last one freed. The peak resident memory is the
same (the largest request's); what changes is that it stays held between requests.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3
_HEAP_BLOCKS_UP_TO = 1 << 30  # no mapping of its own for any block below 1 GiB
_NEVER_TRIM = (1 << 31) - 1


def keep_freed_memory() -> bool:
    """Tell glibc's malloc to keep freed memory for reuse (see the module docstring); False where the C
    library is not glibc (musl, macOS), which then allocates as it always does."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    ok = bool(mallopt(_M_MMAP_THRESHOLD, _HEAP_BLOCKS_UP_TO)) and bool(mallopt(_M_TRIM_THRESHOLD, _NEVER_TRIM))
    if not ok:
        log.warning("mallopt refused the allocator settings; large maps are mapped and unmapped per request")
    return ok
