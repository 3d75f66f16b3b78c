"""Processes seen from /proc, for the tests that signal real tool processes."""

from __future__ import annotations

import os
import time
from collections.abc import Callable


def _stat(pid: int | str) -> list[str] | None:
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii', errors='replace') as f:
            return f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None


def children_of(pid: int) -> list[int]:
    """Pids of the live (not zombie) processes whose parent is ``pid``."""
    found = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            fields = _stat(entry)
            if fields is not None and int(fields[1]) == pid and fields[0] != 'Z':
                found.append(int(entry))
    return found


def alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    fields = _stat(pid)
    return fields is not None and fields[0] != 'Z'


def wait_for(condition: Callable[[], bool], deadline: float = 60.0, step: float = 0.05) -> bool:
    """Poll ``condition`` until it holds or ``deadline`` seconds passed; its last value."""
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(step)
    return condition()
