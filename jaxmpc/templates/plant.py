"""A plant and a cost that no module of jaxmpc knows: a heated tank with a first-order heater.

    T' = (q (T_in - T) + h P) / V        tank temperature, inflow q (the input), heater P
    P' = (P_set - P) / tau_heater        the heater follows its set point P_set (held fixed)

Input: the inflow ``q`` in [0.2, 1.0]. Output: the outlet temperature ``T``. The economic
cost pays for throughput ``q`` and for keeping the outlet near 60: the operator wants as
much warm water as possible, and too much flow cools the tank.

``config.toml`` beside this file names both by factory string (written by ``jaxmpc new``:
edit both files for your plant):
``factory = "plant.py:heated_tank"`` and ``factory = "plant.py:warm_throughput"``.
"""

import jax.numpy as jnp

from jaxmpc import PlantSpec, vector_field_plant

T_IN, VOLUME, GAIN, HEATER_SET, HEATER_TAU = 15.0, 2.0, 40.0, 1.5, 0.5


def tank_vector_field(x, u):
    temperature, heater = x[0], x[1]
    flow = u[0]
    return jnp.stack([(flow * (T_IN - temperature) + GAIN * heater) / VOLUME,
                      (HEATER_SET - heater) / HEATER_TAU])


def heated_tank(integrator: str = "tsit5") -> PlantSpec:
    """The tank as a plant spec: its box, default initial states and excitation start."""
    plant = vector_field_plant(tank_vector_field, lambda x: x[:1], u_lo=0.2, u_hi=1.0,
                               tau=0.05, n_x=2, n_y=1, integrator=integrator, name="heated_tank")
    return PlantSpec(plant, initial_states=((20.0, 1.5), (80.0, 1.5), (50.0, 0.5)),
                     excitation_x0=(50.0, 1.5), state_lo=(20.0, 0.5), state_hi=(90.0, 1.5))


def warm_throughput(target: float = 60.0, weight: float = 0.002):
    """Lower is better: minus the mean flow, plus a penalty on the outlet's distance to
    ``target``."""
    def cost(y_future, u_future):
        return (-jnp.mean(u_future[:, 0])
                + weight * jnp.mean((y_future[:, 0] - target) ** 2))
    return cost
