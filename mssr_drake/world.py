"""Worlds: SDF files of boxes, cylinders, spheres and planes, read through the SceneGraph.

``load_world(path)`` parses the SDF into a MultibodyPlant + SceneGraph and reads
every proximity (collision) geometry's shape and world pose from the
SceneGraph inspector and a QueryObject: the ray caster, the collision checks
and the maps all use these, and no second description of the world exists.

Conventions a world file follows (all optional):

- a collision geometry whose name contains ``reflector`` is retro-reflective:
  the laser scanner sets its reflector bits on returns from it (the EKF's
  laser landmarks);
- a visual geometry whose name starts with ``landmark`` is a coloured camera
  landmark; its ``<diffuse>`` colour is its signature;
- a visual cylinder named ``magnetic_disturbance_<deg>`` (no collision) is a
  zone near steel where the compass is deflected by up to <deg> degrees at the
  centre, falling linearly to nothing at the cylinder's radius.

Anything but Box, Cylinder, Sphere and a plane (HalfSpace) is refused with a
:class:`WorldError` naming the shape, the geometry and the link.
"""

import copy
import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.raycast import BOX, CYLINDER, HALFSPACE, SPHERE, Primitives
from mssr_drake.raycast_grid import cast_laser_beams, laser_rays
from mssr_drake.resources import ROBOT_SDF, WORLDS_DIR
from mssr_drake.scenario import POSITION_LIMIT

#: The largest world file read [bytes] (a building of 10⁴ boxes is about 5 MB of SDF).
MAX_WORLD_BYTES = 256 << 20


class WorldError(MssrError, ValueError):
    """A world file that cannot be used, with what and where."""


class quiet_drake:
    """Silences Drake's own log lines (SDFormat warnings, Meshcat's address) in a block:
    what goes wrong is told once, by our own one-line error."""

    def __enter__(self):
        import logging

        import pydrake.common  # noqa: F401  (routes Drake's log to the "drake" logger)

        self._logger = logging.getLogger("drake")
        self._old = self._logger.level
        self._logger.setLevel(logging.CRITICAL + 1)
        return self

    def __exit__(self, *exc):
        self._logger.setLevel(self._old)
        return False


class drake_warnings(quiet_drake):
    """Collects, instead of printing, what Drake warns of in a block (``.messages``): a
    world file that the parser had to guess about is refused, not silently changed (an
    SDF box of negative size would become a 1 m cube)."""

    def __enter__(self):
        import logging

        super().__enter__()
        self.messages = []
        outer = self

        class _Collect(logging.Handler):
            def emit(self, record):
                outer.messages.append(" ".join(record.getMessage().split()))

        self._handler = _Collect(logging.WARNING)
        self._propagate = self._logger.propagate
        self._logger.propagate = False
        self._logger.addHandler(self._handler)
        self._logger.setLevel(logging.WARNING)
        return self

    def __exit__(self, *exc):
        self._logger.removeHandler(self._handler)
        self._logger.propagate = self._propagate
        return super().__exit__(*exc)


