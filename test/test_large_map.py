"""The grown maps of the large-map benchmark: geometry kept, nothing repeated, and its run."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from feature_localizer.core.pose_refinement import ground_points
from feature_localizer.evaluation.large_map import compare_map_sizes, grown_map, map_size_table
from feature_localizer.io.dataset import load_dataset


@pytest.fixture(scope='module')
def envelope(rendered_flight):
    """4 s of the envelope descent (its 1000 × 1000 px map)."""
    return rendered_flight('envelope', 4.0)


def test_a_grown_map_keeps_every_ground_point_on_its_pixel_of_the_original(envelope):
    view = load_dataset(envelope).map_view()
    grown = grown_map(view, 1600)
    assert grown.camera.size == (1600, 1600) and grown.image.dtype == np.uint8
    pixels = np.array([[0.0, 0.0], [999.0, 999.0], [250.5, 731.25]])
    world = ground_points(view, pixels)
    assert np.allclose(ground_points(grown, pixels + 300.0), world, atol=1e-9)
    assert np.array_equal(grown.image[300:1300, 300:1300], view.image)
    with pytest.raises(ValueError, match='at least 1000 px a side'):
        grown_map(view, 900)


def test_the_surroundings_hold_no_copy_of_the_map(envelope):
    view = load_dataset(envelope).map_view()
    grown = grown_map(view, 3000)
    gray = grown.image if grown.image.ndim == 2 else cv2.cvtColor(grown.image,
                                                                   cv2.COLOR_BGR2GRAY)
    patch = gray[1400:1600, 1400:1600]  # from the map, in the centre
    score = cv2.matchTemplate(gray, patch, cv2.TM_CCOEFF_NORMED)
    score[1000 - 199:2000, 1000 - 199:2000] = -1.0  # placements that overlap the map itself
    assert score.max() < 0.5
    # turned or flipped copies of the map are what a rotation-invariant matcher would find
    for k in range(4):
        for turned in (np.rot90(patch, k), np.rot90(patch, k)[:, ::-1]):
            found = cv2.matchTemplate(gray, np.ascontiguousarray(turned), cv2.TM_CCOEFF_NORMED)
            found[1000 - 199:2000, 1000 - 199:2000] = -1.0
            assert found.max() < 0.5


def test_the_map_size_run_measures_cold_and_cached_loads_on_the_same_frames(envelope):
    runs = compare_map_sizes(envelope, ['ORB'], [1000, 2000], every=4)
    assert [run.side for run in runs] == [1000, 2000]
    for run in runs:
        assert not run.cold.from_cache and run.cached.from_cache
        assert run.cold.features == run.cached.features > 0
        assert run.resident_mib > 0 and len(run.report.frames) == 21  # 4 s at 20 Hz, every 4th
    assert runs[1].cold.features > 2 * runs[0].cold.features  # four times the area
    prior = [{f.index for f in run.report.frames if f.mode == 'prior'} for run in runs]
    assert len(prior[0] & prior[1]) >= 10
    # the 4 s descent ends at 52 m, where a frame sees 150 m: inside the 1000 px (200 m) map
    assert runs[0].inside and runs[0].inside <= runs[1].inside
    assert max(runs[0].inside) == 80 and 0 not in runs[0].inside  # at 416 m it sees 1.2 km
    table = map_size_table(runs)
    assert '| ORB | 1000² |' in table and '| ORB | 2000² |' in table
    assert f'| {len(prior[0] & prior[1])} |' in table
    assert f'| {len(prior[0] & prior[1] & runs[0].inside)} |' in table
