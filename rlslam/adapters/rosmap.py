"""ROS map_server maps: an image plus a flat YAML file of metadata.

The YAML holds `image`, `resolution` [m/pixel], `origin` [x, y, yaw] (the world
pose of the image's lower-left pixel), `negate`, `occupied_thresh`,
`free_thresh` and optionally `mode` (trinary or scale). It is parsed by a small
strict reader (flat `key: value` lines, numbers, plain or quoted strings and
one-level lists), so no YAML library is needed; the writer quotes the image name,
since a plain YAML scalar loses everything from a ` #` on and breaks at a `: `.
Images are 8-bit PGM, binary (P5) or ASCII (P2), read here, or any picture Pillow
reads (PNG, JPEG, BMP, TIFF ...), as map_server takes them: a pixel's value is the
mean of its colour channels, alpha left out (in trinary mode map_server ignores it),
16-bit ones scaled to 8 bits. What is written is PGM. A pixel's occupancy is
p = (255 − v)/255 (v/255 if `negate`); p > occupied_thresh is occupied, p <
free_thresh free, anything else unknown, as in map_server.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rlslam.adapters.files import write_atomic

_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
_REQUIRED = ("image", "resolution", "origin")
_FREE_PIXEL, _OCCUPIED_PIXEL, _UNKNOWN_PIXEL = 254, 0, 205  # map_saver's trinary values


class RosMapError(ValueError):
    """A ROS map file is malformed; the text names the file and the problem."""


class TrinaryGrid(Protocol):
    """What `save_ros_map` needs from a map (e.g. the SLAM `OccupancyGrid`)."""

    @property
    def resolution(self) -> float: ...

    @property
    def origin(self) -> tuple[float, float]: ...

    def trinary(self) -> npt.NDArray[np.int8]: ...


@dataclass(frozen=True)
class RosMap:
    """A loaded map_server map.

    Attributes:
        image: the pixels (grey values, see the module docstring), uint8 (H, W), first
            row at the top.
        resolution: pixel size [m].
        origin: (x0, y0), world position [m] of the lower-left corner of the image.
        yaw: origin yaw [rad] (map_server ignores it for rendering).
        negate: whether white means occupied.
        occupied_thresh: occupancy probability above which a pixel is occupied.
        free_thresh: occupancy probability below which a pixel is free.
    """

    image: npt.NDArray[np.uint8]
    resolution: float
    origin: tuple[float, float]
    yaw: float = 0.0
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196

    def trinary(self) -> npt.NDArray[np.int8]:
        """Occupancy as int8 (H, W) with row = y (bottom row first): -1, 0 or 100."""
        v = self.image.astype(np.float64) / 255.0
        p = v if self.negate else 1.0 - v
        out = np.full(self.image.shape, -1, dtype=np.int8)
        out[p > self.occupied_thresh] = 100
        out[p < self.free_thresh] = 0
        return out[::-1].copy()


# YAML's one-character escapes in double-quoted scalars, and the hex ones' digit counts
_ESCAPES = {
    "0": "\0", "a": "\a", "b": "\b", "t": "\t", "\t": "\t", "n": "\n", "v": "\v",
    "f": "\f", "r": "\r", "e": "\x1b", " ": " ", '"': '"', "/": "/", "\\": "\\",
    "N": "\x85", "_": "\xa0", "L": "\u2028", "P": "\u2029",
}  # fmt: skip
_HEX_DIGITS = {"x": 2, "u": 4, "U": 8}


def _quoted(text: str, where: str) -> tuple[str, str]:
    """Split `text`, which starts with a quote, into the YAML quoted scalar's value and
    the text after its closing quote; RosMapError if it is not closed or escapes badly."""
    quote, pos = text[0], 1
    out: list[str] = []
    while pos < len(text):
        char = text[pos]
        if char == quote and quote == "'" and text[pos + 1 : pos + 2] == "'":
            out.append("'")  # '' is a single quote inside '...'
            pos += 2
        elif char == quote:
            return "".join(out), text[pos + 1 :]
        elif char == "\\" and quote == '"':
            code = text[pos + 1 : pos + 2]
            digits = _HEX_DIGITS.get(code, 0)
            hex_text = text[pos + 2 : pos + 2 + digits]
            number = int(hex_text, 16) if re.fullmatch("[0-9a-fA-F]+", hex_text) else -1
            if digits and len(hex_text) == digits and 0 <= number <= sys.maxunicode:
                out.append(chr(number))
            elif code in _ESCAPES:
                out.append(_ESCAPES[code])
            else:
                raise RosMapError(f"{where}: bad escape \\{code} in {text!r}")
            pos += 2 + digits
        else:
            out.append(char)
            pos += 1
    raise RosMapError(f"{where}: unterminated string {text!r}")


def _uncomment(text: str) -> str:
    """`text` without a trailing YAML comment (a `#` after a space) and edge spaces."""
    return re.split(r"\s#", " " + text, maxsplit=1)[0].strip()


def _parse_value(text: str, where: str) -> object:
    text = text.strip()
    if text[:1] in ("'", '"'):
        value, rest = _quoted(text, where)
        if _uncomment(rest):
            raise RosMapError(f"{where}: text after the closing quote in {text!r}")
        return value
    text = _uncomment(text)
    if text.startswith("["):
        if not text.endswith("]"):
            raise RosMapError(f"{where}: unterminated list {text!r}")
        return [_parse_value(t, where) for t in text[1:-1].split(",") if t.strip()]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def yaml_string(text: str) -> str:
    """`text` as a YAML double-quoted scalar that every YAML reader (and map_server)
    reads back exactly: backslash, quote and unprintable characters escaped."""
    out = []
    for char in text:
        code = ord(char)
        if char in '"\\':
            out.append("\\" + char)
        elif char.isprintable():
            out.append(char)
        else:
            out.append(
                f"\\x{code:02x}"
                if code < 0x100
                else f"\\u{code:04x}"
                if code < 0x10000
                else f"\\U{code:08x}"
            )
    return '"' + "".join(out) + '"'


def _entries(text: str) -> Iterator[tuple[int, str, str, str, str]]:
    """(line number, line, key, ":" or "", the text after it) of each line of a map
    YAML that is not blank or a comment."""
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line and not line.startswith("#"):
            key, sep, value = line.partition(":")
            yield n, raw, key.strip(), sep, value


def parse_map_yaml(text: str, source: str) -> dict[str, object]:
    """Parse map_server's flat YAML; raise RosMapError naming `source` and the line."""
    out: dict[str, object] = {}
    for n, raw, key, sep, value in _entries(text):
        if not sep or not _uncomment(value):
            raise RosMapError(f"{source}:{n}: expected 'key: value', got {raw.strip()!r}")
        if key not in _KEYS:
            raise RosMapError(f"{source}:{n}: unknown key {key!r}; valid keys: {', '.join(_KEYS)}")
        out[key] = _parse_value(value, f"{source}:{n}")
    missing = [k for k in _REQUIRED if k not in out]
    if missing:
        raise RosMapError(f"{source}: missing {', '.join(missing)}")
    return out


