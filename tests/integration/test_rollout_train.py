"""`rlslam-train --policy map` with `[learn] algo = "rollout"`: labels, fit, policy file."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
import torch

from rlslam.adapters.checkpoints import load_policy_file, read_document
from rlslam.adapters.worlds import load_world
from rlslam.apps import train
from rlslam.apps.forking import ForkableEpisode
from rlslam.apps.rollout_data import load_dataset
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner
from rlslam.domain.frontier_search import Frontier
from rlslam.domain.planning import Costmap, FloatArray
from rlslam.domain.policy.documents import POLICY_FORMAT
from rlslam.domain.policy.map_chooser import CandidateChooser

WORLD = Path(__file__).resolve().parents[1] / "data" / "worlds" / "three-rooms.toml"
TINY = f"""
policy = "map"
[env]
worlds = ["{WORLD}"]
generated = 0
slam = "ground-truth"
[learn]
algo = "rollout"
[map]
width = 8
distance_scale = 1.0
gain_scale = 1.0
[map.crop]
candidates = 3
robot_cells = 8
robot_cell_m = 0.5
candidate_cells = 4
candidate_cell_m = 0.5
[map.rollout]
decisions = 2
holdout = 0
epochs = 3
"""


def _train(tmp_path: Path, name: str, text: str = TINY) -> Path:
    config = tmp_path / f"{name}.toml"
    config.write_text(text)
    run = tmp_path / name
    assert train.main(["--config", str(config), "--out", str(run), "--no-progress"]) == 0
    return run


def test_rollout_labels_equal_direct_forks_and_the_run_is_deterministic(tmp_path: Path) -> None:
    run = _train(tmp_path, "a")
    meta, data = load_dataset(run / "dataset.npz")
    assert meta["worlds_done"] == 1 and len(data["call"]) == 2
    world = load_world(str(WORLD))
    frontier = FrontierConfig(distance_scale=1.0, gain_scale=1.0)
    greedy = ForkableEpisode(world, "middle", 0, frontier).finish()
    assert np.all(data["path_m"][:, 0] == np.float32(greedy["path_m"]))
    base = ForkableEpisode(world, "middle", 0, frontier)
    for i in np.argsort(data["step"], kind="stable"):  # a direct fork at each labelled choice
        while base.exploration.explorer.steps < data["step"][i]:
            base.step()
        for rank in range(1, int(data["valid"][i].sum())):
            fork = copy.deepcopy(base)
            fork.chooser.override = {int(data["call"][i]): rank}
            assert data["path_m"][i, rank] == np.float32(fork.finish()["path_m"])
    policy = read_document(run / "policy.pt", POLICY_FORMAT)
    assert policy["variant"] == "map-candidates" and policy["metrics"]["epoch"] == 3
    planner = load_policy_file(run / "policy.pt")  # rlslam-eval --planner rebuilds it
    assert isinstance(planner, FrontierPlanner) and isinstance(planner.chooser, CandidateChooser)
    rows = (run / "metrics.csv").read_text().splitlines()
    assert len(rows) == 5 and float(rows[-1].split(",")[1]) < float(rows[1].split(",")[1])
    again = _train(tmp_path, "b")  # the same config and seed: the same labels and weights
    same = load_dataset(again / "dataset.npz")[1]
    assert all(np.array_equal(same[k], v, equal_nan=True) for k, v in data.items())
    other = read_document(again / "policy.pt", POLICY_FORMAT)["weights"]
    assert all(torch.equal(other[k], v) for k, v in policy["weights"].items())
    _train(tmp_path, "a")  # a rerun continues the dataset: nothing left to label
    assert load_dataset(run / "dataset.npz")[0]["wall_s"] == meta["wall_s"]


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (("decisions = 2", "decisions = 0"), "map.rollout.decisions must be > 0"),
        (('policy = "map"', 'policy = "paper"'), 'needs policy = "map"'),
        (("holdout = 0", "holdout = 1"), "more training worlds"),
        (("holdout = 0", "hold_out = 1"), "hold_out"),
    ],
)
def test_bad_rollout_configs_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: tuple[str, str], fragment: str
) -> None:
    config = tmp_path / "bad.toml"
    config.write_text(TINY.replace(*edit))
    assert train.main(["--config", str(config), "--out", str(tmp_path / "run")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], lines


def test_a_dataset_made_with_other_settings_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rlslam.apps.rollout_data import save_dataset

    run = tmp_path / "run"
    run.mkdir()
    save_dataset(run / "dataset.npz", {"weights": [3.0, 1.0]}, {"path_m": np.zeros((0, 3))})
    config = tmp_path / "c.toml"
    config.write_text(TINY)
    assert train.main(["--config", str(config), "--out", str(run), "--no-progress"]) == 2
    assert "made with other settings" in capsys.readouterr().err


def test_shards_of_adjoining_worlds_merge_and_others_are_refused(tmp_path: Path) -> None:
    from rlslam.apps.cli import UsageError
    from rlslam.apps.rollout_data import merge, save_dataset

    def shard(name: str, first: int, worlds: list[int], weights: float = 1.0) -> Path:
        n = len(worlds)
        arrays = {k: np.zeros((n, 3)) for k in ("path_m", "completed", "collisions", "valid")}
        arrays |= {k: np.zeros((n, 3, 2)) for k in ("robot", "candidates", "features")}
        arrays |= {"world": np.array(worlds), "call": np.arange(n), "step": np.arange(n)}
        meta = {"weights": [weights, 8.0], "first": first, "worlds_done": len(set(worlds)),
                "wall_s": 10.0}  # fmt: skip
        save_dataset(tmp_path / name, meta, arrays)
        return tmp_path / name

    late, early = shard("b.npz", 2, [2, 2, 3]), shard("a.npz", 0, [0, 1])
    assert merge([late, early], tmp_path / "a.npz") == 4  # in place, in world order
    meta, data = load_dataset(tmp_path / "a.npz")
    assert meta["first"] == 0 and meta["wall_s"] == 20.0 and list(data["world"]) == [0, 1, 2, 2, 3]
    with pytest.raises(UsageError, match="not 4 where the others end"):
        merge([tmp_path / "a.npz", shard("c.npz", 5, [5])], tmp_path / "x.npz")
    with pytest.raises(UsageError, match="other settings"):
        merge([tmp_path / "a.npz", shard("d.npz", 4, [4], weights=3.0)], tmp_path / "x.npz")
    later = [shard("e.npz", 7, [7, 8]), shard("f.npz", 9, [9])]  # a later round, from world 7
    assert merge(later, tmp_path / "g.npz") == 3
    assert load_dataset(tmp_path / "g.npz")[0]["first"] == 7


class _Second:
    """A base policy other than the cheapest: the second candidate when offered."""

    def reset(self) -> None:
        """Stateless."""

    def choose(self, frontiers: Sequence[Frontier], costmap: Costmap, pose: FloatArray) -> int:
        return min(1, len(frontiers) - 1)


def test_labels_under_a_base_policy_equal_direct_forks_that_follow_it(tmp_path: Path) -> None:
    from rlslam.apps.rollout_data import label_world

    world = load_world(str(WORLD))
    (tmp_path / "c.toml").write_text(TINY)
    data = label_world(train.load_config(tmp_path / "c.toml"), 0, world, _Second())
    frontier = FrontierConfig(distance_scale=1.0, gain_scale=1.0)
    base = ForkableEpisode(world, "middle", 0, frontier, base=_Second())
    greedy = copy.deepcopy(base).finish()
    cheapest = ForkableEpisode(world, "middle", 0, frontier).finish()
    assert greedy["path_m"] != cheapest["path_m"]  # the base policy drives another episode
    checked = 0
    for i in np.argsort(data["step"], kind="stable"):
        while base.exploration.explorer.steps < data["step"][i]:
            base.step()
        call = int(data["call"][i])
        for rank in range(int(data["valid"][i].sum())):
            fork = copy.deepcopy(base)
            fork.chooser.override = {call: rank}
            assert data["path_m"][i, rank] == np.float32(fork.finish()["path_m"]), (i, rank)
            checked += 1
        assert data["path_m"][i, 1] == np.float32(greedy["path_m"])  # the rank it takes
    assert checked >= 4


def test_a_policy_file_as_base_is_labelled_under_its_chooser_and_a_changed_file_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = _train(tmp_path, "a")
    second = TINY.replace("decisions = 2", f'decisions = 2\nbase = "{first / "policy.pt"}"')
    run = _train(tmp_path, "b", second)
    meta, data = load_dataset(run / "dataset.npz")
    assert len(meta["base_sha256"]) == 64 and len(data["call"]) == 2
    planner = load_policy_file(first / "policy.pt")
    assert isinstance(planner, FrontierPlanner)
    frontier = FrontierConfig(distance_scale=1.0, gain_scale=1.0)
    greedy = ForkableEpisode(load_world(str(WORLD)), "middle", 0, frontier,
                             base=planner.chooser).finish()  # fmt: skip
    assert np.float32(greedy["path_m"]) in data["path_m"][0]  # the rank its chooser took
    (first / "policy.pt").write_bytes((first / "policy.pt").read_bytes() + b"\0")
    config = tmp_path / "b.toml"
    assert train.main(["--config", str(config), "--out", str(run), "--no-progress"]) == 2
    assert "made with other settings" in capsys.readouterr().err
    config.write_text(second.replace(str(first / "policy.pt"), str(tmp_path / "none.pt")))
    assert train.main(["--config", str(config), "--out", str(tmp_path / "c")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "map.rollout.base" in lines[0], lines


def test_a_later_round_labels_from_its_first_world_and_fits_with_the_earlier_rounds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import msgspec

    first = _train(tmp_path, "a")
    later = TINY.replace(f'worlds = ["{WORLD}"]', f'worlds = ["{WORLD}", "{WORLD}"]').replace(
        "decisions = 2", f'decisions = 2\nbase = "{first / "policy.pt"}"\nfirst = 1\n'
        f'extra = ["{first / "dataset.npz"}"]')  # fmt: skip
    run = _train(tmp_path, "b", later)
    meta, data = load_dataset(run / "dataset.npz")
    assert meta["first"] == 1 and set(data["world"]) == {1}  # only the worlds from first on
    record = msgspec.json.decode((run / "run.json").read_bytes())
    assert record["decisions"] == 4 and record["worlds"] == 2  # with the first round's 2
    config = tmp_path / "c.toml"
    config.write_text(later.replace("first = 1", "first = 0"))  # the extra overlaps world 0
    assert train.main(["--config", str(config), "--out", str(tmp_path / "c")]) == 2
    assert "holds worlds from map.rollout.first = 0 on" in capsys.readouterr().err
    twice = f'extra = ["{first / "dataset.npz"}", "{first / "dataset.npz"}"]'
    config.write_text(later.replace(f'extra = ["{first / "dataset.npz"}"]', twice))
    assert train.main(["--config", str(config), "--out", str(tmp_path / "d")]) == 2
    assert "holds worlds of an earlier one" in capsys.readouterr().err
