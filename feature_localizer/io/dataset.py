"""The dataset folder: a bag, the cameras, the map image and its pose, the mocap transform.

::

    DATASET/
      bag/ (ROS 2 bag directory) or bag.bag (ROS 1)
      camchain.yaml    cam0 = MAV camera (rostopic = image topic), cam1 = map camera
      map.png          taken by cam1
      map_pose.yaml    cam1's optical frame in the world: position [x, y, z],
                       orientation [x, y, z, w]
      mocap.yaml       topic, T_world_mocap, optional T_body_cam and time_offset_s

Every missing or malformed part is a `ConfigError` naming the file (and the key). A damaged bag
is read up to the damage; broken mocap samples are left out and counted (`GroundTruth`).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
import yaml

from feature_localizer.core.calibration_files import camchain_entry, CamchainCamera, load_camchain
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.features import to_uint8
from feature_localizer.core.ground_truth import PoseTrack
from feature_localizer.core.map_view import (
    load_map_pose,
    map_pose_document,
    MapPoseError,
    MapView,
)
from feature_localizer.core.mocap_transform import (
    load_mocap_transform,
    mocap_transform_document,
    MocapTransform,
)
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.errors import ConfigError
from feature_localizer.io.bag_reader import BagReader, IMAGE_TYPES, TopicInfo
from feature_localizer.io.bag_recovery import BagDamagedError
from feature_localizer.io.pose_messages import pose_of_message

DEFAULT_IMAGE_TOPIC = '/cam0/image_raw'
DEFAULT_MOCAP_TOPIC = '/vicon/mav/pose'
#: Message types of mocap poses.
POSE_TYPES = ('geometry_msgs/msg/PoseStamped', 'geometry_msgs/msg/TransformStamped')
NS_PER_S = 1e9


@dataclass(frozen=True)
class GroundTruth:
    """A dataset's mocap ground truth, and what reading it had to leave out.

    Attributes
    ----------
    track : PoseTrack
        Camera poses in the world frame, on the camera's clock.
    broken : int
        Mocap samples left out: NaN or infinite values, a quaternion not of unit length.
    first_broken : str
        Why the first of them was left out ('' if none was).
    damage : BagDamagedError or None
        Where the bag is damaged, if it is; the track holds the samples before it.

    """

    track: PoseTrack
    broken: int = 0
    first_broken: str = ''
    damage: BagDamagedError | None = None

    def warnings(self) -> list[str]:
        """One line for each thing the reader of an evaluation should know."""
        lines = []
        if self.broken:
            lines.append(f'{self.broken} broken mocap sample(s) left out of the ground truth '
                         f'(the first: {self.first_broken})')
        if self.damage is not None:
            lines.append(f'the bag is damaged; ground truth read up to the damage: '
                         f'{self.damage}')
        return lines


@dataclass(frozen=True)
class Dataset:
    """A dataset folder, its small files read; the bag is opened on demand."""

    root: Path
    bag: Path
    cameras: dict[str, CamchainCamera]
    map_pose: RigidTransform
    mocap: MocapTransform

    @property
    def camera(self) -> CameraModel:
        """The MAV camera (cam0)."""
        return self.cameras['cam0'].model

    @property
    def image_topic(self) -> str:
        """cam0's ``rostopic``, else ``/cam0/image_raw``."""
        return self.cameras['cam0'].rostopic or DEFAULT_IMAGE_TOPIC

    @property
    def mocap_topic(self) -> str:
        """mocap.yaml's ``topic``, else ``/vicon/mav/pose``."""
        return self.mocap.topic or DEFAULT_MOCAP_TOPIC

    def map_view(self) -> MapView:
        """Return the map image with cam1 and its pose."""
        return load_map_view(self.root / 'map.png', self.cameras['cam1'].model, self.map_pose,
                             self.root / 'camchain.yaml', self.root / 'map_pose.yaml')

    def image_stream(self) -> TopicInfo:
        """Return the type and count of the frames in the bag, after checking they are there.

        Raises
        ------
        ConfigError
            Naming camchain.yaml's cam0 if its ``rostopic`` is not an image topic of the bag.

        """
        with BagReader(self.bag) as bag:
            return self._image_info(bag)

    def mocap_stream(self) -> TopicInfo:
        """Return the type and count of the mocap poses in the bag, checked like the frames.

        Raises
        ------
        ConfigError
            Naming mocap.yaml's topic if it is not a pose topic of the bag.

        """
        with BagReader(self.bag) as bag:
            return self._mocap_info(bag)

    def _image_info(self, bag: BagReader) -> TopicInfo:
        return _checked_topic(bag, self.image_topic, IMAGE_TYPES, self.root / 'camchain.yaml',
                              'cam0', f'rostopic {self.image_topic}', 'image')

    def _mocap_info(self, bag: BagReader) -> TopicInfo:
        return _checked_topic(bag, self.mocap_topic, POSE_TYPES, self.root / 'mocap.yaml',
                              'topic', self.mocap_topic, 'pose')

    def ground_truth(self) -> GroundTruth:
        """Camera poses in the world frame from the bag's mocap topic, on the camera's clock.

        Stamps are the messages' header stamps minus ``time_offset_s``, in seconds. Broken
        samples are left out and counted; a damaged bag is read up to the damage.
        """
        stamps: list[float] = []
        poses: list[RigidTransform] = []
        broken, first_broken = 0, ''
        with BagReader(self.bag) as bag:
            self._mocap_info(bag)
            for item in bag.messages([self.mocap_topic], strict=False):
                try:
                    stamp, T_mocap_body = pose_of_message(item.message)
                except ValueError as err:
                    broken += 1
                    first_broken = first_broken or f'at {item.timestamp_ns * 1e-9:.3f} s: {err}'
                    continue
                stamps.append(stamp - self.mocap.time_offset_s)
                poses.append(self.mocap.camera_in_world(T_mocap_body))
            damage = bag.damage
        return GroundTruth(PoseTrack.from_transforms(stamps, poses), broken, first_broken,
                           damage)


