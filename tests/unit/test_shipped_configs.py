"""The configs in policies/configs/ decode as rlslam-train reads them, and the
two-environment paper run differs from the paper run only in its environments."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from rlslam.apps.train import load_config

CONFIGS = Path(__file__).resolve().parents[2] / "policies" / "configs"


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_config_decodes(path: Path) -> None:
    assert load_config(path).learn.steps > 0


def test_two_environment_paper_run_is_the_paper_run_on_two_environments() -> None:
    one = load_config(CONFIGS / "paper-rbpf-500k.toml")
    two = load_config(CONFIGS / "paper-rbpf-500k-2envs.toml")
    assert (one.env.envs, two.env.envs) == (1, 2)
    assert msgspec.structs.replace(two, env=msgspec.structs.replace(two.env, envs=1)) == one
