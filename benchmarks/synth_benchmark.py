"""Rendering speed of synthetic flights: frames per second for the 752×480 distorted camera.

    scripts/with_env python benchmarks/synth_benchmark.py [--seconds 10]

For each scenario: the median time to render one frame (CameraRenderer alone, and with the
scenario's sensor effects: motion-blur renders, gain, noise), and the wall-clock rate of
`write_flight` over ``--seconds`` of flight (rendering plus writing the MCAP bag), with the
time a 60 s flight at 20 Hz takes at that rate.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import statistics
import tempfile
import time

from feature_localizer.sim.flight_writer import FrameRenderer, load_texture, write_flight
from feature_localizer.sim.scenario import load_scenario

SCENARIOS = ('hover_rotate', 'z_sweep', 'survey')


def median_ms(function, repeat: int = 30) -> float:
    """Median wall-clock milliseconds of ``function()``."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return 1000 * statistics.median(times)


def main() -> None:
    """Print one row per scenario."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    args = parser.parse_args()
    print('| scenario | render (ms) | frame with sensor effects (ms) | write_flight (frames/s) '
          '| 60 s flight at 20 Hz (s) |')
    print('| --- | ---: | ---: | ---: | ---: |')
    for name in SCENARIOS:
        scenario = load_scenario(name, duration_s=args.seconds)
        frames = FrameRenderer(scenario, load_texture(scenario))
        pose = frames.camera_pose(1.0)
        render = median_ms(lambda frames=frames, pose=pose: frames.renderer.render(pose))
        effects = median_ms(lambda frames=frames: frames.frame(1.0))
        with tempfile.TemporaryDirectory() as scratch:
            report = write_flight(scenario, Path(scratch) / name)
        print(f'| {name} | {render:.1f} | {effects:.1f} | {report.frames_per_second:.1f} '
              f'| {1200 / report.frames_per_second:.0f} |')


if __name__ == '__main__':
    main()
