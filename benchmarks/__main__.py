"""``python -m benchmarks``: the benchmark suite (see :mod:`benchmarks.suite`).

``--host-devices K`` splits the CPU into ``K`` JAX devices
(``--xla_force_host_platform_device_count``), so that the batched closed loop is sharded over
them as it is over several GPUs; by default JAX's single CPU device is used (on 2 cores the
sharded run is slower, see the README).
"""

import os
import sys

if "--host-devices" in sys.argv:
    i = sys.argv.index("--host-devices")
    count = int(sys.argv[i + 1])
    del sys.argv[i: i + 2]
    # Read when the backend starts, i.e. at the first computation, not at import.
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + f" --xla_force_host_platform_device_count={count}").strip()

from benchmarks.suite import main  # noqa: E402

main()
