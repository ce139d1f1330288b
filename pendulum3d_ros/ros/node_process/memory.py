"""Free memory given back to the system (a long run's recorder)."""

import ctypes

_MALLOC_TRIM = getattr(ctypes.CDLL(None), 'malloc_trim', None)     # glibc's


def return_free_memory() -> None:
    """Give the free memory of every heap back to the system (malloc_trim; elsewhere no-op)."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)
