"""Benchmark: real-time factor of the plant kernel and the offline runner, and warm start.

Run:  .venv/bin/python bench/plant.py [--repeat 3]
(or import it and call main([...])). Works from a checkout without installing: the
repository root is put on sys.path when gear_whine_ros is not importable.

Figures (real-time factor = simulated s per wall s):
  (a) kernel, default step: Plant(RigParameters()).run(M_d = static torque), open loop
  (b) kernel at time_step = 1e-6 s (the paper's step)
  (c) offline runner simulate() with PID at 10 kHz, without and with a bag
  (d) numba warm start of a second process (cache warm), and the bare interpreter start
Each figure is the best of --repeat runs (the machine is noisy). It prints the figures
beside their targets and asserts nothing: the exit code is 0 whether targets are met or
not (1 only if a measurement could not be taken at all).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# The child of (d), verbatim: seconds from before the imports to a finished 10-tick run.
WARM_START_CODE = (
    "import time; t=time.perf_counter(); from gear_whine_ros.physics.plant import Plant; "
    "from gear_whine_ros.physics.parameters import RigParameters; import numpy as np; "
    "p=Plant(RigParameters()); p.run(np.zeros(10)); print(time.perf_counter()-t)"
)
# Set in every process after ros_wheels_bootstrapper's one re-exec (LD_LIBRARY_PATH);
# a process started from a fresh shell does not have it and execs itself once more.
BOOTSTRAP_GUARD = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


def _ensure_importable() -> None:
    if importlib.util.find_spec("gear_whine_ros") is None:
        sys.path.insert(0, str(REPO))


def _package_root() -> str:
    import gear_whine_ros

    return str(Path(gear_whine_ros.__file__).resolve().parents[1])


def best_of(repeat: int, run: Callable[[], float]) -> float:
    """The largest of `repeat` results of run() (run returns a rate: higher is better)."""
    return max(run() for _ in range(repeat))


# -- (a), (b) the compiled kernel, open loop ----------------------------------------------
def kernel_rtf(time_step: float | None, seconds: float, repeat: int) -> float:
    import numpy as np

    from gear_whine_ros.physics.parameters import RigParameters
    from gear_whine_ros.physics.plant import Plant

    params = RigParameters() if time_step is None else RigParameters(time_step=time_step)
    warm = Plant(params)
    warm.run(np.full(10, warm.static_drive_torque))  # load the compiled code (numba cache)

    def once() -> float:
        plant = Plant(params)  # the same start state every repetition
        n = max(1, round(seconds / plant.period))
        m_d = np.full(n, plant.static_drive_torque)
        t0 = time.perf_counter()
        plant.run(m_d)
        return n * plant.period / (time.perf_counter() - t0)

    return best_of(repeat, once)


# -- (c) the offline runner (plant + PID, one Python step per tick) ----------------------
def runner_rtf(seconds: float, repeat: int, bag: bool) -> tuple[float, float]:
    """Best result.real_time_factor, and the best end-to-end RTF of the whole call."""
    from gear_whine_ros.offline.simulate import simulate
    from gear_whine_ros.physics.parameters import RigParameters

    params = RigParameters()
    simulate(params, duration=0.01, progress=False)  # warm-up (compiled code loaded)
    best_loop = best_call = 0.0
    with tempfile.TemporaryDirectory(prefix="bench_plant_") as tmp:
        for k in range(repeat):
            out = Path(tmp) / f"bag{k}" if bag else None
            t0 = time.perf_counter()
            result = simulate(params, duration=seconds, progress=False, out=out)
            call = time.perf_counter() - t0
            best_loop = max(best_loop, result.real_time_factor)
            best_call = max(best_call, result.duration / call)
    return best_loop, best_call


# -- (d) process start ---------------------------------------------------------------------
def _child_env(fresh_shell: bool) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [_package_root(), *filter(None, [os.environ.get("PYTHONPATH")])])
    if fresh_shell:
        env.pop(BOOTSTRAP_GUARD, None)
    return env


def _spawn(code: str, env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"child exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    return wall, proc.stdout


def warm_start(repeat: int) -> tuple[float, float]:
    """Best in-process import+first-run time, and best wall time of the whole child."""
    env = _child_env(fresh_shell=False)
    _spawn(WARM_START_CODE, env)  # first child: fills/validates the numba cache
    inner, wall = [], []
    for _ in range(repeat):
        w, out = _spawn(WARM_START_CODE, env)
        inner.append(float(out.strip().splitlines()[-1]))
        wall.append(w)
    return min(inner), min(wall)


def interpreter_start(repeat: int, fresh_shell: bool) -> float:
    env = _child_env(fresh_shell)
    return min(_spawn("pass", env)[0] for _ in range(repeat))


# -- report --------------------------------------------------------------------------------
def _row(label: str, value: str, target: str, verdict: str) -> str:
    return f"{label:<46} {value:>12}  {target:>10}  {verdict}"


def _ratio(label: str, rtf: float, target: float | None) -> str:
    verdict = "" if target is None else ("met" if rtf >= target else "NOT met")
    return _row(label, f"{rtf:9.2f} x", f">= {target:g} x" if target else "-", verdict)


def _seconds(label: str, s: float, target: float | None) -> str:
    verdict = "" if target is None else ("met" if s <= target else "NOT met")
    return _row(label, f"{s:9.3f} s", f"<= {target:g} s" if target else "-", verdict)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure; the best is kept")
    parser.add_argument("--kernel-seconds", type=float, default=5.0,
                        help="simulated time of (a) [s]")
    parser.add_argument("--fine-seconds", type=float, default=0.5,
                        help="simulated time of (b) at 1e-6 s [s]")
    parser.add_argument("--sim-seconds", type=float, default=5.0,
                        help="simulated time of (c) [s]")
    args = parser.parse_args(argv)
    _ensure_importable()
    import numba

    repeat = max(1, args.repeat)
    print(f"gear_whine_ros from {_package_root()}, python {sys.version.split()[0]}, "
          f"numba {numba.__version__}, {os.cpu_count()} CPUs")
    print(f"every figure is the best of {repeat} repetitions (after a warm-up run); "
          "real-time factor = simulated s / wall s")
    print()
    print(_row("figure", "measured", "target", ""))
    print("-" * 80)
    failed = False

    def measure(make_rows: Callable[[], list[str]], label: str) -> None:
        nonlocal failed
        try:
            rows = make_rows()
        except Exception:  # a benchmark reports every figure it can
            failed = True
            print(_row(label, "ERROR", "", "(traceback on stderr)"), flush=True)
            traceback.print_exc()
            return
        for row in rows:
            print(row, flush=True)

    measure(lambda: [_ratio(f"(a) kernel, default step, {args.kernel_seconds:g} s",
                            kernel_rtf(None, args.kernel_seconds, repeat), 20.0)],
            "(a) kernel, default step")
    measure(lambda: [_ratio(f"(b) kernel, time_step 1e-6 s, {args.fine_seconds:g} s",
                            kernel_rtf(1e-6, args.fine_seconds, repeat), 1.5)],
            "(b) kernel, time_step 1e-6 s")

    def runner_rows(bag: bool) -> list[str]:
        loop, call = runner_rtf(args.sim_seconds, repeat, bag)
        what = "with bag" if bag else "no bag"
        return [_ratio(f"(c) simulate() PID 10 kHz, {what}, {args.sim_seconds:g} s", loop, 10.0),
                _ratio("    same, whole call incl. Plant() setup", call, None)]

    measure(lambda: runner_rows(bag=False), "(c) simulate(), no bag")
    measure(lambda: runner_rows(bag=True), "(c) simulate(), with bag")

    def start_rows() -> list[str]:
        inner, wall = warm_start(repeat)
        return [_seconds("(d) warm start: imports + Plant() + 10 ticks", inner, 1.0),
                _seconds("    same child process, spawn to exit", wall, None),
                _seconds("    `python -c pass` (bootstrapped env)",
                         interpreter_start(repeat, fresh_shell=False), None),
                _seconds("    `python -c pass` (fresh shell, +re-exec)",
                         interpreter_start(repeat, fresh_shell=True), None)]

    measure(start_rows, "(d) warm start")
    print()
    print("(a)/(b): Plant.run open loop at M_d = static drive torque; (c): result."
          "real_time_factor\n(the integration loop incl. bag close); (d): a second process "
          "after the numba cache\nis warm, time printed by the child; `fresh shell` includes "
          "the ros_wheels_bootstrapper re-exec.")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
