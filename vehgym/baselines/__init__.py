"""Reference policies and the registry ``make(name, env)``.

Every controller follows :class:`vehgym.baselines.base.Controller` (SB3 ``predict`` signature).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from .base import Controller, Policy, ZeroController, env_id_of, unwrap_env

__all__ = [
    "Controller",
    "Policy",
    "ZeroController",
    "make",
    "available",
    "register_controller",
    "env_id_of",
]

_REGISTRY: dict[str, dict[str, Callable[[], Controller]]] = {}


def register_controller(env_id: str, name: str, factory: Callable[[], Controller]) -> None:
    """Register ``factory`` (no-argument callable returning a Controller) for ``env_id``."""
    _REGISTRY.setdefault(env_id, {})[name] = factory


def available(env_id: str) -> list[str]:
    """Names of the reference controllers for ``env_id``, in registration order."""
    _load_builtin()
    return list(_REGISTRY.get(env_id, {}))


def make(name: str, env: str | gym.Env[Any, Any]) -> Controller:
    """Build controller ``name`` for ``env`` (an env instance or a registered env id).

    With an env instance the controller is bound with ``reset(env)`` (so call it after
    ``env.reset()``); with an id it is returned unbound.  The id of an env built without
    ``gym.make`` comes from its class (:func:`~vehgym.baselines.base.env_id_of`).  Unknown names,
    ids or non-env arguments raise ``ValueError`` listing what is valid.
    """
    _load_builtin()
    if isinstance(env, str):
        env_id: str | None = env
    else:
        env_id = env_id_of(unwrap_env(env, f"vehgym.baselines.make({name!r}, env)"))
    if env_id not in _REGISTRY:
        raise ValueError(
            f"vehgym.baselines.make: no controllers for env id {env_id!r}; "
            f"env ids with controllers: {sorted(_REGISTRY)}"
        )
    table = _REGISTRY[env_id]
    if not isinstance(name, str) or name not in table:
        raise ValueError(f"unknown controller {name!r} for {env_id}; available: {sorted(table)}")
    ctrl = table[name]()
    if ctrl.env_ids is None:  # a generic controller made for this env stays with it
        ctrl.env_ids = (env_id,)
    if not isinstance(env, str):
        ctrl.reset(env)
    return ctrl


_loaded = False


def _load_builtin() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    from .truck_empc import make_empc, make_empc_paper
    from .truck_feedback import TruckFeedbackController
    from .truck_mpc import make_ars_mpc, make_mpc, make_mpc_paper

    register_controller("TruckRollover-v0", "none", ZeroController)
    register_controller("TruckRollover-v0", "feedback", TruckFeedbackController)
    register_controller("TruckRollover-v0", "ars-mpc", make_ars_mpc)
    register_controller("TruckRollover-v0", "mpc", make_mpc)
    register_controller("TruckRollover-v0", "empc", make_empc)
    # Issue 12: `mpc`, `ars-mpc`, `empc` are offset-free (estimator) with a reference governor;
    # the printed design (measured state, raw step reference) stays selectable for the paper.
    register_controller("TruckRollover-v0", "mpc-paper", make_mpc_paper)
    register_controller("TruckRollover-v0", "empc-paper", make_empc_paper)

    from .wheel_slip_controllers import register as _register_wheel_slip

    _register_wheel_slip()

    # LateralTracking-v0 (issue 9): paper baseline and the classical geometric tracker
    from .lateral_geometric import StanleyController
    from .lateral_lqr import ClippedLQR

    register_controller("LateralTracking-v0", "none", ZeroController)
    register_controller("LateralTracking-v0", "lqr-clipped", ClippedLQR)
    register_controller("LateralTracking-v0", "stanley", StanleyController)

    # LateralTracking-v0: the guaranteed MPC (robust invariant terminal set, tube) and its
    # explicit form (vehgym.baselines.lateral_mpc / lateral_empc / lateral_guarantee).
    from .lateral_empc import make_empc as _lat_empc
    from .lateral_mpc import make_mpc as _lat_mpc
    from .lateral_mpc import make_mpc_nominal as _lat_mpc_nominal

    register_controller("LateralTracking-v0", "mpc", _lat_mpc)
    register_controller("LateralTracking-v0", "mpc-nominal", _lat_mpc_nominal)
    register_controller("LateralTracking-v0", "empc", _lat_empc)

    # Platoon-v0 (issue 10): string-stability controllers
    from .platoon_string import register as _register_platoon_string

    _register_platoon_string()

    # Platoon-v0 (issue 10): formation controllers of the flocking paper (Controllers II and I)
    from .platoon_formation import make_flocking, make_flocking_stable

    register_controller("Platoon-v0", "flocking", make_flocking)
    register_controller("Platoon-v0", "flocking-stable", make_flocking_stable)