def _read_image(path: Path) -> npt.NDArray[np.uint8]:
    """A map's image as grey values (see the module docstring); RosMapError if unreadable."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RosMapError(f"{path}: cannot read image: {exc.strerror}") from exc
    return _read_pgm(path, data) if data[:2] in (b"P5", b"P2") else _read_picture(path)


def _read_picture(path: Path) -> npt.NDArray[np.uint8]:
    """A PNG, JPEG, ... through Pillow: the mean of the colour channels, alpha left out.

    A map of a big building is no decompression bomb: Pillow's warning above 89 M
    pixels is silenced; its refusal above twice that is one line, as every error here.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as opened:
                opened.load()
                picture: Image.Image = opened
    except UnidentifiedImageError:
        raise RosMapError(
            f"{path}: not an image; valid: PGM (P5, P2) or a picture format (PNG, JPEG ...)"
        ) from None
    except Image.DecompressionBombError as exc:
        raise RosMapError(f"{path}: image too large: {exc}") from None
    except (OSError, ValueError) as exc:
        raise RosMapError(f"{path}: cannot read image: {exc}") from exc
    if picture.mode == "L":  # grey already: no copy in floats
        return np.array(picture, dtype=np.uint8)
    if picture.mode.startswith("I;16") or picture.mode == "I":  # 16-bit grey
        pixels = np.asarray(picture, dtype=np.float64) * (255.0 / 65535.0)
    else:
        colour = [b for b in picture.getbands() if b != "A"]
        if picture.mode not in ("LA", "RGB", "RGBA"):  # palette, bilevel, CMYK ...
            picture = picture.convert("RGBA")
            colour = ["R", "G", "B"]
        pixels = np.mean([np.asarray(picture.getchannel(b), np.float64) for b in colour], axis=0)
    return np.round(np.clip(pixels, 0.0, 255.0)).astype(np.uint8)


