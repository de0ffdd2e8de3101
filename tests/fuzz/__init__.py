"""Fuzz tests (issue 8, point 5): hypothesis over layouts, library constructors, the command line
and experiment files. Every outcome is classified as accepted, a documented error, or a defect
(any other exception, a hang, a MemoryError); each test asserts that there are no defects.

Examples per target: ``ASF_FUZZ_EXAMPLES`` (default small, for CI). ``ASF_FUZZ_LIMIT_MEMORY=1``
caps the test process's address space at 2 GB; ``ASF_FUZZ_REPORT=path`` appends one JSON line per
target with its counts. ``benchmarks/fuzz_long.sh`` runs the long profile.
"""
