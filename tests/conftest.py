import os
import tempfile

# The default suite compiles its programs without most of XLA's optimization passes
# (jax_disable_most_optimizations): its assertions hold to a tolerance, and most of its time
# is compiling small programs that run once (the README's test command, alternated in one
# clone: 447 s -> 396 s on the medians, benchmarks/suite_compilation.json). The
# tests that assert a user's numbers to the last bit, and the slow suite's headline checks,
# compile as a user's run does (the `users_compilation` marker and the fixture below). Set
# before jax is imported, so that the processes the tests start compile the same way.
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
# One XLA compilation cache for the run, shared with the processes the tests start (they
# inherit the environment): many tests build the same small programs afresh (a new
# controller, a new CLI process), and a cached executable is the same program, so the numbers
# do not change. Empty at the start of each run, as in CI.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="jaxmpc-tests-xla-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
jax.config.update("jax_numpy_rank_promotion", "allow")


TESTS_OPTIMIZE = os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] not in ("1", "true", "True")
_optimizing = TESTS_OPTIMIZE  # how the programs in this process's caches were compiled


def compiles_as_users(item) -> bool:
    """A test whose numbers must be a user's to the last bit: marked so, or in the slow suite
    (its headline checks measure the figures a user's run gives)."""
    return any(item.iter_markers("users_compilation")) or any(item.iter_markers("slow"))


def pytest_collection_modifyitems(config, items):
    # The marked tests of the default suite run one after another on one pytest-xdist worker
    # (--dist loadgroup), so that the flag changes, and the caches are cleared, twice a run
    # rather than around each of them.
    for item in items:
        if any(item.iter_markers("users_compilation")) and not TESTS_OPTIMIZE:
            item.add_marker(pytest.mark.xdist_group("users_compilation"))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    # Before any of the test's fixtures, module ones included, compile. The flag is read when
    # a program is compiled, and the in-memory caches do not key on it, so a change of flag
    # clears them (rarely: the marked tests are few, and the persistent cache does key on
    # it). The processes a test starts inherit the test's choice.
    global _optimizing
    optimize = TESTS_OPTIMIZE or compiles_as_users(item)
    if optimize != _optimizing:
        jax.clear_caches()
        jax.config.update("jax_disable_most_optimizations", not optimize)
        _optimizing = optimize
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "0" if optimize else "1"


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def headline(request):
    """``headline("text")`` records a measured figure of this test for the run's summary.
    The figure travels with the test's report (its ``user_properties``), so the summary
    gathers it on pytest-xdist's controller as in one process."""
    def record(text: str) -> None:
        request.node.user_properties.append(("headline", text))
    return record


def pytest_terminal_summary(terminalreporter):
    lines = [(report.nodeid.rpartition("::")[2], value)
             for outcome in ("passed", "failed")
             for report in terminalreporter.stats.get(outcome, [])
             if getattr(report, "when", None) == "call"
             for key, value in getattr(report, "user_properties", ()) if key == "headline"]
    if lines:
        terminalreporter.section("headline figures")
        for name, text in sorted(lines):
            terminalreporter.write_line(f"{name}: {text}")
