"""How long the paper's RK4 plant takes to check where its single step is trustworthy
(`jaxmpc.plant.check_rk4_stability`, which every closed loop of an RK4 plant runs first):
each side a fresh process with no compilation cache, the check from the nine reference
states timed twice (the first call compiles), the checkouts before and after alternated,
medians and ranges; both sides must flag the same states.

    python -m benchmarks.rk4_check --before-src /tmp/old [--after-src .] [--rounds 3]
        [--out benchmarks/rk4_check.json]
"""

from __future__ import annotations

from benchmarks.sides import timed_calls

ONE_SIDE = """
import json, time, warnings
import jax
jax.config.update("jax_enable_x64", True)
from jaxmpc.plant import check_rk4_stability
from jaxmpc.plants import CSTR_INITIAL_STATES, bailey_cstr
plant = bailey_cstr(integrator="rk4")
seconds, flagged = [], None
for _ in range(2):
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flagged = check_rk4_stability(plant, CSTR_INITIAL_STATES)
    seconds.append(time.perf_counter() - start)
print(json.dumps({"seconds": seconds, "flagged": flagged}))
"""


def _agreed(runs: dict) -> dict:
    flagged = {side: rows[0]["flagged"] for side, rows in runs.items()}
    if flagged["before"] != flagged["after"]:
        raise RuntimeError(f"the sides flag different states: {flagged}")
    return {"states": 9, "flagged": flagged["after"]}


def main(argv=None) -> dict:
    return timed_calls("rk4_check", ONE_SIDE, ("first call", "second call"),
                       argv, __doc__.splitlines()[0], _agreed)


if __name__ == "__main__":
    main()
