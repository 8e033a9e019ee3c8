import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "allow")


@pytest.fixture
def key():
    return jax.random.PRNGKey(0)


@pytest.fixture
def rng():
    return np.random.default_rng(0)


#: (check, figure) lines recorded by the headline checks, printed at the end of the run.
HEADLINES: list[tuple[str, str]] = []


@pytest.fixture
def headline(request):
    """``headline("text")`` records a measured figure of this test for the run's summary."""
    def record(text: str) -> None:
        HEADLINES.append((request.node.name, text))
    return record


def pytest_terminal_summary(terminalreporter):
    if HEADLINES:
        terminalreporter.section("headline figures")
        for name, text in HEADLINES:
            terminalreporter.write_line(f"{name}: {text}")
