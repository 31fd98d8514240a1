"""``benchmarks/throughput.py`` with ``walk_batch``'s CPU vector layout forced on for every batch and backend.

    python benchmarks/prototypes/forced_vector_batch.py --batches 16384 131072 --steps 500 [--json OUT]

``afcjax.sim.walk.vector_batch`` decides the layout (the loop on split arrays, ``afcjax.unroll``, and the
float32 polynomial sine and cosine) only for CPU batches of at least 128 walks per device. This runs the
throughput benchmark with it returning True, so that the layout can be measured where it is not used yet
(the GPU; small CPU batches). Arguments are throughput.py's (benchmarks/RESULTS.md, session 18).
"""
import os
import runpy
import sys

import afcjax.sim.walk

afcjax.sim.walk.vector_batch = lambda params: True  # before throughput.py imports it
sys.argv = ["throughput.py"] + sys.argv[1:]
runpy.run_path(os.path.join(os.path.dirname(__file__), "..", "throughput.py"), run_name="__main__")
