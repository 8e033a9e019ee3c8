"""``python -m benchmarks``: the benchmark suite (see :mod:`benchmarks.suite`).

On a CPU-only machine every core becomes a JAX device (``--xla_force_host_platform_device_count``)
so that the batched closed loop is sharded over all of them, as it is over several GPUs;
``--one-device`` (or an ``XLA_FLAGS`` of your own) keeps the default single CPU device.
"""

import os
import sys

if "--one-device" in sys.argv:
    sys.argv.remove("--one-device")
elif "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    # Read when the backend starts, i.e. at the first computation, not at import.
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_"
                               f"device_count={os.cpu_count() or 1}").strip()

from benchmarks.suite import main  # noqa: E402

main()
