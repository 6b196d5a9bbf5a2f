"""rlslam: active SLAM with reinforcement-learning planners and a Rao-Blackwellized particle filter.

`import rlslam` stays light: it imports no simulator, transport, recorder, learning
library or Gymnasium, so a command-line tool refuses a bad flag without loading
them. The Gymnasium environment `rlslam/Explore-v0` is registered by
`rlslam.adapters.gym` when it is imported; `gymnasium.make` imports it for you with
the id `"rlslam.adapters.gym:rlslam/Explore-v0"`.
"""

from __future__ import annotations

__version__ = "0.1.0"
