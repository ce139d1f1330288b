"""
The fault campaign: each family of faults tried on a real node set over DDS.

``python -m benchmarks.fault_campaign`` runs it (``__main__``); test/system/test_faults.py runs its
quick form in ``make test``.
"""
