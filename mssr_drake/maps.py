"""Navigation maps on disk: ROS ``map_server``'s format (an image and its YAML).

:func:`save_map` writes an :class:`~mssr_drake.messages.OccupancyGrid` in the trinary
mode (occupied 0, free 254, unknown 205); :func:`read_ros_map` reads any map_server map
as map_server does (ROS 1's map_server and Nav2's ``map_io`` agree), and :func:`load_map`
makes one a grid again. A file that cannot be read ends in a :class:`MapError` naming it
and what is wrong.

The reading: the image's shade is the mean of its colour channels (and of its alpha in
the trinary mode), ``occ = 1 − shade`` (``shade`` with ``negate``), and

- trinary (the default): ``occ > occupied_thresh`` occupied, ``occ < free_thresh`` free,
  anything else unknown;
- scale: a pixel that is not opaque is unknown; otherwise as trinary, the values between
  the thresholds being costs, not obstacles (free here);
- raw: the pixel's value itself is the occupancy in percent, 0 … 100; above is unknown.
  Above ``occupied_thresh`` × 100 is occupied here, the rest free (costs).

The image's top row is the map's far edge; ``origin`` is the pose (x, y, yaw) of the
lower-left pixel's outer corner, the map turned by yaw about it.
"""

import dataclasses as dc
import functools
import math
import warnings
from pathlib import Path

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.messages import OccupancyGrid
from mssr_drake.results import write_bytes_atomic

# ROS map_server's trinary values in the PGM.
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
# A map's cells as read (map_server's 100, 0 and -1).
OCCUPIED, FREE, UNKNOWN = 1, 0, -1
MODES = ("trinary", "scale", "raw")
#: The largest map read (cells): a 350 m square at 5 cm (the pixels are read as floats, 32
#: bytes a cell; Pillow's own bound against decompression bombs is 8.9·10⁷ pixels).
MAX_CELLS = 5 * 10**7
#: The largest map YAML read [bytes] (a map_server YAML is a few lines).
MAX_MAP_YAML_BYTES = 64 * 1024
#: The largest map image file read [bytes].
MAX_IMAGE_BYTES = 512 * 1024 * 1024


class MapError(MssrError, ValueError):
    """A map file that cannot be read, with what and where."""


def save_map(grid: OccupancyGrid, stem: str | Path) -> tuple[Path, Path]:
    """Writes ``stem.pgm`` and ``stem.yaml`` in ROS map_server's trinary format."""
    stem = Path(stem)
    tri = grid.trinary()
    image = np.full(tri.shape, PGM_UNKNOWN, np.uint8)
    image[tri == 0] = PGM_FREE
    image[tri == 1] = PGM_OCCUPIED
    # PGM rows run top-down; the grid's row 0 is at the bottom
    return save_image_map(image[::-1], stem, grid.resolution, (*grid.origin[:2], 0.0))


