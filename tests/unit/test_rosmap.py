"""ROS map_server maps: round trip, PGM flavours, PNG and other pictures, strict YAML."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from rlslam.adapters.rosmap import (
    RosMapError,
    load_ros_map,
    parse_map_yaml,
    ros_map_paths,
    save_ros_map,
    save_ros_map_array,
)


class Grid:
    """A small real map with the interface `save_ros_map` expects."""

    def __init__(self, cells: np.ndarray) -> None:
        self.cells = cells
        self.resolution = 0.1
        self.origin = (-1.5, 2.25)

    def trinary(self) -> np.ndarray:
        return self.cells


def test_save_then_load_round_trips_the_trinary_map(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    cells = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(7, 11))
    pgm, yaml = save_ros_map(tmp_path / "m", Grid(cells))
    loaded = load_ros_map(yaml)
    np.testing.assert_array_equal(loaded.trinary(), cells)
    assert loaded.resolution == 0.1 and loaded.origin == (-1.5, 2.25)
    assert pgm.read_bytes().startswith(b"P5\n11 7\n255\n")
    assert not list(tmp_path.glob(".*tmp"))


def test_the_image_top_row_is_the_maps_highest_row(tmp_path: Path) -> None:
    cells = np.zeros((3, 2), dtype=np.int8)
    cells[2, 0] = 100  # top-left in the world (row = y)
    pgm, _ = save_ros_map_array(tmp_path / "m", cells, 0.05, (0.0, 0.0))
    assert pgm.read_bytes()[-6:] == bytes([0, 254, 254, 254, 254, 254])


def test_ascii_pgm_with_comments_and_negate_loads(tmp_path: Path) -> None:
    (tmp_path / "a.pgm").write_text("P2\n# made by hand\n3 1\n15\n0 15 7\n")
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm  # the picture\nresolution: 0.5\norigin: [1, 2, 0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    m = load_ros_map(tmp_path / "a.yaml")
    assert m.image.tolist() == [[0, 255, 119]]
    assert m.trinary().tolist() == [[0, 100, -1]]


@pytest.mark.parametrize(
    ("yaml", "needle"),
    [
        ("image: a.pgm\nresolution: 0.05\n", "missing origin"),
        ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\ncolour: red\n", "valid keys"),
        ("image: a.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution"),
        ("image: a.pgm\nresolution: 0.05\norigin: [0, 0]\n", "origin"),
        ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: raw\n", "mode"),
        ("just text\n", "key: value"),
        ("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "cannot read image"),
        ("image: a.pgm\nresolution: nan\norigin: [0, 0, 0]\n", "resolution"),
        ("image: a.pgm\nresolution: 0.05\norigin: [inf, 0, 0]\n", "origin"),
        # numbers a raster cannot be made of: one line, not an overflow or an index error
        ("image: a.pgm\nresolution: 1e300\norigin: [0, 0, 0]\n", "resolution must be from"),
        ("image: a.pgm\nresolution: 1e-300\norigin: [0, 0, 0]\n", "resolution must be from"),
        ("image: a.pgm\nresolution: 0.05\norigin: [1e300, 0, 0]\n", "within ±100,000"),
        ('image: "a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n', "unterminated string"),
        ('image: "a\\q.pgm"\nresolution: 0.05\norigin: [0, 0, 0]\n', "bad escape"),
        ('image: "a.pgm" b\nresolution: 0.05\norigin: [0, 0, 0]\n', "after the closing quote"),
    ],
)
def test_bad_map_files_raise_one_line(tmp_path: Path, yaml: str, needle: str) -> None:
    (tmp_path / "a.pgm").write_bytes(b"P5\n1 1\n255\n\x00")
    (tmp_path / "a.yaml").write_text(yaml)
    with pytest.raises(RosMapError, match=needle) as info:
        load_ros_map(tmp_path / "a.yaml")
    assert "\n" not in str(info.value)


def test_truncated_and_non_pgm_images_are_rejected(tmp_path: Path) -> None:
    (tmp_path / "a.yaml").write_text("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    (tmp_path / "a.pgm").write_bytes(b"P5\n4 4\n255\n\x00\x00")
    with pytest.raises(RosMapError, match="pixels"):
        load_ros_map(tmp_path / "a.yaml")
    for junk in (b"\x89PNG....", b"GIF89a", b"plain text, no picture"):
        (tmp_path / "a.pgm").write_bytes(junk)
        with pytest.raises(RosMapError, match=r"a\.pgm: ") as info:
            load_ros_map(tmp_path / "a.yaml")
        assert "\n" not in str(info.value)


def test_a_picture_over_pillows_size_limit_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from PIL import Image

    Image.fromarray(np.zeros((40, 60), np.uint8)).save(tmp_path / "big.png")
    (tmp_path / "a.yaml").write_text("image: big.png\nresolution: 0.05\norigin: [0, 0, 0]\n")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)  # 2,400 pixels: twice over is refused
    with pytest.raises(RosMapError, match=r"big\.png: image too large") as info:
        load_ros_map(tmp_path / "a.yaml")
    assert "\n" not in str(info.value)
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 2000)  # over, not twice: loads, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_ros_map(tmp_path / "a.yaml").image.shape == (40, 60)


@pytest.mark.parametrize("mode", ["L", "LA", "RGB", "RGBA", "P", "I;16"])
def test_a_picture_image_reads_as_map_server_reads_it(tmp_path: Path, mode: str) -> None:
    """A PNG of the map that a PGM holds: the mean of its colours, alpha left out."""
    from PIL import Image

    rng = np.random.default_rng(1)
    cells = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(5, 9))
    save_ros_map(tmp_path / "m", Grid(cells))
    grey = load_ros_map(tmp_path / "m.yaml").image
    if mode == "I;16":
        picture = Image.fromarray(grey.astype(np.uint16) * 257)  # 16 bits, the same greys
    elif mode in ("RGB", "RGBA"):
        # colours whose mean is the grey: map_server averages the channels
        red = np.clip(grey.astype(int) + 30, 0, 255)
        blue = 3 * grey.astype(int) - red - grey.astype(int)
        ok = (blue >= 0) & (blue <= 255)
        red, blue = np.where(ok, red, grey), np.where(ok, blue, grey)
        planes = [red, grey, blue] + ([rng.integers(0, 256, grey.shape)] if mode == "RGBA" else [])
        picture = Image.fromarray(np.stack(planes, axis=-1).astype(np.uint8), mode)
    elif mode == "LA":
        alpha = rng.integers(0, 256, grey.shape)
        picture = Image.fromarray(np.stack([grey, alpha], axis=-1).astype(np.uint8), "LA")
    else:
        picture = Image.fromarray(grey).convert(mode)
    picture.save(tmp_path / "m.png")
    yaml = (tmp_path / "m.yaml").read_text().replace('"m.pgm"', '"m.png"')
    assert "m.png" in yaml
    (tmp_path / "p.yaml").write_text(yaml)
    loaded = load_ros_map(tmp_path / "p.yaml")
    np.testing.assert_array_equal(loaded.image, grey)
    np.testing.assert_array_equal(loaded.trinary(), cells)


@pytest.mark.parametrize(
    ("prefix", "line"),
    [
        ("run #1", 'image: "run #1.pgm"'),  # plain, YAML would read "run"
        ("a: b", 'image: "a: b.pgm"'),  # plain, invalid YAML
        ('say "hi" \\o', 'image: "say \\"hi\\" \\\\o.pgm"'),
        ("it's", 'image: "it\'s.pgm"'),
        ("tab\tnew\nline", 'image: "tab\\x09new\\x0aline.pgm"'),
        ("né\u2028😀", 'image: "né\\u2028😀.pgm"'),
    ],
)
def test_the_image_name_is_quoted_so_yaml_reads_it_back_exactly(
    tmp_path: Path, prefix: str, line: str
) -> None:
    pgm, yaml = save_ros_map_array(tmp_path / prefix, np.zeros((2, 3)), 0.05, (0.0, 0.0))
    assert pgm.name == prefix + ".pgm"
    assert yaml.read_text().splitlines()[0] == line
    assert load_ros_map(yaml).image.shape == (2, 3)


@pytest.mark.parametrize(
    ("value", "text"),
    [
        ("'it''s a.pgm'  # single-quoted", "it's a.pgm"),
        ('"\\x41\\u00e9\\U0001F600\\t\\\\"', "Aé😀\t\\"),
        ('"run #1.pgm" # comment', "run #1.pgm"),
        ("run #1.pgm", "run"),  # as YAML reads a plain scalar
    ],
)
def test_quoted_and_commented_values_read_as_yaml_reads_them(value: str, text: str) -> None:
    meta = parse_map_yaml(f"image: {value}\nresolution: 0.05\norigin: [0, 0, 0]\n", "m.yaml")
    assert meta["image"] == text


@pytest.mark.parametrize("name", ["m.yaml", "m.pgm", "m.YML", "m"])
def test_a_prefix_naming_one_of_the_files_loses_that_suffix(tmp_path: Path, name: str) -> None:
    pgm, yaml = save_ros_map_array(tmp_path / name, np.zeros((1, 1)), 0.05, (0.0, 0.0))
    assert (pgm, yaml) == (tmp_path / "m.pgm", tmp_path / "m.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pgm", "m.yaml"]
    assert ros_map_paths(tmp_path / "m.v2") == (tmp_path / "m.v2.pgm", tmp_path / "m.v2.yaml")
