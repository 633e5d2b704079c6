"""Shipped SB3 agents: ``agents/<EnvId>/<algo>.zip`` loaded as policies for evaluation.

An agent folder may hold ``<algo>_vecnormalize.pkl`` (observation normalization statistics saved
by ``train.py``); the loaded policy then normalizes observations exactly as during training.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["AGENTS_DIR", "shipped_agents", "load_agent", "SB3Policy"]

AGENTS_DIR = Path(__file__).resolve().parent.parent / "agents"
_ALGOS = ("ppo", "sac", "td3", "a2c", "ddpg")


class SB3Policy:
    """An SB3 model (plus optional VecNormalize statistics) behind the SB3 ``predict`` signature."""

    def __init__(
        self, model: Any, obs_rms: Any = None, clip_obs: float = 10.0, epsilon: float = 1e-8
    ) -> None:
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        o = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(o, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        return self.model.predict(
            self.normalize(np.asarray(observation)),
            state=state,
            episode_start=episode_start,
            deterministic=deterministic,
        )


def load_agent(path: str | Path) -> SB3Policy:
    """Load ``<algo>.zip`` (algorithm from the file name) and its normalization stats if present."""
    import pickle

    import stable_baselines3 as sb3

    path = Path(path)
    algo = path.stem.split("_")[0].lower()
    if algo not in _ALGOS:
        raise ValueError(
            f"cannot tell the algorithm of {path} (file name must start with one of {_ALGOS})"
        )
    model = getattr(sb3, algo.upper()).load(path, device="cpu")
    norm = path.with_name(f"{path.stem}_vecnormalize.pkl")
    obs_rms, clip = None, 10.0
    if norm.exists():
        with open(norm, "rb") as f:
            vn = pickle.load(f)
        obs_rms, clip = vn.obs_rms, vn.clip_obs
    return SB3Policy(model, obs_rms, clip)


def shipped_agents(env_id: str, root: Path = AGENTS_DIR) -> dict[str, Any]:
    """Name → zero-argument loader for every agent shipped for ``env_id`` (empty if none or if
    stable-baselines3 is not installed)."""
    folder = root / env_id
    if not folder.is_dir():
        return {}
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return {}
    return {f"sb3-{p.stem}": (lambda p=p: load_agent(p)) for p in sorted(folder.glob("*.zip"))}
