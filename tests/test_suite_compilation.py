"""The default suite compiles without most of XLA's optimizations and with XLA's older CPU
emitters, the tests of a user's numbers to the last bit as a user's run does
(tests/conftest.py)."""
import os
from pathlib import Path

import jax
import pytest

from conftest import LEGACY_EMITTERS_FLAG, TESTS_OPTIMIZE, legacy_emitters

pytest_plugins = ["pytester"]


def disabled() -> bool:
    return bool(jax.config._read("jax_disable_most_optimizations"))


def test_a_test_of_tolerances_compiles_without_most_optimizations():
    assert disabled() is (not TESTS_OPTIMIZE)
    assert os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] == ("0" if TESTS_OPTIMIZE else "1")
    assert (LEGACY_EMITTERS_FLAG in os.environ.get("XLA_FLAGS", "")) is legacy_emitters()


@pytest.mark.users_compilation
def test_a_test_of_a_users_numbers_compiles_as_a_users_run():
    assert not disabled()
    assert os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] == "0"
    assert LEGACY_EMITTERS_FLAG not in os.environ.get("XLA_FLAGS", "")
    assert not legacy_emitters()


USERS_TESTS = f'''
import os
import pytest

FLAG = {LEGACY_EMITTERS_FLAG!r}

def test_a_tolerance():
    assert FLAG in os.environ["XLA_FLAGS"]

@pytest.mark.users_compilation
def test_a_users_number():
    assert FLAG not in os.environ.get("XLA_FLAGS", "")
    assert os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] == "0"

@pytest.mark.users_compilation
def test_a_users_number_that_is_wrong():
    assert 1 == 2, "a wrong number in the child run"
'''


@pytest.mark.skipif(not legacy_emitters(), reason="this run keeps XLA's fusion emitters")
def test_the_child_run_of_a_users_flags_reports_each_outcome(pytester):
    # The suite's own conftest in a fresh folder: the tests of a user's numbers run in the
    # child pytest, and a failure there fails the test here, with the child's message.
    pytester.makeconftest(Path(__file__).with_name("conftest.py").read_text())
    pytester.makeini('[pytest]\nmarkers =\n    users_compilation: a user\'s numbers\n'
                     '    slow: long\n')
    pytester.makepyfile(test_numbers=USERS_TESTS)
    result = pytester.runpytest_subprocess("-m", "not slow", "-p", "no:cacheprovider",
                                           "-n", "0")
    result.assert_outcomes(passed=2, failed=1)
    result.stdout.fnmatch_lines(["*a wrong number in the child run*"])
