"""rlslam: active SLAM with reinforcement-learning planners and a Rao-Blackwellized particle filter.

`import rlslam` stays light: it registers the Gymnasium environment id (a string
only) and imports no simulator, transport or recorder.
"""

from __future__ import annotations

__version__ = "0.1.0"


def _register_envs() -> None:
    """Register `rlslam/Explore-v0` with Gymnasium if Gymnasium is importable."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a core dependency
        return
    if "rlslam/Explore-v0" not in gymnasium.registry:
        gymnasium.register(id="rlslam/Explore-v0", entry_point="rlslam.adapters.gym:ExploreEnv")


_register_envs()
