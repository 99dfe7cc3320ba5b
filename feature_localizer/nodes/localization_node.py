"""What picture_align_node and extractor_descriptor_evaluator_node share: one `Localizer`.

Subscribes ``image_rect`` (undistorted frames, sensor-data QoS) and ``camera_info_rect`` (their
pinhole model), or with ``undistort_camchain`` the raw ``image_raw`` only, undistorted in this
process by image_undistort_node's `undistortion.Undistorter` (one process and one transfer of
each frame fewer); publishes ``~/stats`` (`FrameStatistics`, the last of what a frame brings),
``~/matches`` (the annotated image, only while someone subscribes; best-effort QoS) and
``~/footprint`` (``PolygonStamped``: the five footprint points in map pixels, z = 0). The map
comes from ``dataset`` (map.png, map_pose.yaml and camchain cam1) or from ``map_image`` +
``map_camchain`` (its cam1) + ``map_pose``.

Frames are handed, still serialized, to one worker thread through a mailbox of
``frame_queue`` frames (default one): when matching is slower than the camera, the oldest frame
waiting is replaced by the newer one and counted as dropped, so nothing queues up, memory stays
flat, and a dropped frame costs no decoding. A paced graph keeps as many frames as its replay
sends ahead of the node's reports (`graphs.PACED_FRAMES_AHEAD`): with one, the replay's next
frame, sent on the report of the one before, could come before the worker had taken the frame
waiting, and replace it (seen: every other frame of a paced bag dropped from its 18th on).
No callback of the node's executor waits for the worker: a new camera model or setting is a
request the worker takes before its next frame, so ground truth, sensors and parameter
services are served while a frame is localized. ``algorithm`` (and ``max_features``,
``ratio``) can be set while running; an unknown algorithm is refused with the list of known
ones and the old one stays in use. A frame that cannot be used (undecodable, of another size
than its camera model, before any camera model) is skipped and counted by reason on
``/diagnostics``, which also says when frames or camera models stop coming.

``mode`` (live, like ``algorithm``) is ``frame`` (every frame against the whole map: the
thesis's experiments) or ``flight`` (`flight.FlightLocalizer`: prior-aided, windowed, gated,
global search when lost; with ``tracking``, on by default, the frames between detections are
tracked from the last one's inliers, and a re-anchor runs on a second thread while tracking
goes on, so a pose comes for every frame the worker takes). In flight mode the prior comes
from the node's own fixes, from
``initial_pose`` (``[x, y, z, yaw]`` of a nadir camera, world frame, m and degrees; given again,
it is used again) and from ``initialpose`` (``PoseWithCovarianceStamped`` of the body, as RViz
and AMCL send it, brought to the camera by ``T_body_cam``; its covariance sets the prior's
uncertainty where it states one), sharpened by ``imu`` (``sensor_msgs/Imu``: roll and pitch)
and ``range`` (``sensor_msgs/Range``: height) unless ``sensors`` is false. A prior the node
cannot use (off the map, below the ground, a broken quaternion) and a bad IMU or range sample
are counted skips: the node falls back to a global search. The published pose stays the
measurement's; the prior only chooses where to look and gates the result. A frame stamped up
to a second before the last one (out of order) or identical to the one before (a stalled
camera) is a counted skip; a stream that goes further back in time (a looping replay) drops
the track. Loading the map (and, in flight mode, its
feature pyramid, cached on disk) is logged with its time and the process's resident memory.
The worker builds the localizers as soon as it knows the camera (at start-up when it
undistorts in-process, else at the first camera model) and again after a change of setting,
before the next frame: the first frame pays only for its own search.

Each ``~/stats`` message carries the frame's way through the graph in wall time (its latency
fields), from the replay's and the undistortion's ``/frame_timing`` reports
(`frame_timing.latency_fields`): NaN where none came, as without a replaying node.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
import threading
import time
from typing import Any

from geometry_msgs.msg import Point32, PolygonStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image, Imu, Range
from std_msgs.msg import Header

from feature_localizer.core.calibration_files import load_camera
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.covariance_calibration import (
    CovarianceCalibration,
    load_covariance_calibration,
)
from feature_localizer.core.drawing import annotate_localization
from feature_localizer.core.features import create_feature_algorithm, known_algorithms
from feature_localizer.core.flight import (
    check_mode,
    FLIGHT_COUNTERS,
    FlightConfig,
    FlightCounts,
    FlightLocalizer,
    FlightResult,
    OUT_OF_ORDER_S,
)
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.core.localizer import LocalizationResult, Localizer, STAGES
from feature_localizer.core.map_view import MapView
from feature_localizer.core.matching import MatcherConfig
from feature_localizer.core.prior import given_prior, nadir_camera_pose, Prior, PriorError
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.core.sensor_priors import SensorBuffer
from feature_localizer.core.tracking import TrackingConfig
from feature_localizer.core.undistortion import Undistorter
from feature_localizer.errors import ConfigError, FeatureLocalizerError
from feature_localizer.io.dataset import load_dataset, load_map_files
from feature_localizer.io.image_messages import opencv_pixels, resamplable_pixels, to_opencv
from feature_localizer.io.pose_messages import stamp_seconds
from feature_localizer.msg import FrameStatistics, FrameTiming
from feature_localizer.nodes import frame_timing
from feature_localizer.nodes.conversions import (
    camera_info_to_model,
    image_message,
    pose_to_rigid,
)
from feature_localizer.nodes.health import NodeHealth
from feature_localizer.nodes.parameters import (
    NodeParameters,
    non_empty,
    ParameterError,
    ParameterSpec,
    raising,
)
from feature_localizer.nodes.publishing import publish_if_heard
from feature_localizer.nodes.qos import image_input_qos, reliability_parameter
from feature_localizer.nodes.readiness import InputsMatched
from feature_localizer.resources import resident_mib

#: Seconds without a frame (or a camera model) before the node reports the input silent.
SILENT_AFTER_S = 3.0




def _ratio(value: Any) -> str | None:
    return None if 0 < value <= 1 else f'must be in (0, 1], got {value}'


def _mount(value: Any) -> str | None:
    if not value:  # [] (None while declared without a value): the dataset's
        return None
    if len(value) != 7:
        return f'must be [] or [x, y, z, qx, qy, qz, qw], got {len(value)} numbers'
    try:
        RigidTransform.from_measured_pose(value[:3], value[3:])
    except ValueError as err:
        return str(err)
    return None


def initial_pose_prior(value: Any) -> Prior | None:
    """Return the prior of an ``initial_pose`` parameter value (None for []).

    Raises
    ------
    PriorError
        If it is not four numbers or is no usable pose.

    """
    if not value:
        return None
    if len(value) != 4:
        raise PriorError(f'must be [] or [x, y, z, yaw], got {len(value)} numbers')
    x, y, z, yaw = (float(v) for v in value)
    return given_prior(nadir_camera_pose(x, y, z, yaw))


PARAMETERS = (
    ParameterSpec('dataset', '', 'dataset folder holding map.png, map_pose.yaml and '
                  'camchain.yaml (cam1: the map camera)', read_only=True),
    ParameterSpec('map_image', '', 'map image (without dataset)', read_only=True),
    ParameterSpec('map_camchain', '', 'camchain whose cam1 took the map (without dataset)',
                  read_only=True),
    ParameterSpec('map_pose', '', 'map_pose.yaml of the map camera (without dataset)',
                  read_only=True),
    ParameterSpec('algorithm', 'ORB', f"feature algorithm: {', '.join(known_algorithms())}",
                  check=raising(create_feature_algorithm, ValueError, TypeError)),
    ParameterSpec('max_features', 2000, 'keep at most this many keypoints per image (0: all)',
                  low=0, high=100000),
    ParameterSpec('ratio', 0.75, "Lowe's ratio test: a match is kept when its distance is "
                  'below this share of the second best', low=0.0, high=1.0, check=_ratio),
    ParameterSpec('integrity_checks', True, 'report a pose only if it passes the integrity '
                  'checks (support, spread, blur, uniqueness, uncertainty; false: every pose '
                  'found)'),
    ParameterSpec('covariance_calibration', '', 'yaml of variance factors per algorithm '
                  "(feature-localizer calibrate; '' for the packaged one)", read_only=True),
    ParameterSpec('mode', 'frame', 'frame: every frame against the whole map; flight: '
                  'prior-aided, windowed and gated, with a global search when lost',
                  check=raising(check_mode, ValueError)),
    ParameterSpec('initial_pose', [], "flight mode: the next frame's prior, [x, y, z, yaw] of "
                  'a nadir camera (world frame, m; yaw in degrees of the image x axis from '
                  'world x; σ 10 % of z in position, 15° yaw, 10° tilt); [] for none',
                  check=raising(initial_pose_prior, PriorError),
                  kind=Parameter.Type.DOUBLE_ARRAY),
    ParameterSpec('sensors', True, 'flight mode: sharpen the prior with imu (attitude) and '
                  'range (height) when they come'),
    ParameterSpec('tracking', True, "flight mode: between detections, follow a fix's inliers "
                  'into the next frames (map-anchored tracking), re-anchoring on a second '
                  'thread; false: detect every frame'),
    ParameterSpec('reanchor_every', TrackingConfig().reanchor_every, 'flight mode with '
                  'tracking: re-anchor by a detection at least every this many frames',
                  low=1, high=100000),
    ParameterSpec('undistort_camchain', '', 'Kalibr camchain of the raw camera: subscribe '
                  'image_raw and undistort each frame in this process, with '
                  "image_undistort_node's remap tables ('' to take image_rect and "
                  'camera_info_rect from that node)', read_only=True),
    ParameterSpec('undistort_camera', 'cam0', 'entry of undistort_camchain', read_only=True,
                  check=non_empty),
    ParameterSpec('frame_queue', 1, 'frames kept waiting for the worker; a newer one beyond '
                  'them replaces the oldest, counted as dropped (1: only the newest, for a '
                  "live camera; a paced graph: its replay's pace_ahead)", read_only=True,
                  low=1, high=100),
    reliability_parameter('image_reliability', 'frame (image_raw or image_rect)',
                          'every frame sent reaches the node, as a paced replay needs'),
    ParameterSpec('T_body_cam', [], "the camera's pose in the body frame, [x, y, z, qx, qy, "
                  "qz, qw] (m; [] for the dataset mocap.yaml's T_body_cam, else identity)",
                  read_only=True, check=_mount, kind=Parameter.Type.DOUBLE_ARRAY),
)
#: Seconds of IMU and range samples kept for the frames' hints.
SENSOR_HORIZON_S = 2.0


@dataclass
class _Requests:
    """What the executor's callbacks ask of the worker; it takes them before its next frame.

    No callback waits for the worker: localizing a frame may take a second on a busy machine,
    and every subscription of the node (ground truth at the mocap rate among them) would wait
    with it.
    """

    frame_model: CameraModel | None = None  # a new camera model (the localizer is rebuilt)
    integrity: IntegrityConfig | None = None
    rebuild_localizer: bool = False         # algorithm, max_features or ratio changed
    rebuild_flight: bool = False            # mode, tracking or reanchor_every changed


class LocalizationNode(Node):
    """Localizes each undistorted frame against the map, in a worker thread."""

    #: Set at the end of construction (by the concrete node's constructor). rclpy's context
    #: destroys every node it made at shutdown, also one whose constructor raised (Kilted):
    #: such a node has nothing to finish.
    _constructed = False

    def __init__(self, name: str, parameters: Sequence[ParameterSpec] = (),
                 **options: Any) -> None:
        """Build the node; ``options`` go to rclpy's ``Node``.

        Such as context, parameter_overrides and cli_args: to run it in a process of one's own.
        """
        super().__init__(name, **options)
        self.parameters = NodeParameters(self, (*PARAMETERS, *parameters), self._apply)
        p = self.parameters
        started = time.perf_counter()
        #: The dataset folder, if the map came from one (None for separate map files).
        self.dataset = load_dataset(p['dataset']) if p['dataset'] else None
        self.map_view = (self.dataset.map_view() if self.dataset is not None
                         else _load_map_files(p['map_image'], p['map_camchain'], p['map_pose']))
        map_seconds = time.perf_counter() - started
        self.covariance_calibration = _load_calibration(p['covariance_calibration'])
        self.T_body_cam = self._body_mount()
        self.health = NodeHealth(self)
        #: Undistorts raw frames in this process (``undistort_camchain``), else None.
        self.undistorter = _in_process_undistorter(p['undistort_camchain'],
                                                   p['undistort_camera'])
        if self.undistorter is None:
            self.health.expect('frames', SILENT_AFTER_S, 'frame on image_rect')
            self.health.expect('camera_info', SILENT_AFTER_S,
                               'camera model on camera_info_rect')
        else:
            self.health.expect('frames', SILENT_AFTER_S, 'frame on image_raw')
        self.health.show('algorithm', p['algorithm'])
        self.health.show('mode', p['mode'])

        self.frame_model: CameraModel | None = (None if self.undistorter is None
                                                else self.undistorter.output)
        self.localizer: Localizer | None = None
        self.flight: FlightLocalizer | None = None
        self._initial: Prior | None = initial_pose_prior(p['initial_pose'])
        self._lock = threading.Lock()           # the worker's, while it uses the localizers
        self._requests = _Requests()
        self._request_lock = threading.Lock()   # guards _requests and _initial (held briefly)
        self._model_heard: CameraModel | None = None  # the last usable camera_info_rect
        self._sensors = SensorBuffer(self.T_body_cam, horizon_s=SENSOR_HORIZON_S)
        self._sensor_lock = threading.Lock()    # guards the sensor buffer
        #: frames waiting for the worker, and when each came (ns)
        self._mailbox: deque[tuple[bytes, int]] = deque(maxlen=p['frame_queue'])
        self._timings = frame_timing.FrameTimings()
        self._mail = threading.Condition()
        self._prepare_wanted = True  # build the localizers before the first frame
        self._flight_counts: FlightCounts | None = None  # those counted on /diagnostics ...
        self._flight_counted: dict[str, int] = {}      # ... and how far
        self._stopping = False

        self._stats = self.create_publisher(FrameStatistics, '~/stats', 50)
        # best effort: a slow viewer of the big annotated images must never stall this node
        self._matches = self.create_publisher(Image, '~/matches', qos_profile_sensor_data)
        self._footprint = self.create_publisher(PolygonStamped, '~/footprint', 10)
        #: Says when the frames (and what else a subclass watches) have their publishers.
        self.inputs_matched = InputsMatched(self)
        if self.undistorter is None:
            self.inputs_matched.watch(self.create_subscription(
                CameraInfo, 'camera_info_rect', self._on_camera_info, qos_profile_sensor_data))
        # raw: a frame is deserialized only if the worker takes it, not when it is dropped
        self.inputs_matched.watch(self.create_subscription(
            Image, 'image_rect' if self.undistorter is None else 'image_raw', self._on_image,
            image_input_qos(self.parameters['image_reliability']), raw=True))
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self._on_initial_pose,
                                 10)
        self.create_subscription(Imu, 'imu', self._on_imu, qos_profile_sensor_data)
        self.create_subscription(FrameTiming, frame_timing.TOPIC, self._timings.add,
                                 frame_timing.QOS)
        self.create_subscription(Range, 'range', self._on_range, qos_profile_sensor_data)
        self._worker = threading.Thread(target=self._work, name='localizer', daemon=True)
        self._worker.start()
        self.get_logger().info(f'localizing against a {self.map_view.camera.width}×'
                               f"{self.map_view.camera.height} map with {p['algorithm']} in "
                               f"{p['mode']} mode; map loaded in {map_seconds:.2f} s, resident "
                               f'memory {resident_mib():.0f} MiB')

    @property
    def frames_processed(self) -> int:
        """Frames localized (successfully or not) so far."""
        return self.health.counter('frames processed')

    # --- subclass interface ---------------------------------------------------------------

    def publish_result(self, header: Header, algorithm: str, result: LocalizationResult,
                       stats: FrameStatistics) -> None:
        """Publish what this node adds for a frame ``algorithm`` processed (nothing here).

        ``stats`` is what goes out on ``~/stats`` for it next (its mode and prior among them).
        """

    # --- input ------------------------------------------------------------------------------

    def _on_camera_info(self, msg: CameraInfo) -> None:
        self.health.heard('camera_info')
        try:
            model = camera_info_to_model(msg)
        except ValueError as err:
            self.health.skip('unusable camera_info_rect', str(err))
            return
        if model.is_distorted:
            self.health.skip('unusable camera_info_rect',
                             'it has distortion: give this node undistorted frames')
            return
        if self._model_heard is None or not model.same_as(self._model_heard):
            self._model_heard = model
            self._request(frame_model=model)

    def _on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            T_world_body = pose_to_rigid(msg.pose.pose)
            prior = given_prior(T_world_body @ self.T_body_cam,
                                np.array(msg.pose.covariance, np.float64), 'initialpose')
        except (ValueError, PriorError) as err:
            self.health.skip('unusable initialpose', str(err))
            return
        self.get_logger().info(f'initial pose {prior.describe()}')
        with self._request_lock:
            self._initial = prior

    def _on_imu(self, msg: Imu) -> None:
        q = msg.orientation
        with self._sensor_lock:
            accepted = self._sensors.add_imu(stamp_seconds(msg.header), [q.x, q.y, q.z, q.w])
        if not accepted:
            self.health.skip('unusable imu', 'its orientation is no rotation (zero or not '
                             'finite quaternion)')

    def _on_range(self, msg: Range) -> None:
        with self._sensor_lock:
            accepted = self._sensors.add_range(stamp_seconds(msg.header), float(msg.range),
                                               float(msg.min_range), float(msg.max_range))
        if not accepted:
            self.health.skip('unusable range', f'{msg.range} m is not a distance within '
                             f'[{msg.min_range}, {msg.max_range}] m')

    def _on_image(self, msg: bytes) -> None:
        self.health.heard('frames')
        self.health.count('frames in')
        with self._mail:
            if len(self._mailbox) == self._mailbox.maxlen:
                self.health.count('frames dropped')  # the oldest, which the append replaces
            self._mailbox.append((msg, time.time_ns()))
            self._mail.notify()

    def _request(self, **changes: Any) -> None:
        """Ask the worker for changes (`_Requests` fields), in effect from its next frame.

        The worker is woken for them: it builds what they need before the next frame comes.
        """
        with self._request_lock:
            for name, value in changes.items():
                setattr(self._requests, name, value)
        with self._mail:
            self._prepare_wanted = True
            self._mail.notify()

    def _take_requests(self) -> None:
        """Apply what the callbacks asked for since the last frame (the worker, locked)."""
        with self._request_lock:
            asked, self._requests = self._requests, _Requests()
        if asked.frame_model is not None:
            self.frame_model, self.localizer = asked.frame_model, None
        if asked.integrity is not None and self.localizer is not None:
            self.localizer.integrity = asked.integrity
        if asked.rebuild_localizer:
            self.localizer = None  # rebuilt, map features included, for this frame
        if asked.rebuild_flight:
            self._drop_flight()  # rebuilt for this frame in flight mode

    def _work(self) -> None:
        while True:
            with self._mail:
                while not (self._mailbox or self._prepare_wanted or self._stopping):
                    self._mail.wait()
                mail = self._mailbox.popleft() if self._mailbox else None
                prepare, self._prepare_wanted = self._prepare_wanted, False
                if self._stopping:
                    return
            if prepare:
                self._prepare()
            if mail is None:
                continue
            data, received_ns = mail
            taken_ns = time.time_ns()
            try:
                self._process(deserialize_message(data, Image), received_ns, taken_ns)
            except Exception as err:  # noqa: BLE001 - no frame may kill the node
                self.health.skip('processing error', f'{type(err).__name__}: {err}')

    def finish(self) -> None:
        """Let the frame being processed finish, and stop the worker (again: no effect)."""
        with self._mail:
            self._stopping = True
            self._mail.notify()
        self._worker.join(timeout=10.0)
        with self._lock:
            self._drop_flight()

    def _drop_flight(self) -> None:
        """Forget the flight localizer, its re-anchoring process stopped (the caller locks)."""
        if self.flight is not None:
            self.flight.close()
        self.flight = None

    def destroy_node(self) -> None:
        """Finish (if constructed), then destroy the node."""
        if self._constructed:
            self.finish()
        super().destroy_node()

    # --- processing -------------------------------------------------------------------------

    def _process(self, msg: Image, received_ns: int, taken_ns: int) -> None:
        try:
            frame = to_opencv(msg) if self.undistorter is None else self._undistorted(msg)
            moments = frame_timing.FrameMoments(
                received_ns, taken_ns,
                None if self.undistorter is None else (time.time_ns() - taken_ns) / 1e6)
        except FeatureLocalizerError as err:
            self.health.skip('undecodable frame', str(err))
            return
        except ValueError as err:  # a raw frame of another size than the calibration's
            self.health.skip('wrong frame size', str(err))
            return
        with self._lock:
            self._take_requests()
            localizer = self._localizer_for(frame)
            if localizer is None:
                return
            if self.flight is None:
                outcome = None
                result = localizer.localize(frame)
            else:
                outcome = self._localize_in_flight(frame, stamp_seconds(msg.header))
                result = outcome.result
            algorithm = localizer.algorithm.name
        self.health.count('frames processed')
        if outcome is not None:
            self.health.count(f'frames in flight mode {outcome.mode}')
        if result.localized:
            self.health.count('frames localized')
        else:
            self.health.count('frames not localized')
        stats = self._statistics(msg.header, algorithm, result, outcome, moments)
        if result.footprint_xy is not None:
            publish_if_heard(self._footprint, _footprint_message, msg.header, result)
        publish_if_heard(self._matches, self._annotated, msg.header, frame, algorithm, result)
        self.publish_result(msg.header, algorithm, result, stats)
        # last: the frame is done (a paced replay sends the next)
        publish_if_heard(self._stats, lambda: stats)

    def _undistorted(self, msg: Image) -> Any:
        """Return the raw frame undistorted in-process, grey or BGR (`opencv_pixels`).

        What `to_opencv` gives of image_undistort_node's message, without the message made
        and decoded again (two copies of the frame: 0.07 ms beside the remap's 0.6, 752 × 480).

        Raises
        ------
        FeatureLocalizerError
            If it does not decode.
        ValueError
            If it is not of the calibration's size.

        """
        assert self.undistorter is not None
        pixels, encoding = resamplable_pixels(msg)
        return opencv_pixels(self.undistorter.undistort_image(pixels), encoding)

    def _localize_in_flight(self, frame: Any, stamp: float) -> FlightResult:
        """Localize in flight mode (the caller holds the lock)."""
        assert self.flight is not None
        with self._request_lock:
            prior, self._initial = self._initial, None
        if prior is not None:
            try:
                self.flight.set_initial_pose(prior)
            except PriorError as err:
                self.health.skip('unusable initial pose', str(err))
        hints = None
        if self.parameters['sensors']:
            with self._sensor_lock:
                hints = self._sensors.hints(stamp)
        counts = self.flight.counts
        refused = sum(counts.refused.values())
        outcome = self.flight.localize(frame, stamp, hints)
        result = outcome.result
        if sum(counts.refused.values()) > refused:
            self.health.skip('prior refused', result.failure or 'prior not usable')
        if 'time_jumps' in self._show_flight_counts(counts):
            self.get_logger().warning(f'frame stamp {stamp:.3f} s is more than '
                                      f'{OUT_OF_ORDER_S:.0f} s before the last: track dropped')
        if result.check == 'stamp':
            self.health.skip('frame out of order', result.failure or '')
        elif result.check == 'repeat':
            self.health.skip('repeated frame', result.failure or '')
        return outcome

    def _show_flight_counts(self, counts: FlightCounts) -> set[str]:
        """Count on ``/diagnostics`` what flight mode counted since the last frame.

        Also what the background re-anchor counted on its own thread between frames, each
        `FLIGHT_COUNTERS` counter by its label. Return the `FlightCounts` fields that grew.
        """
        if counts is not self._flight_counts:  # flight mode made again: its counts begin at 0
            self._flight_counts = counts
            self._flight_counted = {counter.field: 0 for counter in FLIGHT_COUNTERS}
        grew = set()
        for counter in FLIGHT_COUNTERS:
            name = counter.field
            now = getattr(counts, name)
            if now > self._flight_counted[name]:
                self.health.count(counter.label, now - self._flight_counted[name])
                self._flight_counted[name] = now
                grew.add(name)
        return grew

    def _prepare(self) -> None:
        """Take the requests and build the localizers they need, before the next frame.

        At start-up and after each request, so that the first frame (and the first after a
        change) pays only for its own search: the flight mode's pyramid (from its cache), its
        global search's matchers and the start of its re-anchoring process take a few hundred
        milliseconds each, a dozen frames of a 30 Hz camera. What fails here fails again at
        the frame, and is counted there.
        """
        try:
            with self._lock:
                self._take_requests()
                if self.frame_model is not None:
                    self._built_localizer()
        except Exception as err:  # noqa: BLE001 - the next frame tries again, and says why
            self.get_logger().warning(f'could not prepare the localizer: '
                                      f'{type(err).__name__}: {err}')

    def _localizer_for(self, frame: Any) -> Localizer | None:
        """Return the localizer for the frame model (built on first use); None to skip."""
        if self.frame_model is None:
            self.health.skip('no camera model yet', 'no usable camera_info_rect has arrived')
            return None
        height, width = frame.shape[:2]
        if (width, height) != self.frame_model.size:
            self.health.skip('wrong frame size', f'frame is {width}×{height}, camera_info_rect '
                             f'says {self.frame_model.width}×{self.frame_model.height}')
            return None
        return self._built_localizer()

    def _built_localizer(self) -> Localizer:
        """Return the localizer for the frame model, and the flight one in flight mode.

        Built if not yet (the caller holds the lock, and has a frame model).
        """
        assert self.frame_model is not None
        p = self.parameters
        if self.localizer is None:
            self.localizer = Localizer(
                self.map_view, self.frame_model, p['algorithm'],
                {'max_features': p['max_features']}, MatcherConfig(ratio=p['ratio']),
                integrity=IntegrityConfig(enabled=p['integrity_checks']),
                covariance_calibration=self.covariance_calibration)
            self._drop_flight()
        if p['mode'] == 'flight' and self.flight is None:
            tracking = (TrackingConfig(reanchor_every=p['reanchor_every'], background=True)
                        if p['tracking'] else None)
            self.flight = FlightLocalizer(self.localizer, FlightConfig(tracking=tracking))
            self.flight.prepare_global_search()
            self.flight.prepare_reanchoring()
            self.get_logger().info(f'{self.flight.index.report.summary()}; resident memory '
                                   f'{resident_mib():.0f} MiB')
        return self.localizer

    def _statistics(self, header: Header, algorithm: str, result: LocalizationResult,
                    outcome: FlightResult | None,
                    moments: frame_timing.FrameMoments) -> FrameStatistics:
        stats = FrameStatistics()
        stats.header = header
        stats.algorithm = algorithm
        stats.mode = 'frame' if outcome is None else outcome.mode
        if outcome is not None and outcome.prior is not None:
            stats.prior_source = outcome.prior.source
            stats.prior_widening = [float(v) for v in outcome.prior.widening]
        stats.features_map, stats.features_frame = result.features_map, result.features_frame
        stats.matches, stats.inliers = result.matches_ratio, result.inliers
        stats.inlier_ratio = float(result.inlier_ratio)
        stats.localized, stats.failure = result.localized, result.failure or ''
        stats.check = result.check or ''
        for stage in STAGES:
            setattr(stats, f'{stage}_ms', float(result.timings_ms.get(stage, 0.0)))
        stats.frames_dropped = self.health.counter('frames dropped')
        stats.frames_processed = self.frames_processed
        walls = self._timings.of(header.stamp)
        for name, value in frame_timing.latency_fields(walls, moments, time.time_ns()).items():
            setattr(stats, name, float(value))
        return stats

    def _annotated(self, header: Header, frame: Any, algorithm: str,
                   result: LocalizationResult) -> Image:
        text = [f'{algorithm}: {result.features_frame} / {result.features_map} features, '
                f'{result.matches_ratio} matches, {result.inliers} inliers',
                f"{result.timings_ms.get('total', 0.0):.0f} ms"
                + ('' if result.localized else f' - {result.failure}')]
        canvas = annotate_localization(frame, self.map_view.image, result.matched_frame_xy,
                                       result.matched_map_xy, result.inlier_mask,
                                       result.footprint_xy, text)
        return image_message(canvas, 'bgr8', header)

    # --- parameters -------------------------------------------------------------------------

    def _apply(self, changed: dict[str, Any]) -> None:
        if 'integrity_checks' in changed:
            checks = IntegrityConfig(enabled=changed['integrity_checks'])
            self._request(integrity=checks)
            self.get_logger().info(f"integrity checks {'on' if checks.enabled else 'off'}")
        if 'initial_pose' in changed:
            prior = initial_pose_prior(changed['initial_pose'])  # checked before it was set
            with self._request_lock:
                self._initial = prior
        if {'mode', 'tracking', 'reanchor_every'} & set(changed):
            self._request(rebuild_flight=True)
            p = self.parameters
            self.health.show('mode', p['mode'])
            self.get_logger().info(f"mode {p['mode']} (tracking "
                                   f"{'on' if p['tracking'] else 'off'}, re-anchoring at least "
                                   f"every {p['reanchor_every']} frames)")
        if not {'algorithm', 'max_features', 'ratio'} & set(changed):
            return
        self._request(rebuild_localizer=True)
        p = self.parameters
        self.health.show('algorithm', p['algorithm'])
        self.get_logger().info(f"algorithm {p['algorithm']} (max_features "
                               f"{p['max_features']}, ratio {p['ratio']})")

    def _body_mount(self) -> RigidTransform:
        """T_body_cam: the parameter, else the dataset's mocap.yaml, else identity."""
        mount = self.parameters['T_body_cam']
        if mount:
            return RigidTransform.from_measured_pose(mount[:3], mount[3:])
        return (self.dataset.mocap.T_body_cam if self.dataset is not None
                else RigidTransform.identity())


def _footprint_message(header: Header, result: LocalizationResult) -> PolygonStamped:
    """Return the frame's footprint on the map (map pixels, z = 0) under ``header``."""
    assert result.footprint_xy is not None
    polygon = PolygonStamped()
    polygon.header = header
    polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                              for x, y in result.footprint_xy]
    return polygon


def _in_process_undistorter(camchain: str, camera: str) -> Undistorter | None:
    """Return the undistorter of ``camchain``'s ``camera`` (None without a camchain)."""
    if not camchain:
        return None
    return Undistorter(load_camera(Path(camchain), camera))


def _load_calibration(path: str) -> CovarianceCalibration | None:
    """Read the parameter's calibration file (None: the packaged one); refuse a broken one."""
    if not path:
        return None
    try:
        return load_covariance_calibration(path)
    except ConfigError as err:
        raise ParameterError('covariance_calibration', str(err)) from err


def _load_map_files(map_image: str, map_camchain: str, map_pose: str) -> MapView:
    if not (map_image and map_camchain and map_pose):
        raise ParameterError('dataset', 'give dataset, or all of map_image, map_camchain and '
                             'map_pose')
    return load_map_files(Path(map_image), Path(map_camchain), Path(map_pose))

