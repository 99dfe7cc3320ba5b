"""A node process's malloc arenas (`feature_localizer.nodes.heap`), counted by glibc itself."""

from __future__ import annotations

import os
import subprocess
import sys

from feature_localizer.nodes.heap import ARENAS, limit_malloc_arenas

#: Eight threads allocating at once in OpenCV (the GIL released), then glibc's own report.
PROBE = '''
import ctypes, ctypes.util, sys, threading
import cv2, numpy as np
from feature_localizer.nodes.heap import limit_malloc_arenas
if sys.argv[1] == 'limited':
    assert limit_malloc_arenas()
image = np.random.default_rng(0).integers(0, 255, (64, 64), np.uint8)
def work():
    for _ in range(3000):
        cv2.GaussianBlur(image, (5, 5), 1.0)
        cv2.Sobel(image, cv2.CV_32F, 1, 0)
threads = [threading.Thread(target=work) for _ in range(8)]
for thread in threads:
    thread.start()
for thread in threads:
    thread.join()
ctypes.CDLL(ctypes.util.find_library('c')).malloc_stats()
'''


def arenas(how: str) -> int:
    """Arenas glibc reports (``malloc_stats``) after the probe, ``limited`` or not."""
    env = {k: v for k, v in os.environ.items() if k != 'MALLOC_ARENA_MAX'}
    done = subprocess.run([sys.executable, '-c', PROBE, how], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    return sum(line.startswith('Arena ') for line in done.stderr.splitlines())


def test_a_limited_process_keeps_to_two_arenas_where_threads_would_take_more():
    assert arenas('free') > ARENAS  # 10 on this 2-core machine: the probe makes them
    assert 1 <= arenas('limited') <= ARENAS


def test_the_users_malloc_arena_max_is_left_alone(monkeypatch):
    monkeypatch.setenv('MALLOC_ARENA_MAX', '4')
    assert not limit_malloc_arenas()