def _checked_topic(bag: BagReader, topic: str, types: tuple[str, ...], blamed: Path, key: str,
                   named: str, kind: str) -> TopicInfo:
    """Return ``topic``'s info if the bag holds it with one of ``types``, else blame the file."""
    info = bag.topics.get(topic)
    if info is not None and info.msgtype in types:
        return info
    what = 'is not in' if info is None else f'is a {info.msgtype} topic in'
    candidates = sorted(name for name, other in bag.topics.items() if other.msgtype in types)
    raise ConfigError(blamed, key, f"{named} {what} {bag.path}; its {kind} topics: "
                      f"{', '.join(candidates) or 'none'}")


def load_dataset(root: str | os.PathLike[str]) -> Dataset:
    """Read a dataset folder's small files and find its bag.

    Raises
    ------
    ConfigError
        Naming the missing or malformed file (and key).

    """
    folder = Path(root)
    if not folder.is_dir():
        raise ConfigError(folder, None, 'not a dataset folder (no such directory)')
    bag = find_bag(folder)
    cameras = load_camchain(folder / 'camchain.yaml')
    for key in ('cam0', 'cam1'):
        if key not in cameras:
            raise ConfigError(folder / 'camchain.yaml', key,
                              'missing (cam0 = MAV camera, cam1 = map camera)')
    return Dataset(folder, bag, cameras, load_map_pose(folder / 'map_pose.yaml'),
                   load_mocap_transform(folder / 'mocap.yaml'))


def load_map_view(image_path: Path, camera: CameraModel, T_world_cam: RigidTransform,
                  camchain_path: Path, map_pose_path: Path) -> MapView:
    """Read a map image and pair it with its camera and pose (errors name the files)."""
    image = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise ConfigError(image_path, None, 'missing or not an image')
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    try:
        return MapView(to_uint8(image), camera, T_world_cam)
    except MapPoseError as err:
        raise ConfigError(map_pose_path, err.key, str(err)) from err
    except ValueError as err:
        raise ConfigError(camchain_path, 'cam1', str(err)) from err


def load_map_files(image_path: Path, camchain_path: Path, map_pose_path: Path) -> MapView:
    """Read a map from three files: the image, a camchain whose cam1 took it, its pose."""
    cameras = load_camchain(camchain_path)
    if 'cam1' not in cameras:
        raise ConfigError(camchain_path, 'cam1', 'missing (the map camera)')
    return load_map_view(image_path, cameras['cam1'].model, load_map_pose(map_pose_path),
                         camchain_path, map_pose_path)


def find_bag(folder: Path) -> Path:
    """Return the dataset's bag: ``bag/`` (ROS 2) or ``bag.bag`` (ROS 1)."""
    for candidate in (folder / 'bag', folder / 'bag.bag'):
        if candidate.exists():
            return candidate
    raise ConfigError(folder / 'bag', None, 'missing: a dataset holds bag/ (ROS 2) or bag.bag')


def is_dataset(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` looks like a dataset folder (has a camchain.yaml)."""
    return (Path(path) / 'camchain.yaml').is_file()


def write_dataset_files(root: Path, camera: CameraModel, image_topic: str, map_view: MapView,
                        mocap: MocapTransform, extra: dict[str, Any] | None = None) -> None:
    """Write camchain.yaml, map.png, map_pose.yaml and mocap.yaml (the bag is written apart).

    ``extra`` documents are written as ``NAME.yaml`` beside them.
    """
    root.mkdir(parents=True, exist_ok=True)
    camchain = {'cam0': camchain_entry(camera, image_topic),
                'cam1': camchain_entry(map_view.camera)}
    _write_yaml(root / 'camchain.yaml', camchain,
                '# cam0: the MAV camera (its rostopic is the image topic); cam1: the map camera')
    _write_image(root / 'map.png', map_view.image)
    _write_yaml(root / 'map_pose.yaml', map_pose_document(map_view.T_world_cam),
                '# map camera optical frame in the world frame; metres, quaternion [x, y, z, w]')
    _write_yaml(root / 'mocap.yaml', mocap_transform_document(mocap),
                '# T_world_cam = T_world_mocap · T_mocap_body · T_body_cam (row-major 4×4);\n'
                '# time_offset_s = mocap clock - camera clock')
    for name, document in (extra or {}).items():
        _write_yaml(root / f'{name}.yaml', document)


def _write_yaml(path: Path, document: Any, comment: str = '') -> None:
    text = yaml.safe_dump(document, sort_keys=False, default_flow_style=None)
    path.write_text(f'{comment}\n{text}' if comment else text, encoding='utf-8')


def _write_image(path: Path, image: NDArray[np.uint8]) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f'{path}: cannot write the image')
