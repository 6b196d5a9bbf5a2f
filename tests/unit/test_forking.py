"""`forking.ScriptedChooser`: the base policy's choice, overridden at named calls."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rlslam.apps.forking import ScriptedChooser


class _Last:
    """A base chooser (the surrounding code's fake): the last candidate offered."""

    def __init__(self) -> None:
        self.resets = 0
        self.asked = 0

    def reset(self) -> None:
        self.resets += 1

    def choose(self, frontiers: Sequence[Any], costmap: Any, pose: Any) -> int:
        self.asked += 1
        return len(frontiers) - 1


def test_the_base_policy_chooses_except_at_overridden_calls_and_every_rank_taken_is_recorded() -> (
    None
):
    pose = np.zeros(3)
    plain = ScriptedChooser()
    plain.override = {1: 5}
    assert [plain.choose([0] * n, None, pose) for n in (3, 3, 4)] == [0, 2, 0]  # 5 → last offered
    base = _Last()
    chooser = ScriptedChooser(base=base)
    chooser.override = {1: 0}
    chooser.step = 7
    assert [chooser.choose([0] * n, None, pose) for n in (3, 2, 4)] == [2, 0, 3]
    assert chooser.taken == [2, 0, 3] and chooser.calls == [(7, 3), (7, 2), (7, 4)]
    assert base.asked == 2  # not asked at the overridden call
    chooser.reset()
    assert chooser.calls == [] and chooser.taken == [] and base.resets == 1