def _read_pgm(path: Path, data: bytes) -> npt.NDArray[np.uint8]:
    """An 8-bit PGM's pixels, scaled to 0-255 from its maxval."""
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.find(b"\n", pos) + 1 or len(data)
            continue
        end = pos
        while end < len(data) and not data[end : end + 1].isspace():
            end += 1
        if end == pos:
            raise RosMapError(f"{path}: truncated PGM header")
        tokens.append(data[pos:end])
        pos = end
    magic = tokens[0]
    try:
        w, h, maxval = (int(t) for t in tokens[1:])
    except ValueError as exc:
        raise RosMapError(f"{path}: bad PGM header {tokens[1:]}") from exc
    if w <= 0 or h <= 0 or not 0 < maxval <= 255:
        raise RosMapError(f"{path}: need an 8-bit PGM with positive size, got {w}x{h} max {maxval}")
    if magic == b"P5":
        body = np.frombuffer(data, dtype=np.uint8, count=-1, offset=pos + 1)
    else:
        try:
            body = np.array(data[pos:].split(), dtype=np.int64)
        except ValueError as exc:
            raise RosMapError(f"{path}: bad P2 pixel data") from exc
    if body.size < w * h:
        raise RosMapError(f"{path}: {body.size} pixels, header says {w}x{h}")
    pixels = body[: w * h].reshape(h, w)
    if pixels.max() > maxval:
        raise RosMapError(f"{path}: pixel value above maxval {maxval}")
    if maxval == 255:  # map_saver's: the values as they are, no copy in floats
        return pixels.astype(np.uint8)
    return np.round(pixels * (255.0 / maxval)).astype(np.uint8)


def _number(meta: dict[str, object], key: str, default: float, source: str) -> float:
    value = meta.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RosMapError(f"{source}: {key} must be a number, got {value!r}")
    return float(value)


