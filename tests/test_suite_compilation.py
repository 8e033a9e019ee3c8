"""The default suite compiles without most of XLA's optimizations, the tests of a user's
numbers to the last bit as a user's run does (tests/conftest.py)."""
import os

import jax
import pytest

from conftest import TESTS_OPTIMIZE


def disabled() -> bool:
    return bool(jax.config._read("jax_disable_most_optimizations"))


def test_a_test_of_tolerances_compiles_without_most_optimizations():
    assert disabled() is (not TESTS_OPTIMIZE)
    assert os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] == ("0" if TESTS_OPTIMIZE else "1")


@pytest.mark.users_compilation
def test_a_test_of_a_users_numbers_compiles_as_a_users_run():
    assert not disabled()
    assert os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] == "0"
