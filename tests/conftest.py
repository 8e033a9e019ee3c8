import gc
import json
import os
import subprocess
import sys
import tempfile
import time

# The default suite compiles its programs without most of XLA's optimization passes
# (jax_disable_most_optimizations): its assertions hold to a tolerance, and most of its time
# is compiling small programs that run once (the README's test command, alternated in one
# clone of 738f90a against every test optimized: 447 s -> 396 s on the medians, 2026-12-25,
# in the history of benchmarks/suite_compilation.json; its side "every test optimized"
# measures it again). The tests that assert a user's numbers to the last bit, and the slow
# suite's headline checks, compile as a user's run does (the `users_compilation` marker and
# the hooks below). Set before jax is imported, so that the processes the tests start
# compile the same way.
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

# The default suite also compiles for the CPU with XLA's older elemental emitters instead of
# its fusion emitters, which compile faster (the same benchmark, against the fusion
# emitters). Unlike the optimization passes it is a process-wide XLA flag, read
# once when the backend starts, so the tests of a user's numbers cannot switch it back: they
# run together in one child pytest of a user's flags (`_users_outcomes`), and report its
# outcome here. JAXMPC_TESTS_CPU_EMITTERS = "fusion" keeps XLA's default for the whole run.
LEGACY_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters=false"
USERS_XLA_FLAGS = "JAXMPC_TESTS_USERS_XLA_FLAGS"  # XLA_FLAGS as the run was started with
_users_outcomes: dict | None = None  # nodeid -> (outcome, text), from the child run


def legacy_emitters() -> bool:
    """Whether this process compiles for the CPU with the older emitters (the default suite)."""
    return os.environ.get("JAXMPC_TESTS_CPU_EMITTERS") == "legacy"


def _flag_is_known(flags: str) -> bool:
    # XLA aborts a process on a flag it does not know: try it once in a child process.
    done = subprocess.run([sys.executable, "-c", "import jax; jax.devices('cpu')"],
                          env={**os.environ, "XLA_FLAGS": flags}, capture_output=True,
                          timeout=300)
    return done.returncode == 0


def pytest_configure(config):
    # Decided once, in the process that starts the run (pytest-xdist's workers inherit the
    # environment), and before any test module starts the backend: by default only the
    # default suite's selection (-m 'not slow', the README's test command) uses the older
    # emitters, where the installed XLA knows the flag.
    if hasattr(config, "workerinput"):
        return
    before = os.environ.setdefault(USERS_XLA_FLAGS, os.environ.get("XLA_FLAGS", ""))
    legacy_flags = f"{before} {LEGACY_EMITTERS_FLAG}".strip()
    choice = os.environ.get("JAXMPC_TESTS_CPU_EMITTERS")
    if choice is None:
        choice = ("legacy" if config.getoption("markexpr") == "not slow" and not TESTS_OPTIMIZE
                  and _flag_is_known(legacy_flags) else "fusion")
    if choice not in ("legacy", "fusion"):
        raise pytest.UsageError(f"JAXMPC_TESTS_CPU_EMITTERS must be 'legacy' or 'fusion'; "
                                f"got {choice!r}")
    os.environ["JAXMPC_TESTS_CPU_EMITTERS"] = choice
    os.environ["XLA_FLAGS"] = legacy_flags if choice == "legacy" else before


def compiles_as_users(item) -> bool:
    """A test whose numbers must be a user's to the last bit: marked so, or in the slow suite
    (its headline checks measure the figures a user's run gives)."""
    return any(item.iter_markers("users_compilation")) or any(item.iter_markers("slow"))


def pytest_collection_modifyitems(config, items):
    # The marked tests of the default suite run one after another on one pytest-xdist worker
    # (--dist loadgroup), so that the flag changes, and the caches are cleared, twice a run
    # rather than around each of them; under the older emitters, so that one child run serves
    # them all.
    for item in items:
        if any(item.iter_markers("users_compilation")) and not TESTS_OPTIMIZE:
            item.add_marker(pytest.mark.xdist_group("users_compilation"))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    # Before any of the test's fixtures, module ones included, compile. The flag is read when
    # a program is compiled, and the in-memory caches do not key on it, so a change of flag
    # clears them (rarely: the marked tests are few, and the persistent cache does key on
    # it). The processes a test starts inherit the test's choice. A test the child run
    # serves (older emitters here) compiles nothing here.
    global _optimizing
    if legacy_emitters() and compiles_as_users(item):
        return
    optimize = TESTS_OPTIMIZE or compiles_as_users(item)
    if optimize != _optimizing:
        jax.clear_caches()
        jax.config.update("jax_disable_most_optimizations", not optimize)
        _optimizing = optimize
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "0" if optimize else "1"


