"""The control layer in one namespace: a controller over a learned cost, how it decides, its
guard, the closed loops it runs in, the step-by-step controller for a plant outside Python,
and saving and loading a trained one.

    from jaxmpc.controllers import make_controller, batched_closed_loop, LiveController
"""

from jaxmpc.closed_loop import (
    BatchedClosedLoop,
    ClosedLoopResult,
    batched_closed_loop,
    closed_loop,
    use_cpu_cores,
)
from jaxmpc.controller import Controller, ControllerSettings, Decision, make_controller
from jaxmpc.guard import Guard, GuardSettings
from jaxmpc.live import LiveController, load_recording
from jaxmpc.model_controller import (
    ModelController,
    ModelControllerSettings,
    batched_model_closed_loop,
    make_model_controller,
)
from jaxmpc.persistence import load_controller, save_controller
from jaxmpc.receding_horizon import PlanState, receding_horizon_step

__all__ = ["BatchedClosedLoop", "ClosedLoopResult", "Controller", "ControllerSettings",
           "Decision", "Guard", "GuardSettings", "LiveController", "ModelController",
           "ModelControllerSettings", "batched_model_closed_loop",
           "PlanState", "batched_closed_loop", "closed_loop", "load_controller",
           "load_recording", "make_controller", "make_model_controller",
           "receding_horizon_step", "save_controller", "use_cpu_cores"]