def _article(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


@dc.dataclass
class World:
    """The static world as the scanner sees it."""

    path: Path
    primitives: Primitives
    names: list          # "model::geometry" of each primitive
    links: list          # "model::link" of each primitive
    reflective: np.ndarray  # (B,) bool
    landmarks: list = dc.field(default_factory=list)  # coloured camera landmarks (dicts)
    # Magnetic disturbance zones (dicts: p_W, radius, deflection_deg) for the compass.
    magnetic_zones: list = dc.field(default_factory=list)
    # How long its parse took [s] (the SDF through Drake's parser and SceneGraph).
    load_seconds: float = 0.0

    def reflector_positions(self) -> np.ndarray:
        """(K, 2) x-y centres of the reflective primitives (the laser landmarks' map)."""
        return self.primitives.p_WG[self.reflective, :2].copy()

    def __len__(self):
        return len(self.primitives)

    def xy_bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the bounded primitives' corners in x, y."""
        prims = self.primitives
        corners = prims.corners_W[prims.bounded].reshape(-1, 3)
        if corners.size == 0:
            return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
        return corners[:, :2].min(axis=0) - margin, corners[:, :2].max(axis=0) + margin

    def contains(self, points_W) -> np.ndarray:
        """Which of ``points_W`` (N, 3) lie inside some primitive; (N,) indices or −1."""
        return contained_in(self.primitives, points_W)


def contained_in(prims: Primitives, points_W) -> np.ndarray:
    """For each point, the index of a primitive that contains it, or −1."""
    points = np.atleast_2d(np.asarray(points_W, float))
    inside = np.full(points.shape[0], -1, dtype=np.int64)
    for b in range(len(prims)):
        p = (points - prims.p_WG[b]) @ prims.R_WG[b]
        h = prims.half[b]
        k = prims.kind[b]
        if k == BOX:
            m = np.all(np.abs(p) <= h, axis=1)
        elif k == CYLINDER:
            m = (p[:, 0] ** 2 + p[:, 1] ** 2 <= h[0] ** 2) & (np.abs(p[:, 2]) <= h[2])
        elif k == SPHERE:
            m = np.einsum("ni,ni->n", p, p) <= h[0] ** 2
        else:
            m = p[:, 2] <= 0
        inside = np.where((inside < 0) & m, b, inside)
    return inside


def _shape_to_primitive(shape):
    """(kind, half extents) of a Drake shape, or None if not supported."""
    from pydrake.geometry import Box, Cylinder, HalfSpace, Sphere

    if isinstance(shape, Box):
        return BOX, [shape.width() / 2, shape.depth() / 2, shape.height() / 2]
    if isinstance(shape, Cylinder):
        return CYLINDER, [shape.radius(), shape.radius(), shape.length() / 2]
    if isinstance(shape, Sphere):
        return SPHERE, [shape.radius()] * 3
    if isinstance(shape, HalfSpace):
        return HALFSPACE, [0.0, 0.0, 0.0]
    return None


def primitive_shape(kind: int, half):
    """The Drake shape of a bounded primitive (BOX, CYLINDER or SPHERE) of half extents
    ``half``: :func:`_shape_to_primitive`'s inverse."""
    from pydrake.geometry import Box, Cylinder, Sphere

    if kind == BOX:
        return Box(*(2 * np.asarray(half, float)))
    if kind == CYLINDER:
        return Cylinder(half[0], 2 * half[2])
    if kind == SPHERE:
        return Sphere(half[0])
    raise ValueError(f"no bounded shape of kind {kind}")


#: The largest half extent of a world's box, cylinder or sphere [m] (a shape 100 km across is
#: no building's; a radius of 1e300 m would overflow the ray caster).
MAX_HALF_EXTENT = 5e4


#: The worlds parsed in this process, by file identity (path, size, modification time): a
#: run reads its world once, however many of its parts ask for it (the map's bounds, the
#: station, the navigation, the checks). A changed file is parsed again.
_WORLDS: dict = {}
_WORLDS_KEPT = 8


def load_world(path: str | Path) -> World:
    """Loads an SDF world (once per file version in a process; ``World.load_seconds`` says
    how long its parse took); raises :class:`WorldError` for anything unusable. The World
    is shared: treat it as read-only."""
    import time

    path = Path(path)
    if not path.is_file():
        raise WorldError(f"world file not found: {path}")
    key = _file_key(path)
    world = _WORLDS.get(key)
    if world is None:
        start = time.perf_counter()
        world = _parse_world(path)
        world.load_seconds = time.perf_counter() - start
        _keep(_WORLDS, key, world)
    return world


def _keep(cache: dict, key, value) -> None:
    """Adds to one of the parse caches, the oldest entry out beyond ``_WORLDS_KEPT``."""
    if len(cache) >= _WORLDS_KEPT:
        cache.pop(next(iter(cache)))
    cache[key] = value


def _file_key(path) -> tuple:
    path = Path(path)
    stat = path.stat()
    return (str(path.resolve()), stat.st_size, stat.st_mtime_ns)


_COLLISION_MODELS: dict = {}


#: From this many collision geometries on, the collision checks build a model of the robot
#: and only the world geometry near the poses they check (:func:`local_collision_model`):
#: SceneGraph's collision filter, and each context's copy of it, grow with the square of the
#: geometries.
LOCAL_MODEL_MIN = 256


def obstacle_cells(world: "World", xs, ys, height: float) -> np.ndarray:
    """The cells (len(ys), len(xs)) of the grid of centres ``xs``, ``ys`` [m] that lie in the
    plan view of a primitive whose height interval meets [2 cm, ``height``] (the buildings'
    primitives are upright)."""
    from mssr_drake.raycast import HALFSPACE, Primitives

    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    prims = world.primitives
    z_lo = prims.corners_W[:, :, 2].min(axis=1)
    z_hi = prims.corners_W[:, :, 2].max(axis=1)
    keep = (prims.kind != HALFSPACE) & (z_hi >= 0.02) & (z_lo <= height)
    occupied = np.zeros((len(ys), len(xs)), bool)
    for b in np.nonzero(keep)[0]:
        one = Primitives(prims.kind[b:b + 1], prims.R_WG[b:b + 1], prims.p_WG[b:b + 1],
                         prims.half[b:b + 1])
        # only the cells under the primitive's bounding box (a building's thousands of
        # boxes each cover a few of its million cells)
        lo, hi = prims.corners_W[b, :, :2].min(axis=0), prims.corners_W[b, :, :2].max(axis=0)
        j0, j1 = np.searchsorted(xs, lo[0]), np.searchsorted(xs, hi[0], side="right")
        i0, i1 = np.searchsorted(ys, lo[1]), np.searchsorted(ys, hi[1], side="right")
        if i0 >= i1 or j0 >= j1:
            continue
        X, Y = np.meshgrid(xs[j0:j1], ys[i0:i1])
        z = prims.p_WG[b, 2]            # test the plan view at the primitive's own centre height
        points = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)])
        occupied[i0:i1, j0:j1] |= (contained_in(one, points) >= 0).reshape(X.shape)
    return occupied