def _run_users_tests(session) -> dict:
    """Run every selected test of a user's numbers in one child pytest with the flags the
    run was started with (XLA's fusion emitters, the optimization passes on); returns
    ``{nodeid: (outcome, text)}`` from the child's reports."""
    nodeids = [item.nodeid for item in session.items if compiles_as_users(item)]
    with tempfile.TemporaryDirectory() as work:
        outcomes = os.path.join(work, "outcomes.json")
        env = {**os.environ, "XLA_FLAGS": os.environ.get(USERS_XLA_FLAGS, ""),
               "JAXMPC_TESTS_CPU_EMITTERS": "fusion", "JAX_DISABLE_MOST_OPTIMIZATIONS": "0",
               "JAXMPC_TESTS_OUTCOMES": outcomes}
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                               "-n", "0", "-m", "users_compilation", *nodeids],
                              cwd=session.config.rootpath, env=env, capture_output=True, text=True)
        found = {}
        if os.path.exists(outcomes):
            with open(outcomes) as f:
                found = {nodeid: tuple(row) for nodeid, row in json.load(f).items()}
    tail = (done.stdout + done.stderr)[-4000:]
    return {nodeid: found.get(nodeid, ("failed", f"the child run did not report it:\n{tail}"))
            for nodeid in nodeids}


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    global _users_outcomes
    if not (legacy_emitters() and compiles_as_users(pyfuncitem)):
        return None
    if _users_outcomes is None:
        start = time.perf_counter()
        _users_outcomes = _run_users_tests(pyfuncitem.session)
        # Its time is this test's in --durations: the summary says so.
        pyfuncitem.user_properties.append((
            "child run", f"{len(_users_outcomes)} test(s) of a user's numbers in one child "
                         f"pytest, {time.perf_counter() - start:.1f} s, timed as this test"))
    outcome, text = _users_outcomes[pyfuncitem.nodeid]
    if outcome == "skipped":
        pytest.skip(text)
    if outcome != "passed":
        pytest.fail(f"in the child run of a user's flags:\n{text}", pytrace=False)
    return True


# In the child run of a user's flags: each test's outcome, for the run that started it.
_child_reports: dict = {}


def pytest_runtest_logreport(report):
    if "JAXMPC_TESTS_OUTCOMES" not in os.environ:
        return
    if report.failed or report.when == "call" or (report.when == "setup" and report.skipped):
        if _child_reports.get(report.nodeid, ("passed",))[0] == "passed":
            _child_reports[report.nodeid] = (report.outcome, report.longreprtext)


def pytest_sessionfinish(session):
    path = os.environ.get("JAXMPC_TESTS_OUTCOMES")
    if path and not hasattr(session.config, "workerinput"):
        with open(path, "w") as f:
            json.dump(_child_reports, f)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    # After the last test, pytest collects garbage five times over to report unraisable
    # exceptions (its unraisableexception plugin, after this hook), and each pass walks every
    # object the process's JAX caches hold: seconds in a worker of the default suite, while
    # the run waits for it. Those objects live until the process ends anyway, so they are
    # frozen out of the collector; garbage made afterwards is still collected and reported.
    gc.freeze()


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


def _recorded(terminalreporter, key: str, outcomes, when=None):
    """``(report, value)`` of every ``(key, value)`` user property of the run's reports of
    these outcomes (of the phase ``when`` only, when given)."""
    for outcome in outcomes:
        for report in terminalreporter.stats.get(outcome, []):
            if when is not None and getattr(report, "when", None) != when:
                continue
            for name, value in getattr(report, "user_properties", ()):
                if name == key:
                    yield report, value


def pytest_terminal_summary(terminalreporter):
    lines = [(report.nodeid.rpartition("::")[2], value) for report, value in
             _recorded(terminalreporter, "headline", ("passed", "failed"), when="call")]
    if lines:
        terminalreporter.section("headline figures")
        for name, text in sorted(lines):
            terminalreporter.write_line(f"{name}: {text}")
    for report, value in _recorded(terminalreporter, "child run",
                                   ("passed", "failed", "skipped")):
        terminalreporter.write_line(f"{report.nodeid}: {value}")
