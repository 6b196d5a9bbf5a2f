"""`rlslam-eval table`'s markdown: each cell shows the spread over seeds, not only a mean."""

from __future__ import annotations

from rlslam.apps.eval import TABLE_CASES, EpisodeReport, table1_markdown


def episode(path_m: float, completed: bool, collisions: int = 0, seed: int = 0) -> EpisodeReport:
    """A finished episode with the fields a table cell reads; the rest are placeholders."""
    return EpisodeReport(
        path_length_m=path_m,
        completed=completed,
        completeness=1.0 if completed else 0.5,
        steps=10,
        collisions=collisions,
        wall_s=0.1,
        end="completed" if completed else "step-limit",
        seed=seed,
    )


def our_row(text: str, name: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(f"| {name} (ours) |"))
    return [cell.strip() for cell in line.strip("|").split("|")[1:]]


def test_a_cell_over_three_seeds_has_mean_range_completions_and_collisions() -> None:
    sometimes = [episode(4.0, True, seed=3), episode(6.5, False, 2, 4), episode(5.0, True, 0, 5)]
    always = [episode(10.0, True, seed=3), episode(12.0, True, seed=4), episode(11.0, True, 0, 5)]
    rows = {"p": [sometimes, always, always, sometimes]}
    text = table1_markdown(rows, "rbpf", "raster", seed=3)
    assert our_row(text, "p") == [
        "5.2* (4.0-6.5), 2/3, 2 coll.",
        "11.0 (10.0-12.0), 3/3",
        "11.0 (10.0-12.0), 3/3",
        "5.2* (4.0-6.5), 2/3, 2 coll.",
    ]
    assert "mean of 3 episode(s) (seeds 3..5)" in text
    assert len(our_row(text, "p")) == len(TABLE_CASES)


def test_one_episode_per_cell_keeps_the_papers_plain_cell() -> None:
    rows = {"p": [[episode(4.0, True)], [episode(2.0, False)]] * 2}
    assert our_row(table1_markdown(rows, "rbpf", "raster"), "p") == ["4.0", "2.0*"] * 2