def near_poses(world: "World", poses, reach: float) -> np.ndarray:
    """The world primitives (a bool mask) whose bounding boxes come within ``reach`` [m] of
    any of the poses' (N, ≥ 2) positions in the plan view; half-spaces never (the ground)."""
    prims = world.primitives
    lo = prims.corners_W[:, :, :2].min(axis=1)
    hi = prims.corners_W[:, :, :2].max(axis=1)
    near = np.zeros(len(lo), bool)
    poses = np.asarray(poses, float)
    xy = poses.reshape(-1, poses.shape[-1])[:, :2]
    for chunk in np.array_split(xy, max(1, len(xy) // 256)):
        gap = np.maximum(lo[None] - chunk[:, None], 0) + np.maximum(chunk[:, None] - hi[None], 0)
        near |= (np.hypot(gap[..., 0], gap[..., 1]) <= reach).any(axis=0)
    return near & (prims.kind != HALFSPACE)


def local_collision_model(world: "World", keep: np.ndarray, robot_path=ROBOT_SDF):
    """The robot's SDF and the world primitives ``keep`` selects (as anchored geometry of
    the world body, under their names) in one MultibodyPlant + SceneGraph diagram, as
    :func:`collision_model` gives the whole world's."""
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
    from pydrake.systems.framework import DiagramBuilder

    prims = world.primitives
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    with quiet_drake():
        (robot,) = Parser(plant).AddModels(str(robot_path))
    for i in np.nonzero(keep)[0]:
        shape = primitive_shape(int(prims.kind[i]), prims.half[i])
        X_WG = RigidTransform(RotationMatrix(prims.R_WG[i]), prims.p_WG[i])
        plant.RegisterCollisionGeometry(plant.world_body(), X_WG, shape, world.names[i],
                                        CoulombFriction())
    plant.Finalize()
    return builder.Build(), plant, scene_graph, robot


def is_large(world: "World") -> bool:
    """Whether the collision checks of ``world`` build local models (:data:`LOCAL_MODEL_MIN`)."""
    return len(world.primitives.kind) >= LOCAL_MODEL_MIN


def collision_model(world_path, robot_path=ROBOT_SDF):
    """The world and the robot in one MultibodyPlant + SceneGraph diagram, for SceneGraph's
    distance and penetration queries: (diagram, plant, scene_graph, the robot's model
    instance). Built once per pair of file versions in a process (a 3000-box world takes
    seconds to parse); each user makes its own context."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    key = (_file_key(world_path), _file_key(robot_path))
    if key not in _COLLISION_MODELS and Path(robot_path) == Path(ROBOT_SDF):
        load_world(world_path)             # the world's own parse makes it (one parse)
    model = _COLLISION_MODELS.get(key)
    if model is None:
        with quiet_drake():
            builder = DiagramBuilder()
            plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
            parser = Parser(plant)
            parser.AddModels(str(world_path))
            (robot,) = parser.AddModels(str(robot_path))
            plant.Finalize()
            diagram = builder.Build()
        model = (diagram, plant, scene_graph, robot)
        _keep(_COLLISION_MODELS, key, model)
    return model


def _parse_world(path: Path) -> World:
    """The world's SDF, parsed once: the robot's SDF is parsed beside it into the same plant,
    and that plant is kept as the pair's :func:`collision_model` (a large world's parse is
    most of a run's set-up: it is not repeated for the collision checks)."""
    from pydrake.geometry import Rgba, Role
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from mssr_drake.inputs import InputError, read_text

    try:                    # a regular file of UTF-8 text (the names in it are read as such)
        read_text(path, what="world", max_bytes=MAX_WORLD_BYTES)
    except InputError as e:
        raise WorldError(str(e)) from None
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    failure = "cannot parse"
    try:
        with drake_warnings() as warned:
            parser.AddModels(str(path))
            failure = "the robot cannot be placed in it"    # e.g. a model of its name
            with quiet_drake():                              # (the robot's file is ours)
                (robot,) = parser.AddModels(str(ROBOT_SDF))
            failure = "cannot parse"
            plant.Finalize()
    except Exception as e:  # Drake's parser raises RuntimeError with the file and line
        first = " ".join(str(e).split()).replace("//", "/")
        raise WorldError(f"{path}: {failure}: {first}") from None
    if warned.messages:
        raise WorldError(f"{path}: the SDF parser warns: {warned.messages[0][:200]} (fix the "
                         "file: nothing in a world is guessed)")
    diagram = builder.Build()
    # The poses from the plant's own context and the model: a diagram context would copy
    # SceneGraph's collision filter, which grows with the square of the geometries (780 MB
    # for a 2500-box building).
    inspector = scene_graph.model_inspector()
    plant_context = plant.CreateDefaultContext()

    def pose_in_world(gid):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        return plant.EvalBodyPoseInWorld(plant_context, body) @ inspector.GetPoseInFrame(gid)

    def in_world(gid) -> bool:
        return plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).model_instance() != robot

    kinds, rotations, positions, halves, names, links, reflective = [], [], [], [], [], [], []
    for gid in filter(in_world, inspector.GetAllGeometryIds(Role.kProximity)):
        name = inspector.GetName(gid)
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        link = f"{plant.GetModelInstanceName(body.model_instance())}::{body.name()}"
        shape = inspector.GetShape(gid)
        converted = _shape_to_primitive(shape)
        if converted is None:
            raise WorldError(
                f"{path}: geometry '{name}' of link '{link}' is {_article(type(shape).__name__)}, "
                "which the scanner cannot cast against (use box, cylinder, sphere or plane)")
        X_WG = pose_in_world(gid)
        kind, half = converted
        if kind != HALFSPACE and min(half) <= 0:
            raise WorldError(f"{path}: geometry '{name}' of link '{link}' has a zero size")
        if kind != HALFSPACE and not max(half) <= MAX_HALF_EXTENT:
            raise WorldError(f"{path}: geometry '{name}' of link '{link}' is {2 * max(half):g} m "
                             f"across; at most {2 * MAX_HALF_EXTENT:g} m")
        if not np.all(np.abs(X_WG.translation()) <= POSITION_LIMIT):
            raise WorldError(f"{path}: geometry '{name}' of link '{link}' lies at "
                             f"{X_WG.translation().tolist()}; at most {POSITION_LIMIT:g} m from "
                             "the origin")
        kinds.append(kind)
        rotations.append(X_WG.rotation().matrix())
        positions.append(X_WG.translation())
        halves.append(half)
        names.append(name)
        links.append(link)
        reflective.append("reflector" in name.split("::")[-1].lower())
    if not kinds:
        raise WorldError(f"{path}: the world has no collision geometry (an empty world)")

    landmarks, zones = [], []
    from pydrake.geometry import Cylinder

    for gid in filter(in_world, inspector.GetAllGeometryIds(Role.kIllustration)):
        name = inspector.GetName(gid)
        short = name.split("::")[-1].lower()
        if short.startswith("magnetic_disturbance"):
            shape = inspector.GetShape(gid)
            if not isinstance(shape, Cylinder):
                raise WorldError(f"{path}: magnetic zone '{name}' must be a cylinder")
            try:
                deflection = float(short.rsplit("_", 1)[1])
            except (IndexError, ValueError):
                raise WorldError(f"{path}: magnetic zone '{name}' must be named "
                                 "magnetic_disturbance_<degrees>") from None
            zones.append({"name": name, "p_W": pose_in_world(gid).translation().copy(),
                          "radius": shape.radius(), "deflection_deg": deflection})
            continue
        if not short.startswith("landmark"):
            continue
        rgba = inspector.GetIllustrationProperties(gid).GetPropertyOrDefault(
            "phong", "diffuse", Rgba(0.5, 0.5, 0.5, 1.0))
        X_WG = pose_in_world(gid)
        landmarks.append({"name": name, "p_W": X_WG.translation().copy(),
                          "rgba": [rgba.r(), rgba.g(), rgba.b(), rgba.a()]})

    prims = Primitives(kinds, rotations, positions, halves)
    if len(kinds) < LOCAL_MODEL_MIN:     # (a large world's checks build local models: is_large)
        _keep(_COLLISION_MODELS, (_file_key(path), _file_key(ROBOT_SDF)),
              (diagram, plant, scene_graph, robot))
    return World(path=path, primitives=prims, names=names, links=links,
                 reflective=np.array(reflective, dtype=bool), landmarks=landmarks,
                 magnetic_zones=zones)


def robot_collisions(world_path: str | Path, pose, robot_path: str | Path = ROBOT_SDF) -> list:
    """The world geometries the robot's collision geometry would overlap at ``pose``.

    The robot's SDF and the world are parsed into one MultibodyPlant; the
    robot's base is put at (x, y, θ), 2 mm above the floor so that the wheels
    do not touch it, and SceneGraph's penetration query finds the overlaps.
    Returns [(world geometry name, robot geometry name, depth [m])].
    """
    from pydrake.math import RigidTransform, RotationMatrix

    world = load_world(resolve_world_path(world_path))
    if is_large(world):
        diagram, plant, scene_graph, robot = local_collision_model(
            world, near_poses(world, [pose], 1.0), robot_path)
    else:
        diagram, plant, scene_graph, robot = collision_model(world_path, robot_path)
    context = diagram.CreateDefaultContext()
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(context),
                          plant.GetBodyByName("base_link", robot),
                          RigidTransform(RotationMatrix.MakeZRotation(float(pose[2])),
                                         [float(pose[0]), float(pose[1]), 0.002]))
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    robot_ids = set()
    for body_index in plant.GetBodyIndices(robot):
        robot_ids.update(plant.GetCollisionGeometriesForBody(plant.get_body(body_index)))
    found = []
    for pair in query.ComputePointPairPenetration():
        a_robot, b_robot = pair.id_A in robot_ids, pair.id_B in robot_ids
        if a_robot == b_robot:
            continue
        world_id, robot_id = (pair.id_B, pair.id_A) if a_robot else (pair.id_A, pair.id_B)
        found.append((inspector.GetName(world_id), inspector.GetName(robot_id), float(pair.depth)))
    return sorted(found, key=lambda f: -f[2])