def map_yaml_image(yaml_path: str | os.PathLike[str]) -> Path | None:
    """The image a map YAML names (its folder joined with its `image`), or None when
    the file cannot be read or names none: a lenient look, for the tools' check that
    no output overwrites an input (`load_ros_map` says what is wrong with the file)."""
    path = Path(yaml_path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return None
    for _, _, key, sep, value in _entries(text):
        if sep and key == "image":
            try:
                image = _parse_value(value, str(path))
            except RosMapError:
                return None
            return path.parent / str(image) if isinstance(image, str) and image else None
    return None


_RESOLUTION_M = (0.001, 1000.0)
"""[m per pixel] the resolutions a map may state: a millimetre to a kilometre."""


def load_ros_map(yaml_path: str | os.PathLike[str]) -> RosMap:
    """Load a map_server map (YAML + image); raise RosMapError with one clear line, which
    names the YAML as `yaml_path` gives it and the image as its folder joined with the
    YAML's `image`."""
    path = Path(yaml_path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:  # an OSError's text names the file again
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise RosMapError(f"{path}: cannot read map YAML: {reason}") from exc
    from rlslam.adapters.worlds.checks import MAX_COORDINATE_M  # a world's own bound

    meta = parse_map_yaml(text, str(path))
    origin = meta["origin"]
    if not (
        isinstance(origin, list)
        and len(origin) == 3
        and all(isinstance(v, int | float) and abs(v) <= MAX_COORDINATE_M for v in origin)
    ):
        raise RosMapError(
            f"{path}: origin must be [x, y, yaw] of numbers within ±{MAX_COORDINATE_M:,.0f},"
            f" got {origin!r}"
        )
    resolution = _number(meta, "resolution", 0.0, str(path))
    low, high = _RESOLUTION_M
    if not low <= resolution <= high:
        raise RosMapError(
            f"{path}: resolution must be from {low} to {high:g} m per pixel, got {resolution}"
        )
    occ = _number(meta, "occupied_thresh", 0.65, str(path))
    free = _number(meta, "free_thresh", 0.196, str(path))
    if not 0 <= free <= occ <= 1:
        raise RosMapError(f"{path}: need 0 <= free_thresh <= occupied_thresh <= 1")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        raise RosMapError(f"{path}: mode {mode!r} not supported; valid: trinary, scale")
    negate = meta.get("negate", 0)
    if negate not in (0, 1):
        raise RosMapError(f"{path}: negate must be 0 or 1, got {negate!r}")
    image = path.parent / str(meta["image"])
    return RosMap(
        image=_read_image(image),
        resolution=resolution,
        origin=(float(origin[0]), float(origin[1])),
        yaw=float(origin[2]),
        negate=bool(negate),
        occupied_thresh=occ,
        free_thresh=free,
    )


def ros_map_paths(prefix: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The PGM and YAML paths of the map with output prefix `prefix`.

    A prefix ending in `.yaml`, `.yml` or `.pgm` (any case) names one of the two files,
    so that suffix is dropped: `--out e1.yaml` writes `e1.yaml` and `e1.pgm`, not
    `e1.yaml.yaml`.
    """
    base = Path(prefix)
    if base.name in ("", ".."):  # ".", "..", "/": a folder, which names no file
        raise ValueError(
            f"{str(prefix)!r} is a folder; give a file prefix such as {str(base / 'map')!r}"
        )
    if base.suffix.lower() in (".yaml", ".yml", ".pgm") and base.stem:
        base = base.with_suffix("")
    return base.with_name(base.name + ".pgm"), base.with_name(base.name + ".yaml")


def save_ros_map_array(
    prefix: str | os.PathLike[str],
    trinary: npt.ArrayLike,
    resolution: float,
    origin: tuple[float, float],
) -> tuple[Path, Path]:
    """Write `prefix.pgm` (P5) and `prefix.yaml`, each atomically.

    Args:
        prefix: output path without extension (see `ros_map_paths`); its folder
            must exist.
        trinary: int (H, W), row = y (bottom row first): -1 unknown, 0 free, 100 occupied.
        resolution: cell size [m].
        origin: world position (x0, y0) [m] of the lower-left corner of cell [0, 0].

    Returns:
        The paths of the PGM and YAML files.
    """
    grid = np.asarray(trinary)
    if grid.ndim != 2 or grid.size == 0:
        raise RosMapError(f"map to save must be a non-empty 2-D array, got shape {grid.shape}")
    pixels = np.full(grid.shape, _UNKNOWN_PIXEL, dtype=np.uint8)
    pixels[grid == 0] = _FREE_PIXEL
    pixels[grid == 100] = _OCCUPIED_PIXEL
    pixels = pixels[::-1]
    pgm, yaml = ros_map_paths(prefix)
    h, w = grid.shape[0], grid.shape[1]
    write_atomic(pgm, f"P5\n{w} {h}\n255\n".encode() + pixels.tobytes())
    text = (
        f"image: {yaml_string(pgm.name)}\n"
        f"resolution: {float(resolution)!r}\n"
        f"origin: [{float(origin[0])!r}, {float(origin[1])!r}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
        "mode: trinary\n"
    )
    write_atomic(yaml, text.encode())
    return pgm, yaml


def save_ros_map(prefix: str | os.PathLike[str], grid: TrinaryGrid) -> tuple[Path, Path]:
    """Write any grid with `.trinary()`, `.resolution` and `.origin` as a ROS map."""
    x0, y0 = grid.origin
    return save_ros_map_array(prefix, grid.trinary(), grid.resolution, (x0, y0))
