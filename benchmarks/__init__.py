"""mapbench's benchmark harness, run as ``python -m benchmarks`` (see ``benchmarks/README.md``).

It measures the kernels side by side with their peers (DESIGN section 10) and prints Markdown
tables. It is off by default: pytest collects ``tests/`` only, and nothing here asserts a time.
"""

import os

# Every peer runs single-threaded, and so must the numpy calls inside ours. BLAS reads these
# once, when numpy loads, and ``python -m benchmarks`` imports this package before anything else
# (spawned children inherit the environment).
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
