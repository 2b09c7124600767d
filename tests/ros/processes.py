"""Stopping a process a test started: by its PID, bounded, killed if it does not end."""

from __future__ import annotations

import subprocess


def stop(proc: subprocess.Popen, sig: int, timeout: float) -> tuple[int, str | None, str | None]:
    """Send `sig`, wait at most `timeout` s (SIGKILL after it); (exit code, stdout, stderr)."""
    proc.send_signal(sig)  # the process the test started, by its PID
    out = err = None
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err
