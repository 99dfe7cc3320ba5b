"""Shared fixtures: an isolated DDS domain, rclpy contexts and the installed executables."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import os
from pathlib import Path
import shutil
import signal
import subprocess
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
#: The node executables setup.py declares (what `ros2 run feature_localizer NODE` finds).
NODE_EXECUTABLES = ('bag_replay_node', 'image_undistort_node', 'picture_align_node',
                    'extractor_descriptor_evaluator_node', 'position_rotation_transform_node',
                    'camera_visualisation_node', 'mavlink_bridge_node', 'node_container')

# Keep discovery on this machine and away from other test runs on it: one DDS domain per run.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ['ROS_DOMAIN_ID'] = str(os.getpid() % 100 + 1)


@pytest.fixture(scope='session')
def rendered_flight(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str, float], Path]:
    """Render a scenario shortened to ``duration_s`` once per test session: its dataset folder.

    Shared by every module that asks for the same flight: a test that changes a dataset works
    on a copy.
    """
    from feature_localizer.sim.flight_writer import write_flight
    from feature_localizer.sim.scenario import load_scenario

    rendered: dict[tuple[str, float], Path] = {}

    def render(scenario: str, duration_s: float) -> Path:
        if (scenario, duration_s) not in rendered:
            out = tmp_path_factory.mktemp(f'{scenario}_{duration_s:g}s') / scenario
            write_flight(load_scenario(scenario, duration_s=duration_s), out)
            rendered[scenario, duration_s] = out
        return rendered[scenario, duration_s]

    return render


@pytest.fixture
def ros_context(monkeypatch: pytest.MonkeyPatch) -> Iterator[object]:
    """Give the test a fresh, initialised rclpy context, shut down after it.

    Every node the test creates is destroyed after it too, also when the test failed before it
    could do so: a node left alive keeps its DDS participant (and a transient-local
    publisher's history) in this process, where the next tests would receive from it.
    """
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    created = []
    create_node = rclpy.create_node

    def create_and_track(*args: object, **kwargs: object) -> object:
        node = create_node(*args, **kwargs)
        created.append(node)
        return node

    monkeypatch.setattr(rclpy, 'create_node', create_and_track)
    try:
        yield context
    finally:
        for node in created:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001, S110 - destroyed by the test already
                pass
        rclpy.try_shutdown(context=context)


@pytest.fixture
def spin_until() -> Callable[..., bool]:
    """Spin nodes until a condition holds or a deadline passes; returns whether it held.

    Waiting for a condition with a deadline, never a fixed sleep: the test goes on as soon as
    the awaited message or discovery event has happened.
    """
    from rclpy.executors import SingleThreadedExecutor

    def spin(nodes: list[object], condition: Callable[[], bool], timeout_s: float = 20.0) -> bool:
        executor = SingleThreadedExecutor(context=nodes[0].context)
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        try:
            while not condition():
                if time.monotonic() > deadline:
                    return False
                executor.spin_once(timeout_sec=0.05)
            return True
        finally:
            for node in nodes:
                executor.remove_node(node)
            executor.shutdown()

    return spin


def parameter_client(node: object, target: str, spin_until: Callable[..., bool],
                     timeout_s: float = 60.0) -> object:
    """An `AsyncParameterClient` of node ``target`` once its services answer.

    ``services_are_ready`` says the request topics are matched, not that the reply can come
    back: a first request sent while the server's reply writer is not yet matched to us is
    answered into the void (on a busy machine that window is seconds long). So the client asks
    for a parameter every 2 s until one answer arrives; every request after that is answered.
    """
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    deadline = time.monotonic() + timeout_s
    assert spin_until([node], client.services_are_ready, timeout_s), f'no {target} services'
    while time.monotonic() < deadline:
        future = client.get_parameters(['use_sim_time'])
        if spin_until([node], future.done, 2.0):
            return client
    raise AssertionError(f'{target} never answered a parameter request')


def pose_errors(messages: list[object], dataset: Path) -> list[object]:
    """Each ``PoseStamped`` message's `PoseError` against the dataset's truth at its stamp."""
    from feature_localizer.core.ground_truth import pose_error
    from feature_localizer.core.rigid_transform import RigidTransform
    from feature_localizer.io.dataset import load_dataset

    track = load_dataset(dataset).ground_truth().track
    errors = []
    for msg in messages:
        p, q = msg.pose.position, msg.pose.orientation  # type: ignore[attr-defined]
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9  # type: ignore[attr-defined]
        estimate = RigidTransform.from_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
        errors.append(pose_error(estimate, track.interpolate(stamp)))
    return errors


def copy_checkout(destination: Path) -> Path:
    """Copy what a clone of the repository holds (tracked and new, not ignored, files)."""
    listed = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard',
                             '-z'], cwd=REPO, capture_output=True, check=True).stdout
    for name in filter(None, listed.decode().split('\0')):
        source = REPO / name
        if source.is_file():
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, destination / name)
    return destination


def installed_executable(name: str) -> Path:
    """Path of a node executable in the install space, where `ros2 run` finds it."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix('feature_localizer')) / 'lib' / 'feature_localizer' / name
    assert path.is_file() and os.access(path, os.X_OK), f'{path} is not an executable'
    return path


def child_pids(pid: int) -> list[int]:
    """Direct child processes of ``pid``, those of any of its threads (Linux /proc)."""
    found: list[int] = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        found += [int(child) for child in (task / 'children').read_text().split()]
    return found


class Started:
    """A process started by `start_process` in its own process group, its output in files."""

    def __init__(self, argv: list[str], directory: Path, index: int) -> None:
        self.stdout_path = directory / f'process{index}.out'
        self.stderr_path = directory / f'process{index}.err'
        with open(self.stdout_path, 'w') as out, open(self.stderr_path, 'w') as err:
            self.process = subprocess.Popen(
                argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, text=True,
                start_new_session=True)

    def wait(self, timeout_s: float = 30.0) -> int:
        """Wait for the process to end; its exit status."""
        return self.process.wait(timeout=timeout_s)

    def output(self) -> tuple[str, str]:
        """Return what the process wrote so far: (stdout, stderr)."""
        return self.stdout_path.read_text(), self.stderr_path.read_text()

    def log(self) -> str:
        """Return what the process wrote so far, as one text (an assertion's message).

        Text, not the `output` tuple: pytest shortens a message that is not a string to 240
        characters, which cuts off what a crashed node printed last.
        """
        out, err = self.output()
        return f'--- stdout of {self.process.args[0]}\n{out}--- stderr\n{err}'

    def interrupt(self, timeout_s: float = 30.0) -> int:
        """Send Ctrl-C (SIGINT) and wait for the process to end; its exit status."""
        self.process.send_signal(signal.SIGINT)
        return self.wait(timeout_s)

    def stop(self) -> None:
        """End the process and whatever it started: Ctrl-C first, then SIGKILL."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.process.pid, signal.SIGKILL)  # children left behind, if any
        except ProcessLookupError:
            pass
        if self.process.poll() is None:
            self.process.wait(timeout=10)


@pytest.fixture
def start_process(tmp_path: Path) -> Iterator[Callable[..., Started]]:
    """Start processes whose output goes to files; every one still running is ended after."""
    started: list[Started] = []

    def start(*argv: str | os.PathLike[str]) -> Started:
        process = Started([os.fspath(a) for a in argv], tmp_path, len(started))
        started.append(process)
        return process

    yield start
    for process in started:
        process.stop()


@pytest.fixture(scope='session')
def forest_texture():
    """The NEON Yellowstone orthophoto (0.1 m/px) as a ground texture, fetched once."""
    import cv2

    from feature_localizer.sample_data import NEON_GSD_M, sample_path
    from feature_localizer.sim.plane_view import GroundTexture

    image = cv2.imread(str(sample_path('yellowstone_forest.png')), cv2.IMREAD_GRAYSCALE)
    assert image is not None and image.shape == (2472, 2299)
    return GroundTexture(image, NEON_GSD_M)
