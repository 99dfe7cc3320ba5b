"""What a process holds (`feature_localizer.resources`), measured on real processes."""

from __future__ import annotations

import subprocess
import sys

from feature_localizer.resources import descendants_resident_mib

#: A child that starts a grandchild holding 200 MiB (written, so resident), says so when the
#: grandchild has, and ends (with it) when its own input closes.
PARENT = '''
import subprocess, sys
grandchild = subprocess.Popen([sys.executable, '-c', """
import sys
held = b'x' * (200 * 2 ** 20)
print('ready', flush=True)
sys.stdin.read()
"""], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
print(grandchild.stdout.readline().strip(), flush=True)
sys.stdin.read()
grandchild.stdin.close()
grandchild.wait()
'''


def test_the_memory_of_child_processes_and_theirs_is_counted():
    before = descendants_resident_mib()
    child = subprocess.Popen([sys.executable, '-c', PARENT], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'  # the grandchild holds its memory
        held = descendants_resident_mib()
    finally:
        child.stdin.close()
        child.wait(timeout=60)
    assert held - before >= 200  # the grandchild's 200 MiB and two interpreters
    assert held - before < 400
    assert descendants_resident_mib() < held - 150  # both gone
