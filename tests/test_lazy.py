"""jaxmpc._lazy: the numerical libraries imported at their first use, module-level jits built
at their first call, and parameter pytrees declared without JAX. Each import claim is checked
in a fresh process through ``sys.modules``."""

import json
import pickle
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._lazy import LazyModule, jit, pytree_dataclass, static_field


def fresh(code: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_lazy_module_imports_its_module_at_the_first_read_and_not_before():
    result = fresh("""
import json, sys
from jaxmpc._lazy import jnp
before = "jax" in sys.modules
total = float(jnp.sum(jnp.arange(4.0)))
print(json.dumps({"before": before, "after": "jax.numpy" in sys.modules, "total": total,
                  "same": jnp.sum is sys.modules["jax.numpy"].sum}))
""")
    assert result == {"before": False, "after": True, "total": 6.0, "same": True}
    # A name the module gains after the first read still comes through.
    lazy = LazyModule("json")
    assert lazy.dumps([1]) == "[1]" and lazy.JSONDecoder is json.JSONDecoder


def test_a_lazy_jit_is_one_jitted_function_with_its_attributes():
    calls = []

    @jit(static_argnums=(1,))
    def scaled(x, k):
        calls.append(k)  # runs once per trace
        return x * k

    x = jnp.arange(3.0)
    np.testing.assert_array_equal(scaled(x, 2), x * 2)
    np.testing.assert_array_equal(scaled(x + 1, 2), (x + 1) * 2)
    assert calls == [2] and scaled._cache_size() == 1 and scaled.__name__ == "scaled"
    scaled(x, 3)
    assert scaled._cache_size() == 2
    scaled.clear_cache()
    assert scaled._cache_size() == 0


@pytree_dataclass
class Pair:
    value: jax.Array
    scale: jax.Array
    name: str = static_field()
    extra: jax.Array | None = None


def test_a_pytree_dataclass_flattens_its_leaves_and_keeps_its_static_fields():
    pair = Pair(jnp.ones(2), jnp.asarray(3.0), "a")
    leaves, tree = jax.tree_util.tree_flatten(pair)
    back = jax.tree_util.tree_unflatten(tree, leaves)
    assert len(leaves) == 2 and back.name == "a" and np.array_equal(back.value, pair.value)
    doubled = jax.jit(lambda p: p.replace(value=p.value * p.scale))(pair)
    assert isinstance(doubled, Pair) and doubled.name == "a" and doubled.extra is None
    np.testing.assert_array_equal(doubled.value, [3.0, 3.0])
    # A static field is part of the structure: another name is another tree.
    other = Pair(jnp.ones(2), jnp.asarray(3.0), "b")
    assert jax.tree_util.tree_structure(other) != tree
    assert pickle.loads(pickle.dumps(pair)).name == "a"


def test_a_pytree_dataclass_unpickled_in_a_fresh_process_is_a_tree():
    # The process that receives it never made one: unpickling registers the class.
    from jaxmpc.surrogates.mlp import MLPParams

    params = MLPParams(weights={"Dense_0": {"kernel": np.ones((1, 2, 3), np.float32)}},
                       x_mean=np.zeros(2), x_std=np.ones(2), y_mean=np.asarray(0.0),
                       y_std=np.asarray(1.0), spread_weight=np.asarray(0.0), widths=(3,),
                       activation="tanh")
    result = fresh(f"""
import json, pickle, sys
params = pickle.loads({pickle.dumps(params)!r})
import jax
leaves = jax.tree_util.tree_leaves(params)
print(json.dumps({{"leaves": len(leaves), "members": params.n_members,
                  "widths": list(params.widths)}}))
""")
    assert result == {"leaves": 6, "members": 1, "widths": [3]}