def save_image_map(image, stem: str | Path, resolution: float, origin,
                   comment: str = "mssr-drake navigation map") -> tuple[Path, Path]:
    """Writes an 8-bit grey ``image`` (rows top-down, as a map_server image) as
    ``stem.pgm`` and its trinary ``stem.yaml`` (``origin``: x, y, yaw)."""
    stem = Path(stem)
    image = np.asarray(image, np.uint8)
    ny, nx = image.shape
    pgm = f"P5\n# {comment}\n{nx} {ny}\n255\n".encode() + image.tobytes()
    pgm_path = write_bytes_atomic(stem.with_suffix(".pgm"), pgm)
    yaml_text = (f"image: {pgm_path.name}\nmode: trinary\nresolution: {resolution:.6g}\n"
                 f"origin: [{', '.join(repr(float(f'{v:.6g}')) for v in origin)}]\n"
                 "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    yaml_path = write_bytes_atomic(stem.with_suffix(".yaml"), yaml_text.encode())
    return pgm_path, yaml_path


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Reads a map_server map (:func:`read_ros_map`) as a navigation grid: occupied cells get
    ``hit_threshold`` hits, free cells are free in every layer, unknown cells neither. The
    grid's axes are the world's: a map turned by a yaw is refused."""
    ros_map = read_ros_map(yaml_path)
    if ros_map.origin[2] != 0.0:
        raise MapError(f"{ros_map.path}: its origin is turned by {ros_map.origin[2]:g} rad; a "
                       "navigation grid's rows run along the world's x (mssr world from-map "
                       "takes turned maps)")
    rows, cols = ros_map.cells.shape
    grid = OccupancyGrid.empty(ros_map.origin[:2], ros_map.resolution,
                               cols * ros_map.resolution, rows * ros_map.resolution)
    grid.set_counts(hits=np.where(ros_map.cells == OCCUPIED, grid.hit_threshold, 0),
                    free=(ros_map.cells == FREE)[None])
    return grid




@dc.dataclass(frozen=True)
class RosMap:
    """A map_server map as read: ``cells`` (rows, cols) of OCCUPIED / FREE / UNKNOWN, row 0
    at the bottom (the image's last row), and its YAML's values."""

    path: Path
    image: Path
    cells: np.ndarray
    resolution: float
    origin: tuple[float, float, float]       # x [m], y [m], yaw [rad]
    mode: str = "trinary"
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196

    @property
    def size_m(self) -> tuple[float, float]:
        rows, cols = self.cells.shape
        return cols * self.resolution, rows * self.resolution

    def to_world(self, points):
        """Map-frame points (..., 2) [m] (from the lower-left corner, along its rows and
        columns) -> world x, y [m]."""
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        p = np.asarray(points, float)
        return np.stack([x0 + c * p[..., 0] - s * p[..., 1],
                         y0 + s * p[..., 0] + c * p[..., 1]], axis=-1)

    def world_corners(self) -> np.ndarray:
        """The map's four corners in the world (4, 2)."""
        w, h = self.size_m
        return self.to_world(np.array([[0, 0], [w, 0], [w, h], [0, h]], float))


def _number(meta: dict, key: str, where: str, default=None) -> float:
    if key not in meta:
        if default is None:
            raise MapError(f"{where}: not a map_server YAML: no '{key}' (it has image, "
                           "resolution, origin, occupied_thresh, free_thresh, negate)")
        return default
    value = meta[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise MapError(f"{where}: {key} must be a finite number, not {value!r}")
    return float(value)


def read_known_map(yaml_path: str | Path) -> RosMap:
    """:func:`read_ros_map`, read once per file as it is on disk (the localizer, the planner's
    static layer and the checks of one run, and a Monte Carlo worker's samples, share it):
    the cells are read-only."""
    path = Path(yaml_path)
    try:
        stat = path.stat()
    except OSError as e:
        raise MapError(f"{path}: cannot read: {e.strerror}") from None
    return _read_known_map(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=4)
def _read_known_map(path: str, mtime_ns: int, size: int) -> RosMap:
    ros_map = read_ros_map(path)
    ros_map.cells.flags.writeable = False
    return ros_map


def cells_at(ros_map: RosMap, xy) -> np.ndarray:
    """The map's cells (OCCUPIED / FREE / UNKNOWN) at world points (..., 2): UNKNOWN off it."""
    x0, y0, yaw = ros_map.origin
    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(xy, float)
    dx, dy = p[..., 0] - x0, p[..., 1] - y0
    col = np.floor((c * dx + s * dy) / ros_map.resolution).astype(np.int64)
    row = np.floor((-s * dx + c * dy) / ros_map.resolution).astype(np.int64)
    rows, cols = ros_map.cells.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    out = np.full(p.shape[:-1], UNKNOWN, np.int8)
    out[inside] = ros_map.cells[row[inside], col[inside]]
    return out


def read_ros_map(yaml_path: str | Path) -> RosMap:
    """Reads a map_server map; raises :class:`MapError` naming the file and what is
    wrong (a missing image, a YAML without the keys, an image that does not decode)."""
    import yaml

    from mssr_drake.inputs import InputError, Yaml12Loader, check_yaml_bounds, read_text

    yaml_path = Path(yaml_path)
    where = str(yaml_path)
    try:
        text = read_text(yaml_path, what="map", max_bytes=MAX_MAP_YAML_BYTES)
        check_yaml_bounds(text, what=where)
        meta = yaml.load(text, Loader=Yaml12Loader)   # (5e-2 a number, as map_server reads it)
    except InputError as e:
        raise MapError(str(e)) from None
    except yaml.YAMLError as e:
        first = " ".join(str(e).split())[:100]
        raise MapError(f"{where}: not a map_server YAML: {first}") from None
    if not isinstance(meta, dict):
        raise MapError(f"{where}: not a map_server YAML (a mapping of image, resolution, "
                           "origin, …)")
    image = meta.get("image")
    if not isinstance(image, str) or not image:
        raise MapError(f"{where}: not a map_server YAML: no 'image' (the map's image file)")
    resolution = _number(meta, "resolution", where)
    if not resolution > 0:
        raise MapError(f"{where}: resolution must be > 0 m per cell, not {resolution:g}")
    if "origin" not in meta:
        raise MapError(f"{where}: not a map_server YAML: no 'origin' (the lower-left "
                       "corner's x, y, yaw)")
    origin = meta.get("origin")
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapError(f"{where}: origin must be [x, y, yaw], not {origin!r}")
    origin = tuple(_number({"origin": v}, "origin", where) for v in origin)
    occupied = _number(meta, "occupied_thresh", where, 0.65)
    free = _number(meta, "free_thresh", where, 0.196)
    if not 0.0 <= free < occupied <= 1.0:
        raise MapError(f"{where}: the thresholds must be 0 <= free_thresh < occupied_thresh "
                           f"<= 1, not {free:g} and {occupied:g}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapError(f"{where}: negate must be 0 or 1, not {negate!r}")
    mode = meta.get("mode", "trinary")
    if mode not in MODES:
        raise MapError(f"{where}: mode must be one of {', '.join(MODES)}, not {mode!r}")
    image_path = Path(image) if Path(image).is_absolute() else yaml_path.parent / image
    shade, alpha = _read_image(image_path)
    cells = classify(shade, alpha, mode=mode, negate=bool(negate), occupied_thresh=occupied,
                     free_thresh=free)
    return RosMap(path=yaml_path, image=image_path, cells=cells[::-1].copy(),
                  resolution=resolution, origin=origin, mode=mode, negate=bool(negate),
                  occupied_thresh=occupied, free_thresh=free)


def _read_image(path: Path):
    """(shade, alpha) of an image (rows top-down), each (rows, cols) in [0, 1]; alpha is
    None for an image without one. PGM, PNG, BMP, … as Pillow reads them (map_server
    reads through SDL_image / ImageMagick); 16-bit greys scaled from 65535."""
    from PIL import Image, UnidentifiedImageError

    from mssr_drake.inputs import InputError, regular_file

    try:
        regular_file(path, what="the map's image", max_bytes=MAX_IMAGE_BYTES)
    except InputError as e:
        raise MapError(str(e)) from None
    try:
        with warnings.catch_warnings():            # (ours is the bound: MAX_CELLS, below)
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(path)
        with img:
            if img.width * img.height > MAX_CELLS:
                raise MapError(f"{path}: {img.width} x {img.height} pixels is more than "
                                   f"{MAX_CELLS:.0e} cells")
            img.load()
            if img.mode.startswith("I"):          # 16-bit (or 32-bit) grey
                shade = np.clip(np.asarray(img, float) / 65535.0, 0.0, 1.0)
                return shade, None
            if img.mode == "F":
                raise MapError(f"{path}: a floating-point image is not a map")
            has_alpha = img.mode in ("LA", "RGBA", "PA", "La", "RGBa") \
                or "transparency" in img.info
            pixels = np.asarray(img.convert("RGBA" if has_alpha else "RGB"), float) / 255.0
    except FileNotFoundError:
        raise MapError(f"{path}: cannot read the map's image: no such file") from None
    except Image.DecompressionBombError:           # (Pillow's own bound, below ours)
        raise MapError(f"{path}: more pixels than Pillow opens (its bound against "
                       "decompression bombs)") from None
    except OSError as e:                               # (UnidentifiedImageError among them)
        kind = "not an image Pillow reads" if isinstance(e, UnidentifiedImageError) \
            else "cannot read"
        raise MapError(f"{path}: {kind}: {' '.join(str(e).split())[:120]}") from None
    if pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise MapError(f"{path}: an image of no pixels")
    return pixels[..., :3].mean(axis=-1), (pixels[..., 3] if has_alpha else None)


def classify(shade, alpha=None, *, mode="trinary", negate=False, occupied_thresh=0.65,
             free_thresh=0.196) -> np.ndarray:
    """map_server's reading of pixels (see the module docstring): OCCUPIED / FREE / UNKNOWN."""
    shade = np.asarray(shade, float)
    if mode == "raw":
        percent = np.round(shade * 255.0)
        known = percent <= 100
        return np.where(known, np.where(percent > 100 * occupied_thresh, OCCUPIED, FREE),
                        UNKNOWN).astype(np.int8)
    if mode == "trinary" and alpha is not None:       # alpha averaged in, as map_server does
        shade = (3.0 * shade + alpha) / 4.0
    occ = shade if negate else 1.0 - shade
    cells = np.full(shade.shape, UNKNOWN if mode == "trinary" else FREE, np.int8)
    cells[occ > occupied_thresh] = OCCUPIED
    cells[occ < free_thresh] = FREE
    if mode == "scale" and alpha is not None:
        cells[alpha < 1.0] = UNKNOWN
    return cells


