"""The control layer in one namespace: the methods a config chooses, the planner and protocol
they share, their controllers, the guard, the closed loops they run in, the step-by-step
controller for a plant outside Python, and saving and loading a trained one.

    from jaxmpc.controllers import METHODS, make_controller, batched_closed_loop, LiveController
"""

from jaxmpc.closed_loop import (
    BatchedClosedLoop,
    ClosedLoopResult,
    batched_closed_loop,
    closed_loop,
    use_cpu_cores,
)
from jaxmpc.controller import Controller, ControllerSettings, make_controller
from jaxmpc.guard import Guard, GuardSettings
from jaxmpc.learned_dynamics import (
    LearnedDynamicsController,
    NarxSettings,
    fit_narx,
    make_learned_dynamics_controller,
)
from jaxmpc.live import LiveController, load_recording
from jaxmpc.methods import METHODS, Method, get_method, register_method
from jaxmpc.model_controller import ModelController, ModelControllerSettings, make_model_controller
from jaxmpc.persistence import load_controller, save_controller
from jaxmpc.planner import Decision, PlannedController, ProfilePlanner, make_planner
from jaxmpc.protocol import Observation, RecedingHorizon, check_controller
from jaxmpc.receding_horizon import PlanState, receding_horizon_step

__all__ = ["BatchedClosedLoop", "ClosedLoopResult", "Controller", "ControllerSettings",
           "Decision", "Guard", "GuardSettings", "LearnedDynamicsController",
           "LiveController", "METHODS", "Method", "ModelController",
           "ModelControllerSettings", "NarxSettings", "Observation", "PlanState",
           "PlannedController", "ProfilePlanner", "RecedingHorizon", "batched_closed_loop",
           "check_controller", "closed_loop", "fit_narx", "get_method", "load_controller",
           "load_recording", "make_controller", "make_learned_dynamics_controller",
           "make_model_controller", "make_planner", "receding_horizon_step",
           "register_method", "save_controller", "use_cpu_cores"]
