"""vehgym: Gymnasium environments and model-based reference controllers for vehicle dynamics.

Importing the package registers every environment id with Gymnasium.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

ENV_IDS = ("TruckRollover-v0", "WheelSlip-v0", "LateralTracking-v0", "Platoon-v0")


def _register() -> None:
    if "TruckRollover-v0" not in registry:
        register(
            id="TruckRollover-v0",
            entry_point="vehgym.envs.truck_rollover:TruckRolloverEnv",
            vector_entry_point="vehgym.envs.truck_batch:TruckRolloverVectorEnv",
            max_episode_steps=750,  # 15 s at dt = 0.02 s (spec §6)
        )
    if "WheelSlip-v0" not in registry:
        register(
            id="WheelSlip-v0",
            entry_point="vehgym.envs.wheel_slip:WheelSlipEnv",
            vector_entry_point="vehgym.envs.wheel_slip_batch:WheelSlipVectorEnv",
            # 30 s at dt = 0.01 s: the longest stop (locked wheel on snow from 30 m/s) takes 23.5 s
            max_episode_steps=3000,
        )
    if "LateralTracking-v0" not in registry:
        register(
            id="LateralTracking-v0",
            entry_point="vehgym.envs.lateral_tracking:LateralTrackingEnv",
            vector_entry_point="vehgym.envs.lateral_batch:LateralTrackingVectorEnv",
            # 30 s at dt = 0.025 s (spec §5 [GUESS]); the env also truncates at its scenario's
            # end itself, so this is only a safety net (pass max_episode_steps when changing dt)
            max_episode_steps=1200,
        )
    if "Platoon-v0" not in registry:
        register(
            id="Platoon-v0",
            entry_point="vehgym.envs.platoon:PlatoonEnv",
            vector_entry_point="vehgym.envs.platoon_batch:PlatoonVectorEnv",
            # no max_episode_steps: the env truncates at its scenario's end (dt varies by scenario)
        )


_register()

__all__ = ["ENV_IDS", "__version__"]

#: Subpackages reachable as attributes after a plain ``import vehgym`` (imported on first use,
#: so ``import vehgym`` stays light): ``help(vehgym.envs.truck_rollover)`` works.
_SUBPACKAGES = ("agents", "baselines", "envs", "evaluation", "models", "plots")


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'vehgym' has no attribute {name!r}")
