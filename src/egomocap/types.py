"""Typed containers for the data that flows between stages, each with an npz round trip.

Conventions, fixed once for the whole package:

* **Pixels** are ``(x, y)`` with the origin at the *top-left corner* of the top-left pixel, so
  that pixel's centre is ``(0.5, 0.5)``. This is COLMAP's convention and MediaPipe's (normalised
  coordinates times the image size). OpenPose and OpenCV put the origin at the first pixel's
  centre: convert with :func:`egomocap.io.openpose.to_internal_pixels` at the edge.
* **Cameras** follow OpenCV/COLMAP: x right, y down, z forward. ``K`` maps camera coordinates to
  pixels in the convention above.
* **Transforms** are named by their frames: ``world_from_cam`` (4x4) maps camera coordinates to
  world coordinates.
* **Time** is the first axis. ``frame_indices`` are indices into the *original* video, so a kept
  frame can always be found again in the source.
* **Confidence** 0 means "not observed"; a joint outside the image is not observed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .atomic import write_npz
from .errors import InputError


class NpzContainer:
    """Mixin: save every dataclass field to an npz and load it back, naming the file on errors."""

    kind: ClassVar[str] = "container"

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {"__kind__": np.array(self.kind)}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, dict):
                for k, v in value.items():
                    arrays[f"{f.name}.{k}"] = np.asarray(v)
            else:
                arrays[f.name] = np.asarray(value)
        write_npz(path, **arrays)

    @classmethod
    def load(cls, path: str | Path):
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: file not found")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as e:  # zipfile / pickle / value errors all mean "not an npz"
            raise InputError(f"{path}: not a readable npz file ({e})") from e
        kind = str(data.pop("__kind__", ""))
        if kind != cls.kind:
            raise InputError(f"{path}: holds a '{kind or 'unknown'}' container, expected '{cls.kind}'")
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if f.name in data:
                v = data[f.name]
                kwargs[f.name] = v.item() if v.ndim == 0 else v  # scalars come back as 0-d arrays
            else:
                sub = {k.split(".", 1)[1]: v for k, v in data.items() if k.startswith(f.name + ".")}
                if sub:
                    kwargs[f.name] = sub
                elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    raise InputError(f"{path}: missing array '{f.name}' for {cls.kind}")
        try:
            return cls(**kwargs)
        except (ValueError, TypeError) as e:
            raise InputError(f"{path}: {e}") from e


@dataclass
class Frames(NpzContainer):
    """The kept frames of a video; the images themselves are files listed in ``paths``.

    frame_indices: [T] int, index of each kept frame in the original video.
    times: [T] float, seconds from the start of the video.
    image_size: (2,) int, (width, height) of the kept (possibly downscaled) frames.
    fps: frame rate of the kept sequence (after subsampling).
    source_fps: frame rate of the original video (NaN for image folders).
    scale: kept size / original size (1.0 when not downscaled).
    """

    kind: ClassVar[str] = "frames"
    frame_indices: np.ndarray
    times: np.ndarray
    paths: np.ndarray
    image_size: np.ndarray
    fps: float
    source_fps: float
    scale: float
    source: str

    def __post_init__(self) -> None:
        self.frame_indices = np.asarray(self.frame_indices, dtype=np.int64)
        self.times = np.asarray(self.times, dtype=np.float64)
        self.paths = np.asarray(self.paths, dtype=str)
        self.image_size = np.asarray(self.image_size, dtype=np.int64)
        if not (len(self.frame_indices) == len(self.times) == len(self.paths)):
            raise ValueError("frame_indices, times and paths must have the same length")

    def __len__(self) -> int:
        return len(self.frame_indices)


@dataclass
class Keypoints2D(NpzContainer):
    """2D keypoints of one tracked person.

    xyc: [T, J, 3] float, pixel x, y (internal convention) and confidence in [0, 1].
    joint_set: name of the joint set, e.g. ``"mediapipe33"``, ``"body25"``.
    frame_indices: [T] int, original video frame of each row.
    image_size: (2,) int, (width, height).
    partial: [T] bool, frame labelled "partially visible" (see ``keypoints.truncation``).
    face: [T, F, 3] optional face landmarks (MediaPipe's 468).
    pose3d: [T, 33, 4] optional: BlazePose's metric 3D body points and their visibility (x right,
    y down, z away from the camera, metres, the origin between the hips; all zero where none), the
    same detection as ``xyc``'s body points.
    """

    kind: ClassVar[str] = "keypoints2d"
    xyc: np.ndarray
    joint_set: str
    frame_indices: np.ndarray
    image_size: np.ndarray
    partial: np.ndarray | None = None
    face: np.ndarray | None = None
    pose3d: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xyc = np.asarray(self.xyc, dtype=np.float32)
        if self.pose3d is not None:
            self.pose3d = np.asarray(self.pose3d, dtype=np.float32)
            if self.pose3d.shape != (len(self.xyc), 33, 4):
                raise ValueError(f"pose3d must be [{len(self.xyc)}, 33, 4], got {list(self.pose3d.shape)}")
        if self.face is not None:
            self.face = np.asarray(self.face, dtype=np.float32)
            if self.face.ndim != 3 or len(self.face) != len(self.xyc):
                raise ValueError(f"face must be [T, F, 3] with T = {len(self.xyc)}, got {list(self.face.shape)}")
        self.joint_set = str(self.joint_set)
        self.frame_indices = np.asarray(self.frame_indices, dtype=np.int64)
        self.image_size = np.asarray(self.image_size, dtype=np.int64)
        if self.xyc.ndim != 3 or self.xyc.shape[2] != 3:
            raise ValueError(f"xyc must be [T, J, 3], got {list(self.xyc.shape)}")
        if len(self.frame_indices) != len(self.xyc):
            raise ValueError("xyc and frame_indices must have the same length")
        if self.partial is not None:
            self.partial = np.asarray(self.partial, dtype=bool)

    def __len__(self) -> int:
        return len(self.xyc)


@dataclass
class CameraTrack(NpzContainer):
    """Per-frame camera poses and shared intrinsics.

    world_from_cam: [T, 4, 4] float64, camera-to-world (OpenCV axes).
    K: [3, 3] intrinsics (pixel convention of this module).
    dist: [k] distortion coefficients (COLMAP's model order), empty for none.
    registered: [T] bool, False where the pose was interpolated from neighbours.
    frame_indices: [T] int.
    pose_source: [T] str, where each pose came from: ``sfm`` (registered by COLMAP),
    ``interpolated`` (between registered neighbours), ``given`` (a user's model or trajectory),
    ``rotation`` / ``static`` (a camera that turns without travelling), ``merged`` (in an SfM
    world, a frame SfM left out, turned from a registered neighbour by a homography:
    ``scene/bridge.py``).
    metric: True where the world is already metric (a headset's trajectory), so S is 1.
    image_size: (2,) int (width, height).
    """

    kind: ClassVar[str] = "cameras"
    world_from_cam: np.ndarray
    K: np.ndarray
    registered: np.ndarray
    frame_indices: np.ndarray
    image_size: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pose_source: np.ndarray | None = None
    metric: bool = False  # the world is in metres already (a headset's trajectory): S is 1

    def __post_init__(self) -> None:
        self.world_from_cam = np.asarray(self.world_from_cam, dtype=np.float64)
        self.K = np.asarray(self.K, dtype=np.float64)
        self.registered = np.asarray(self.registered, dtype=bool)
        self.frame_indices = np.asarray(self.frame_indices, dtype=np.int64)
        self.image_size = np.asarray(self.image_size, dtype=np.int64)
        self.dist = np.asarray(self.dist, dtype=np.float64)
        self.metric = bool(self.metric)
        T = len(self.frame_indices)
        if self.world_from_cam.shape != (T, 4, 4):
            raise ValueError(f"world_from_cam must be [{T}, 4, 4], got {list(self.world_from_cam.shape)}")
        if self.K.shape != (3, 3):
            raise ValueError(f"K must be [3, 3], got {list(self.K.shape)}")
        if self.registered.shape != (T,):
            raise ValueError("registered must have one flag per frame")

    def __len__(self) -> int:
        return len(self.frame_indices)


@dataclass
class SceneMesh(NpzContainer):
    """The scene as a triangle mesh in the SfM world frame (gravity-aligned, +Z up, SfM scale).

    vertices: [N, 3], faces: [F, 3] int.
    ground: (4,) plane ``n . x + d = 0`` with unit normal n (+Z after alignment), or None.
    face_kind: [F] int8 per face, or None (all ground): ``GROUND`` (the ground's height field,
    which also fills the ground under the people) or ``DENSE`` (the fused depth maps: walls,
    furniture, steps, and the ground where it was seen).
    """

    kind: ClassVar[str] = "scene"
    GROUND: ClassVar[int] = 0
    DENSE: ClassVar[int] = 1
    vertices: np.ndarray
    faces: np.ndarray
    ground: np.ndarray | None = None
    face_kind: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces, dtype=np.int64)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"vertices must be [N, 3], got {list(self.vertices.shape)}")
        if self.faces.size and (self.faces.ndim != 2 or self.faces.shape[1] != 3):
            raise ValueError(f"faces must be [F, 3], got {list(self.faces.shape)}")
        if self.ground is not None:
            self.ground = np.asarray(self.ground, dtype=np.float64)
        if self.face_kind is not None:
            self.face_kind = np.asarray(self.face_kind, dtype=np.int8)
            if self.face_kind.shape != (len(self.faces),):
                raise ValueError(f"face_kind must be [{len(self.faces)}], got {list(self.face_kind.shape)}")


def metric_cameras(world_from_cam: np.ndarray, scale: float) -> np.ndarray:
    """[T, 4, 4] SfM-unit cameras in the metric world: translations divided by S (rotations are
    the same in both worlds). The one place that divides a camera by S."""
    m = np.array(world_from_cam, dtype=np.float64, copy=True)
    m[..., :3, 3] /= float(scale)
    return m


def metric_plane(plane: np.ndarray, scale: float) -> np.ndarray:
    """The plane n.x + d = 0 of the SfM world in the metric world (d divided by S)."""
    return np.r_[np.asarray(plane[:3], np.float64), float(plane[3]) / float(scale)]


@dataclass
class BodySequence(NpzContainer):
    """Fitted bodies, one per frame.

    model: body model name (``"anny"``, ``"smplx"``).
    params: dict of per-frame parameter arrays, each with leading axis T: ``global_orient``,
    ``transl``, ``body_pose``, ``shape``, and ``hand_pose`` [T, 30, 3] where the fingers were fitted
    (the body's ``hand_joint_names``: anny's finger bones ``finger1-1.L`` .. ``finger5-3.R``,
    SMPL-X's ``left_index1`` .. ``right_thumb3``).
    joints_world: [T, J, 3] skeleton joints in the metric world (SfM world divided by ``scale``).
    joints_cam: [T, J, 3] the same joints in each frame's camera (metric).
    keypoints_world: [T, K, 3] detector keypoints (joint set ``joint_set``) in the metric world.
    scale: the solved scale S (scene units per body metre).
    frame_indices: [T] int.
    filled: [T] bool, True where the partner was not detected and the body was placed between its
    detected neighbours (or held), not fitted to keypoints of its own.
    head_forward_world: [T, 3] unit vector out of the partner's face in the world (from the face
    landmarks, ``keypoints/head_pose.py``; NaN where no face), and looks_at_wearer_deg: [T] the
    angle between it and the direction from the head to the wearer's camera.
    face_world: [T, 51, 3] the fitted body's 51 face points (``body/face_landmarks.py``: brows,
    nose, eyes, mouth of the 68-point annotation) in the metric world;
    body_head_forward_world: [T, 3] the fitted head's forward direction (out of those points'
    face, ``face_landmarks.face_forward``), in every frame; body_looks_at_wearer_deg: [T] its
    angle to the direction from the head to the wearer's camera. With the face fitted
    (``fit.face``) the head's turn comes from the face landmarks where they were found.
    """

    kind: ClassVar[str] = "bodies"
    model: str
    params: dict
    joints_world: np.ndarray
    joints_cam: np.ndarray
    keypoints_world: np.ndarray
    joint_set: str
    scale: float
    frame_indices: np.ndarray
    world_from_cam: np.ndarray | None = None
    filled: np.ndarray | None = None
    head_forward_world: np.ndarray | None = None
    looks_at_wearer_deg: np.ndarray | None = None
    face_world: np.ndarray | None = None
    body_head_forward_world: np.ndarray | None = None
    body_looks_at_wearer_deg: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.model = str(self.model)
        self.joint_set = str(self.joint_set)
        self.scale = float(self.scale)
        self.frame_indices = np.asarray(self.frame_indices, dtype=np.int64)
        T = len(self.frame_indices)
        for name in ("joints_world", "joints_cam", "keypoints_world"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.ndim != 3 or a.shape[0] != T or a.shape[2] != 3:
                raise ValueError(f"{name} must be [{T}, J, 3], got {list(a.shape)}")
            setattr(self, name, a)

    def __len__(self) -> int:
        return len(self.frame_indices)

    def select(self, frames) -> "BodySequence":
        """The sequence at these frame positions (a slice, indices or a mask)."""
        per_frame = lambda a: None if a is None else np.asarray(a)[frames]  # noqa: E731
        return dataclasses.replace(
            self, params={k: per_frame(v) for k, v in self.params.items()},
            joints_world=self.joints_world[frames], joints_cam=self.joints_cam[frames],
            keypoints_world=self.keypoints_world[frames], frame_indices=self.frame_indices[frames],
            world_from_cam=per_frame(self.world_from_cam), filled=per_frame(self.filled),
            head_forward_world=per_frame(self.head_forward_world), looks_at_wearer_deg=per_frame(self.looks_at_wearer_deg),
            face_world=per_frame(self.face_world), body_head_forward_world=per_frame(self.body_head_forward_world),
            body_looks_at_wearer_deg=per_frame(self.body_looks_at_wearer_deg))

    # -- the metric world: the one place that divides SfM units by S --------------------------
    def metric_world_from_cam(self, world_from_cam: np.ndarray | None = None) -> np.ndarray:
        """[T, 4, 4] cameras in the metric world (the fit's corrected cameras, or the given
        SfM-unit ones), translations divided by ``scale``."""
        w = self.world_from_cam if world_from_cam is None else world_from_cam
        if w is None:
            raise ValueError("no cameras: this BodySequence has no world_from_cam; pass the run's")
        return metric_cameras(w, self.scale)

    def to_metric(self, points_sfm: np.ndarray) -> np.ndarray:
        """Points of the SfM world (the scene mesh, SfM points) in the metric world."""
        return np.asarray(points_sfm, dtype=np.float64) / self.scale

    def cam_to_metric_world(self, points_cam: np.ndarray, world_from_cam: np.ndarray | None = None) -> np.ndarray:
        """[T, N, 3] points of each frame's camera (metric) in the metric world."""
        from .rigid import transform

        return transform(self.metric_world_from_cam(world_from_cam), points_cam)