def resolve_world_path(name_or_path: str | Path) -> Path:
    """A path as given, or the name of a world shipped in models/worlds/."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    for candidate in (WORLDS_DIR / path, WORLDS_DIR / f"{path}.sdf"):
        if candidate.is_file():
            return candidate
    raise WorldError(f"world file not found: {name_or_path} (shipped worlds: "
                     f"{', '.join(sorted(p.stem for p in WORLDS_DIR.glob('*.sdf')))})")


@dc.dataclass
class RobotGeometry:
    """What the scanner and the other sensors need of the robot's SDF.

    Poses as (rotation matrix, translation) in the base frame B (on the
    floor, between the drive wheels, x forward, z up).
    """

    R_BP: np.ndarray      # laser tilt pivot
    p_BP: np.ndarray
    R_PL: np.ndarray      # laser optical centre in the pivot frame (at zero pitch)
    p_PL: np.ndarray
    height: float         # the robot's overall height [m]
    footprint_radius: float  # the radius of a circle around the body in x-y [m]
    camera_offset: np.ndarray = dc.field(default_factory=lambda: np.array([0.12, 0.0, 1.05]))
    # The ultrasonic rangers: name -> (p_BS (3,), yaw [rad]) of each frame named sonar_*.
    sonars: dict = dc.field(default_factory=dict)
    # The body's plan-view extent in the base frame [m]: front (max x), rear (min x), half width.
    front: float = 0.25
    rear: float = -0.25
    half_width: float = 0.22

    def laser_offset_xy(self) -> np.ndarray:
        """The optical centre's (x, y) in the base frame at zero pitch (the EKF's LRF offset)."""
        return (self.p_BP + self.R_BP @ self.p_PL)[:2]

    def laser_rays_in_base(self, pitch, angles):
        """Beams at LMS ``angles`` and mount ``pitch`` (broadcast together) in B.

        Returns (origins, unit directions) as tuples of x, y, z arrays of the
        broadcast shape: beam a leaves the optical centre along
        sin(a)·x_L − cos(a)·y_L. The same transform as
        :meth:`laser_pose_in_base`, written as cos(pitch)·K₁ + sin(pitch)·K₂ + K₃
        with constant matrices, so that no 3×3 matrix is built per beam: the world's
        rays (:meth:`laser_rays_W`) of a base at the origin, headed along x.
        """
        return self.laser_rays_W(np.zeros(3), pitch, angles)

    def laser_rays_W(self, base_poses, pitch, angles):
        """World rays of beams at LMS ``angles`` and mount ``pitch`` on a base at
        ``base_poses`` (..., 3) = (x, y, θ), all three broadcast together, as component
        tuples ((ox, oy, oz), (dx, dy, dz)): beam a leaves the optical centre along
        sin(a)·x_L − cos(a)·y_L (x_L ahead, y_L left)."""
        origins, directions = self.laser_rays_W_stacked(base_poses, pitch, angles)
        return tuple(np.moveaxis(origins, -1, 0)), tuple(np.moveaxis(directions, -1, 0))

    def laser_rays_W_stacked(self, base_poses, pitch, angles):
        """:meth:`laser_rays_W` as two arrays (..., 3), origins and unit directions, made
        in one compiled pass over the beams (on every core from PARALLEL_MIN_RAYS beams on):
        cos(pitch)·K₁ + sin(pitch)·K₂ + K₃ (:meth:`laser_rays_in_base`) turned onto the
        base's heading — making a sweep's 14 661 rays in numpy took 0.74 ms, more
        than half what casting them did."""
        shape, args = self._laser_beams(base_poses, pitch, angles)
        laser_rays(*args)
        return args[-2].reshape(shape + (3,)), args[-1].reshape(shape + (3,))

    def cast_laser(self, prims: Primitives, base_poses, pitch, angles, max_range):
        """The beams of :meth:`laser_rays_W_stacked` cast into the world's ``prims``:
        (ranges, hit index) of the broadcast shape, as :func:`~mssr_drake.raycast.cast_rays`
        gives them (inf and −1 for none within ``max_range``), and the rays (origins,
        directions) (..., 3). Made and walked in one compiled pass (on every core from
        PARALLEL_MIN_RAYS beams on), each chunk of rays walked while it is fresh."""
        shape, args = self._laser_beams(base_poses, pitch, angles)
        n = len(args[-1])
        ranges, hit = np.full(n, np.inf), np.full(n, -1, np.int64)
        if len(prims):
            cast_laser_beams(args, ranges, hit, float(max_range), prims.grid().walk_args(prims))
        else:
            laser_rays(*args)
        return (ranges.reshape(shape), hit.reshape(shape), args[-2].reshape(shape + (3,)),
                args[-1].reshape(shape + (3,)))

    def _laser_beams(self, base_poses, pitch, angles):
        """The broadcast shape of the beams and the arguments of the compiled ray makers
        (:func:`_laser_rays_span`), their outputs (n, 3) last."""
        poses = np.asarray(base_poses, float)
        pitch, angles = np.asarray(pitch, float), np.asarray(angles, float)
        shape = np.broadcast_shapes(poses.shape[:-1], pitch.shape, angles.shape)
        rows, columns = math.prod(shape[:-1]), (shape[-1] if shape else 1)
        if angles.ndim and angles.shape[-1] == columns and math.prod(angles.shape) == columns:
            row = angles.reshape(-1)                 # (the beams' angles along the last axis)
        elif angles.size == 1:
            row = np.full(columns, angles.reshape(-1)[0])
        else:
            # (the angles vary along another axis: each beam's angle its own, terms for
            # every beam — rare, and n sines and cosines where the angles' would do)
            rows, columns = 1, math.prod(shape)
            row = np.broadcast_to(angles, shape).reshape(-1)
        k, D = self._laser_ray_terms(row)

        def beams(a):
            # (rows, columns) read in place where it can be (a broadcast repeats nothing: a
            # sweep's one pose is not laid out 56 541 times), read-only either way (one
            # compiled signature)
            v = np.broadcast_to(a, shape).reshape(rows, columns)
            v.flags.writeable = False
            return v

        n = rows * columns
        origins, directions = np.empty((n, 3)), np.empty((n, 3))
        args = (beams(pitch), beams(poses[..., 0]), beams(poses[..., 1]), beams(poses[..., 2]),
                np.ascontiguousarray(D.reshape(3, 3, -1), float), np.array(k, float),
                np.array(self.p_BP, float), origins, directions)
        return shape, args

    def _laser_ray_terms(self, angles):
        """The constant parts of :meth:`laser_rays_in_base`: K_m = R_BP M R_PL and
        k_m = R_BP M p_PL for Ry(−pitch) = c·C + s·S + E, and the angles' terms D (3, 3, …),
        kept for the last angles asked for (a scanner asks for the same ones every frame)."""
        key = (angles.shape, angles.tobytes())
        cached = self.__dict__.get("_ray_terms")
        if cached is not None and cached[0] == key:
            return cached[1]
        C = np.diag([1.0, 0.0, 1.0])
        S = np.array([[0, 0, -1.0], [0, 0, 0], [1.0, 0, 0]])
        E = np.diag([0.0, 1.0, 0.0])
        K = [self.R_BP @ M @ self.R_PL for M in (C, S, E)]
        k = [self.R_BP @ M @ self.p_PL for M in (C, S, E)]
        sa, ca = np.sin(angles), np.cos(angles)
        D = np.array([[sa * Km[i, 0] - ca * Km[i, 1] for i in range(3)] for Km in K])
        self.__dict__["_ray_terms"] = (key, (k, D))
        return k, D

    def laser_pose_in_base(self, pitch):
        """(R_BL (N,3,3), p_BL (N,3)) of the optical frame for pitch angles (N,), nose up > 0."""
        pitch = np.atleast_1d(np.asarray(pitch, float))
        c, s = np.cos(pitch), np.sin(pitch)
        # Nose up by `pitch` is a rotation about the pivot's y axis by −pitch.
        R_tilt = np.zeros((pitch.size, 3, 3))
        R_tilt[:, 0, 0] = c
        R_tilt[:, 0, 2] = -s
        R_tilt[:, 1, 1] = 1.0
        R_tilt[:, 2, 0] = s
        R_tilt[:, 2, 2] = c
        R_BPt = self.R_BP[None] @ R_tilt
        R_BL = R_BPt @ self.R_PL[None]
        p_BL = self.p_BP[None] + np.einsum("nij,j->ni", R_BPt, self.p_PL)
        return R_BL, p_BL


#: The robots parsed in this process, by file identity (as :data:`_WORLDS`): a diagram asks
#: for the robot's geometry four times (the scanner, the sonar, the camera, the navigation),
#: a study's every sample again, and each parse is two of pydrake's (~0.15 s).
_ROBOTS: dict = {}


def load_robot_geometry(path: str | Path = ROBOT_SDF) -> RobotGeometry:
    """Reads the laser mount and the body's size from the robot's SDF (parsed once per file
    version in a process; each call returns a copy of its own)."""
    path = Path(path)
    key = _file_key(path) if path.is_file() else None
    geometry = _ROBOTS.get(key) if key is not None else None
    if geometry is None:
        geometry = _parse_robot(path)
        if key is not None:
            _keep(_ROBOTS, key, geometry)
    return copy.deepcopy(geometry)


def _parse_robot(path: Path) -> RobotGeometry:
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    try:
        (model,) = Parser(plant).AddModels(str(path))
        plant.Finalize()
    except Exception as e:
        raise WorldError(f"{path}: cannot parse the robot: {' '.join(str(e).split())}") from None
    context = plant.CreateDefaultContext()
    try:
        base = plant.GetFrameByName("base_link", model)
        pivot = plant.GetFrameByName("laser_pivot", model)
        optical = plant.GetFrameByName("laser_optical", model)
    except Exception as e:
        raise WorldError(f"{path}: the robot needs frames base_link, laser_pivot and "
                         f"laser_optical: {' '.join(str(e).split())}") from None
    if plant.HasJointNamed("laser_tilt", model):
        axis = np.asarray(plant.GetJointByName("laser_tilt", model).revolute_axis())
        if abs(abs(axis[1]) - 1.0) > 1e-9:
            raise WorldError(f"{path}: the laser_tilt joint must turn about the mount's y axis, "
                             f"not {axis.tolist()}")
    X_BP = plant.CalcRelativeTransform(context, base, pivot)
    X_PL = plant.CalcRelativeTransform(context, pivot, optical)
    camera_offset = np.array([0.12, 0.0, 1.05])
    if plant.HasFrameNamed("camera", model):
        camera_offset = plant.CalcRelativeTransform(
            context, base, plant.GetFrameByName("camera", model)).translation().copy()
    sonars = {}
    for index in plant.GetFrameIndices(model):
        frame = plant.get_frame(index)
        if frame.name().startswith("sonar_"):
            X = plant.CalcRelativeTransform(context, base, frame)
            R = X.rotation().matrix()
            sonars[frame.name()] = (X.translation().copy(), float(math.atan2(R[1, 0], R[0, 0])))
    height, footprint, (front, rear, half_width) = _robot_extent(path)
    return RobotGeometry(front=front, rear=rear, half_width=half_width,
                         R_BP=X_BP.rotation().matrix(), p_BP=X_BP.translation().copy(),
                         R_PL=X_PL.rotation().matrix(), p_PL=X_PL.translation().copy(),
                         height=height, footprint_radius=footprint, camera_offset=camera_offset,
                         sonars=sonars)


def _robot_extent(path: Path) -> tuple[float, float, tuple[float, float, float]]:
    """The robot's height, footprint radius and (front, rear, half width), from its
    collision geometry."""
    from pydrake.geometry import Role
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    (model,) = Parser(plant).AddModels(str(path))
    base = plant.GetFrameByName("base_link", model)
    plant.WeldFrames(plant.world_frame(), base)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    corners = []
    for gid in inspector.GetAllGeometryIds(Role.kProximity):
        converted = _shape_to_primitive(inspector.GetShape(gid))
        if converted is None or converted[0] == HALFSPACE:
            continue
        X = query.GetPoseInWorld(gid)
        prims = Primitives([converted[0]], [X.rotation().matrix()], [X.translation()],
                           [converted[1]])
        corners.append(prims.corners_W[0])
    if not corners:
        raise WorldError(f"{path}: the robot has no collision geometry")
    corners = np.concatenate(corners)
    return (float(corners[:, 2].max()), float(np.max(np.hypot(corners[:, 0], corners[:, 1]))),
            (float(corners[:, 0].max()), float(corners[:, 0].min()),
             float(np.abs(corners[:, 1]).max())))


class ClearanceChecker:
    """The robot's collision geometry (its SDF) against the world's, at given poses.

    ``clearance(pose)`` is SceneGraph's signed distance between the robot and the
    nearest world geometry other than the ground (negative: they overlap by that
    much), capped at ``max_distance``, with that geometry's name. The robot's base
    stands 2 mm above the floor, so the wheels do not touch it.
    """

    #: [m] how far beyond ``max_distance`` a local model reaches round the poses it was
    #: built for (the robot's reach from its base origin, and a margin)
    LOCAL_REACH = 1.0
    #: [m] the stretch of a trajectory one local model covers (:meth:`along`)
    LOCAL_STRETCH = 4.0

    def __init__(self, world_path: str | Path, robot_path: str | Path = ROBOT_SDF, *,
                 max_distance: float = 2.0, ground_height: float = 0.01):
        self.max_distance, self.ground_height = max_distance, ground_height
        self.robot_path = robot_path
        self.world = load_world(resolve_world_path(world_path))
        self.local = is_large(self.world)
        self.region = None                 # the poses (N, 2) the local model was built for
        if not self.local:                 # (a large world's is built round the poses asked)
            self._use(collision_model(world_path, robot_path), None)

    def _cover(self, poses, *, force: bool = False) -> None:
        """A large world: a local model with the geometry within reach of ``poses``, unless
        the one built last covers them (``force``: build it anyway)."""
        if not self.local:
            return
        xy = np.asarray(poses, float).reshape(-1, 3)[:, :2]
        reach = self.max_distance + self.LOCAL_REACH
        if self.region is not None and not force:
            d = np.hypot(*(xy[:, None, :] - self.region[None]).transpose(2, 0, 1)).min(axis=1)
            if np.all(d <= self.LOCAL_REACH / 2):
                return
        keep = near_poses(self.world, xy, reach)
        self._use(local_collision_model(self.world, keep, self.robot_path), xy)

    def _use(self, model, region) -> None:
        ground_height = self.ground_height
        self.region = region
        self.diagram, self.plant, self.scene_graph, robot = model
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = self.scene_graph.GetMyContextFromRoot(self.context)
        self.base = self.plant.GetBodyByName("base_link", robot)
        self.robot_ids = set()
        for body_index in self.plant.GetBodyIndices(robot):
            self.robot_ids.update(self.plant.GetCollisionGeometriesForBody(
                self.plant.get_body(body_index)))
        query = self.scene_graph.get_query_output_port().Eval(self.sg_context)
        inspector = query.inspector()
        self.ground = set()
        for gid in inspector.GetAllGeometryIds():
            if gid in self.robot_ids:
                continue
            converted = _shape_to_primitive(inspector.GetShape(gid))
            if converted is None:
                continue
            if converted[0] == HALFSPACE:
                self.ground.add(gid)
                continue
            X = query.GetPoseInWorld(gid)
            prims = Primitives([converted[0]], [X.rotation().matrix()], [X.translation()],
                               [converted[1]])
            if prims.corners_W[0][:, 2].max() <= ground_height:
                self.ground.add(gid)

    def clearance(self, pose) -> tuple[float, str]:
        self._cover([pose])
        return self._clearance(pose)

    def _clearance(self, pose) -> tuple[float, str]:
        from pydrake.math import RigidTransform, RotationMatrix

        self.plant.SetFreeBodyPose(
            self.plant_context, self.base,
            RigidTransform(RotationMatrix.MakeZRotation(float(pose[2])),
                           [float(pose[0]), float(pose[1]), 0.002]))
        query = self.scene_graph.get_query_output_port().Eval(self.sg_context)
        best, name = self.max_distance, ""
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(self.max_distance):
            a, b = pair.id_A in self.robot_ids, pair.id_B in self.robot_ids
            if a == b:
                continue
            other = pair.id_B if a else pair.id_A
            if other in self.ground:
                continue
            if pair.distance < best:
                best, name = float(pair.distance), query.inspector().GetName(other)
        return best, name

    def along(self, poses) -> tuple[np.ndarray, list]:
        """The clearance and the nearest geometry's name at each pose (N, 3)."""
        poses = np.asarray(poses, float).reshape(-1, 3)
        out = self._along_stretches(poses) if self.local else [self._clearance(p) for p in poses]
        return np.array([o[0] for o in out]), [o[1] for o in out]

    def _along_stretches(self, poses) -> list:
        """A large world: a local model per stretch of ``LOCAL_STRETCH`` metres of poses."""
        out, start = [], 0
        while start < len(poses):
            d = np.hypot(*(poses[start:, :2] - poses[start, :2]).T)
            end = start + int(np.argmax(d > self.LOCAL_STRETCH)) if np.any(
                d > self.LOCAL_STRETCH) else len(poses)
            stretch = poses[start:end]
            self._cover(stretch[::max(1, len(stretch) // 200)], force=True)
            out += [self._clearance(p) for p in stretch]
            start = end
        return out
