"""Helpers shared by several test folders.

- :mod:`support.cache`: the per-folder private FMU and library cache fixture;
- :mod:`support.systems`: the two systems of the acceptance tests and their Python
  controllers, with the norm-wise comparison of two runs;
- ``leak.h`` and ``fmi2_leak.h``: the set-up of the C leak harnesses (a counting allocator
  that can fail a chosen allocation; for FMI 2, the callbacks and the final balance).
"""
