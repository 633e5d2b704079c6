import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
# the explicit laws' on-disk region cache (vehgym/baselines/_law_cache.py): a private temporary
# dir per test process, never the user's ~/.cache
if "VEHGYM_CACHE_DIR" not in os.environ:
    import tempfile

    os.environ["VEHGYM_CACHE_DIR"] = tempfile.mkdtemp(prefix="vehgym-test-cache-")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import vehgym  # noqa: E402,F401  (registers the env ids)


class _ZeroPolicy:
    """The uncontrolled truck: zero action every step (SB3 predict signature)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(3, dtype=np.float32), state


@pytest.fixture(scope="session")
def uncontrolled_paper_episode():
    """TruckRollover-v0 paper scenario, no control, seed 0 (rolls over): one shared rollout."""
    import gymnasium as gym

    from vehgym.evaluation import rollout

    env = gym.make("TruckRollover-v0")
    try:
        return rollout(env, _ZeroPolicy(), seed=0, policy_name="none")
    finally:
        env.close()
