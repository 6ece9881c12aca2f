"""Navigation maps on disk: ROS ``map_server``'s format (a PGM image and its YAML).

:func:`save_map` writes an :class:`~mssr_drake.messages.OccupancyGrid` in the trinary
mode (occupied 0, free 254, unknown 205); :func:`load_map` reads one back. A file
that cannot be read ends in a :class:`MapError` naming it and what is wrong.
"""

from pathlib import Path

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.messages import OccupancyGrid
from mssr_drake.results import write_bytes_atomic

# ROS map_server's trinary values in the PGM.
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205


class MapError(MssrError, ValueError):
    """A map file that cannot be read, with what and where."""


def save_map(grid: OccupancyGrid, stem: str | Path) -> tuple[Path, Path]:
    """Writes ``stem.pgm`` and ``stem.yaml`` in ROS map_server's trinary format."""
    stem = Path(stem)
    tri = grid.trinary()
    image = np.full(tri.shape, PGM_UNKNOWN, np.uint8)
    image[tri == 0] = PGM_FREE
    image[tri == 1] = PGM_OCCUPIED
    image = image[::-1]  # PGM rows run top-down; the grid's row 0 is at the bottom
    ny, nx = image.shape
    pgm = f"P5\n# mssr-drake navigation map\n{nx} {ny}\n255\n".encode() + image.tobytes()
    pgm_path = write_bytes_atomic(stem.with_suffix(".pgm"), pgm)
    yaml_text = (f"image: {pgm_path.name}\nmode: trinary\nresolution: {grid.resolution:.6g}\n"
                 f"origin: [{grid.origin[0]:.6g}, {grid.origin[1]:.6g}, 0.0]\n"
                 "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    yaml_path = write_bytes_atomic(stem.with_suffix(".yaml"), yaml_text.encode())
    return pgm_path, yaml_path


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Reads a map_server YAML + PGM back (trinary: occupied cells get hit_threshold hits)."""
    import yaml

    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text())
        image_path = yaml_path.parent / meta["image"]
        resolution = float(meta["resolution"])
        origin = np.asarray(meta["origin"][:2], float)
        negate = int(meta.get("negate", 0))
        occupied_thresh = float(meta.get("occupied_thresh", 0.65))
        free_thresh = float(meta.get("free_thresh", 0.196))
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as e:
        raise MapError(f"{yaml_path}: not a map_server YAML: {e}") from None
    image = _read_pgm(image_path)[::-1].astype(float)
    p = image / 255.0 if negate else (255.0 - image) / 255.0
    grid = OccupancyGrid.empty(origin, resolution, image.shape[1] * resolution,
                               image.shape[0] * resolution)
    grid.hits[p > occupied_thresh] = grid.hit_threshold
    grid.free[:, p < free_thresh] = True
    return grid


def _read_pgm(path: Path) -> np.ndarray:
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise MapError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return _parse_pgm(data)
    except (ValueError, IndexError) as e:
        raise MapError(f"{path}: not a readable PGM: {e}") from None


def _parse_pgm(data: bytes) -> np.ndarray:
    tokens, pos = [], 0
    while len(tokens) < 4:
        if pos >= len(data):
            raise ValueError("truncated header")
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[pos:end])
        pos = end
    if tokens[0] != b"P5" or int(tokens[3]) != 255:
        raise ValueError("not an 8-bit binary PGM (P5)")
    nx, ny = int(tokens[1]), int(tokens[2])
    pixels = np.frombuffer(data[pos + 1:pos + 1 + nx * ny], np.uint8)
    if pixels.size != nx * ny:
        raise ValueError(f"truncated ({pixels.size} of {nx * ny} pixels)")
    return pixels.reshape(ny, nx)
