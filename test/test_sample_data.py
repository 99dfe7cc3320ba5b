"""Sample imagery: checksums are enforced, a damaged cached copy is replaced."""

import hashlib

import pytest

from feature_localizer import sample_data
from feature_localizer.sample_data import FILES, sample_path, SampleDataError, SampleFile


def test_file_with_the_wrong_checksum_is_refused(tmp_path):
    source = tmp_path / 'member.png'
    source.write_bytes(b'not the real image')
    wanted = SampleFile('x.png', 'pkg==1', 'member.png', '0' * 64)
    with pytest.raises(SampleDataError, match='checksum .* is not the expected 0000'):
        sample_data._install(source, tmp_path / 'x.png', wanted)
    assert not (tmp_path / 'x.png').exists()


def test_damaged_cached_copy_is_fetched_again(tmp_path, monkeypatch):
    monkeypatch.setenv('FEATURE_LOCALIZER_DATA', str(tmp_path))
    damaged = tmp_path / 'yellowstone_meadow.png'
    damaged.write_bytes(b'truncated')
    path = sample_path('yellowstone_meadow.png')
    assert path == damaged
    assert hashlib.sha256(path.read_bytes()).hexdigest() == FILES[path.name].sha256


def test_unknown_sample_is_named():
    with pytest.raises(SampleDataError, match="unknown sample file 'mars.png'; known:"):
        sample_path('mars.png')
