"""The ``gear-whine`` command (also ``python -m gear_whine_ros``).

Every error the user can cause (a bad parameter, an unreadable file, an output that
exists) ends in one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import cmath
import dataclasses
import math
import os
import sys
import warnings
from collections.abc import Sequence

from gear_whine_ros import __version__
from gear_whine_ros.cli import bags as cli_bags
from gear_whine_ros.cli import drive as cli_drive
from gear_whine_ros.cli.args import int_in, positive_float
from gear_whine_ros.contract.error_signals import CONTROLLERS, NAMES
from gear_whine_ros.core.errors import GearWhineError

EXIT_USAGE = 2
# Mirrors control.fxlms.ERROR_SIGNALS (kept literal so --help needs no numba import).
ERROR_SIGNAL_CHOICES = NAMES
CONTROLLER_CHOICES = tuple(CONTROLLERS)  # A, B, C of the paper and D


_table_points = int_in(8, 1_000_000)
_port = int_in(0, 65535, "a port number")
_block_size = int_in(1, 1000, "a number of samples")
# Mirrors transport.TRANSPORTS (kept literal so --help needs no numba import).
TRANSPORT_CHOICES = ("blocks", "samples")
# analysis.SIGNALS' labels (literal, as above; tests/cli/test_cli.py checks they agree).
SIGNAL_CHOICES = ("theta_g_ddot", "theta_p_ddot", "y_g_ddot", "y_p_ddot", "x_g_ddot",
                  "x_p_ddot")


def _transport_arguments(p: argparse.ArgumentParser) -> None:
    """How samples and commands travel (read back by _transport); see transport.py."""
    p.add_argument("--transport", choices=TRANSPORT_CHOICES,
                   help="blocks: samples in blocks, the PID once per block, the ripple "
                        "synthesised by the motor from harmonic coefficients (the default, "
                        "real time at 10 kHz); samples: a message and a held ripple sample "
                        "per period (the paper's timing)")
    p.add_argument("--block-size", type=_block_size, metavar="N",
                   help="samples per block, the control period of blocks transport "
                        "(default 20)")


def _profile_arguments(p: argparse.ArgumentParser) -> None:
    """The speed and load profiles (the rig parameters speed_profile, load_profile)."""
    p.add_argument("--speed-profile", metavar="SPEC",
                   help="the mesh frequency [Hz] against time: constant:V, "
                        "ramp:V0:V1:DURATION[:START], steps:T=V,... or FILE.csv (columns t, "
                        "mesh_frequency); default the parameter files' mesh_frequency")
    p.add_argument("--load-profile", metavar="SPEC",
                   help="the load torque [N m] against time, written as --speed-profile "
                        "(FILE.csv columns t, load_torque)")


def _profiles(args: argparse.Namespace) -> dict[str, str]:
    """The profile options given, as rig parameters (a CSV file by its absolute path)."""
    from pathlib import Path

    values = {"speed_profile": args.speed_profile, "load_profile": args.load_profile}
    return {k: (str(Path(v).resolve()) if v.strip().lower().endswith(".csv") else v)
            for k, v in values.items() if v is not None}


def _weight_map_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--weight-map", metavar="FILE",
                   help="weights learned per speed (gear-whine map learn), added to the "
                        "adapted ones as the speed moves; checked against the error "
                        "signal, the orders and the speed range")


def _fxlms_arguments(p: argparse.ArgumentParser) -> None:
    """The FxLMS options of simulate and whatif (read back by _fxlms_options)."""
    p.add_argument("--error-signal", choices=ERROR_SIGNAL_CHOICES,
                   help="override the controller's error signal (e.g. A with "
                        "gear_angular_velocity, the paper's text)")
    p.add_argument("--secondary-path", metavar="FILE",
                   help="secondary-path table (default: the shipped one of the error signal)")
    p.add_argument("--step-size", type=positive_float, metavar="KAPPA",
                   help="FxLMS step size [1/s] (time constant 2/kappa; default 20)")
    p.add_argument("--harmonics", type=int, nargs="+", metavar="H",
                   help="mesh orders to control (default 1 2 3)")
    p.add_argument("--leakage", type=float, metavar="LAMBDA",
                   help="FxLMS weight leakage [1/s] (default 0)")
    p.add_argument("--output-limit", type=positive_float, metavar="NM",
                   help="limit of the torque ripple [N m] (default 20)")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gear-whine",
        description="Emulated drivetrain rig for active gear-whine control.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="plant + PID offline (no DDS), optionally recorded",
                         description="Run the rig (plant + PID speed control) offline.")
    sim.add_argument("--duration", type=positive_float, required=True,
                     help="simulated time [s]")
    sim.add_argument("--out", metavar="DIR",
                     help="write a rosbag2 (MCAP) bag directory here (must not exist)")
    sim.add_argument("--dt", type=positive_float, metavar="DT",
                     help="internal RK4 step [s] (default 1/90000; the paper used 1e-6)")
    sim.add_argument("--rate", type=positive_float, metavar="HZ",
                     help="sensor/control rate [Hz] (default 10000)")
    sim.add_argument("--config", metavar="FILE",
                     help="ROS 2 parameter YAML (sections plant_node, pid_node, /**)")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.add_argument("--controller", choices=("none", *CONTROLLER_CHOICES), default="none",
                     help="FxLMS torque-ripple controller: A gear angular vibration, B "
                          "drive-shaft LOA acceleration, C pinion angular acceleration, D "
                          "the mesh force estimated from both bearings (a virtual sensor)")
    _fxlms_arguments(sim)
    _weight_map_argument(sim)
    sim.add_argument("--control-start", type=float, default=0.5, metavar="S",
                     help="baseline warm-up before the controller switches on [s]")
    _transport_arguments(sim)
    _profile_arguments(sim)

    ana = sub.add_parser("analyze", help="order amplitudes, PSDs, TE, forces of a bag",
                         description="Analyse a rig bag over a steady window; print a table, "
                                     "write PNG figures.")
    ana.add_argument("bag", help="rosbag2 directory (MCAP)")
    ana.add_argument("--out", metavar="DIR", help="write figures here")
    ana.add_argument("--start", type=float, metavar="S", help="window start [s]")
    ana.add_argument("--end", type=float, metavar="S", help="window end [s]")
    ana.add_argument("--config", metavar="FILE",
                     help="the run's parameter file (its teeth_gear over the bag's "
                          "/rig/config)")
    ana.add_argument("--baseline", metavar="BAG",
                     help="the uncontrolled twin (the same profiles): attenuation per order "
                          "against speed")
    ana.add_argument("--step-size", type=positive_float, metavar="K",
                     help="the FxLMS's step size [1/s] of the controlled run (default: the "
                          "bag's /fxlms/config): the tracking estimate's time constant 2 / K")
    ana.add_argument("--signal", choices=SIGNAL_CHOICES,
                     default="y_g_ddot",
                     help="the signal of the order-tracking table and figures")

    rep = sub.add_parser("reproduce", help="the paper's study: identify, baseline, A, B, C "
                         "(and D)", description="Identify the secondary paths, run baseline, "
                         "the paper's controllers A, B, C and, beyond it, D (a virtual sensor "
                         "of the mesh force), write DIR/report.md and figures.")
    rep.add_argument("--out", metavar="DIR", required=True, help="new or empty directory")
    rep.add_argument("--config", metavar="FILE")

    rob = sub.add_parser("robustness", help="what each non-ideality of a real rig costs "
                         "A, B, C, D", description="Run A, B, C and D on the ideal rig, on each "
                         "non-ideality of a preset alone and on the whole preset, sweep "
                         "encoder resolution, accelerometer noise and the secondary "
                         "path's phase error; write DIR/report.md and DIR/figures.")
    rob.add_argument("--out", metavar="DIR", required=True, help="new or empty directory")
    rob.add_argument("--preset", metavar="FILE",
                     help="the rig's parameter file (default config/realistic.yaml)")
    rob.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                     help="processes running the cases (default: 2, or 1 on one CPU)")

    swp = sub.add_parser("sweep", help="an operating map: a grid of mesh frequencies x "
                         "loads x controllers on a Dask cluster",
                         description="Run every cell of the grid (an offline run analysed "
                                     "from its bag, against the point's uncontrolled run), "
                                     "on a local Dask cluster or an existing one; write "
                                     "DIR/results.csv and DIR/heatmaps. Finished cells are "
                                     "skipped: run it again to resume.")
    swp.add_argument("--mesh-frequencies", type=positive_float, nargs="+", required=True,
                     metavar="F", help="mesh frequencies [Hz]")
    swp.add_argument("--loads", type=float, nargs="+", required=True, metavar="L",
                     help="load torques [N m]")
    swp.add_argument("--controllers", choices=("A", "B", "C"), nargs="+", required=True,
                     metavar="C", help="controllers A, B, C")
    where = swp.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int_in(1, 256, "a number of workers"),
                       metavar="N", help="a local cluster of N worker processes (default 2)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    where.add_argument("--serial", action="store_true",
                       help="in this process, without Dask (the reference)")
    swp.add_argument("--out", metavar="DIR", required=True,
                     help="the sweep's directory (created; an existing one is resumed)")

    rig = sub.add_parser("rig", help="the ROS 2 node graph as processes, recorded, analysed",
                         description="Start plant_node, pid_node, fxlms_node (with a "
                                     "controller) and recorder_node as separate processes "
                                     "(as ros2 launch would), record the bag to DIR/bag, stop "
                                     "everything cleanly and analyse the bag.")
    # Required unless --check-realtime (checked in _rig, in argparse's words).
    rig.add_argument("--controller", choices=("none", *CONTROLLER_CHOICES))
    rig.add_argument("--duration", type=positive_float, metavar="S",
                     help="simulated time [s]")
    rig.add_argument("--out", metavar="DIR",
                     help="run directory (must not exist); with --check-realtime an earlier "
                          "real-time run's, whose verdict is read")
    rig.add_argument("--check-realtime", action="store_true",
                     help="print what this host permits the real-time path, one line each "
                          "(kernel, SCHED_FIFO, mlockall, CPUs, governor, timer slack), and "
                          "with --out the verdict of that run; start nothing")
    rig.set_defaults(rig_parser=rig)
    rig.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    rig.add_argument("--rate", type=positive_float, metavar="HZ",
                     help="sensor and control rate [Hz] (default: config/rig.yaml's)")
    rig.add_argument("--params", metavar="FILE",
                     help="a ROS 2 parameter file applied after the shipped ones")
    _weight_map_argument(rig)
    rig.add_argument("--domain-id", type=int, metavar="N",
                     help="ROS_DOMAIN_ID of the graph, 0-232 (default: the environment's, "
                          "else 0)")
    rig.add_argument("--namespace", default="/", metavar="NS",
                     help="ROS 2 namespace of every node and topic, e.g. /rig1 (default /); "
                          "rigs of different namespaces share a domain without cross-talk")
    _transport_arguments(rig)
    _profile_arguments(rig)
    rig.add_argument("--compose", action=argparse.BooleanOptionalAction, default=None,
                     help="the plant, PID and FxLMS nodes in one process (rig_container, "
                          "as a ROS 2 component container): no process switch per message "
                          "(default: composed in lock-step with samples transport, else a "
                          "process per node)")
    rig.add_argument("--quiet", action="store_true", help="no live node output")
    rig.add_argument("--foxglove", type=_port, nargs="?", const=8765, metavar="PORT",
                     help="also start the Foxglove live view (foxglove_node) on "
                          "ws://127.0.0.1:PORT (default 8765; 0: any free port); layout "
                          "config/foxglove_layout.json")

    ident = sub.add_parser("identify", help="identify secondary-path tables (chirp, H1)",
                           description="Identify S(f) from the torque-ripple command to "
                                       "error signals with the PID holding speed.")
    ident.add_argument("--error", choices=(*CONTROLLER_CHOICES, "all", *ERROR_SIGNAL_CHOICES),
                       required=True, help="a controller's error signal, or all signals")
    ident.add_argument("--out", metavar="FILE", required=True,
                       help="table file (a directory for --error all)")
    ident.add_argument("--config", metavar="FILE")
    _transport_arguments(ident)

    params = sub.add_parser("params", help="print every rig and sensor parameter with default "
                            "and source")
    params.add_argument("--format", choices=("markdown",), default="markdown")

    stiff = sub.add_parser("stiffness", help="write the mesh stiffness table K_m(theta_g) as CSV")
    stiff.add_argument("--out", metavar="FILE", required=True)
    stiff.add_argument("--points", type=_table_points, default=720,
                       help="rows over one mesh period (8 to 1000000, default 720)")
    stiff.add_argument("--config", metavar="FILE")

    what = sub.add_parser("whatif", help="the FxLMS run open loop over a recorded bag",
                          description="Run the FxLMS open loop over a bag's encoder and error "
                                      "signal with other settings: the recorded plant does "
                                      "not react, the controller's own secondary-path model "
                                      "predicts its ripple's effect. Prints the predicted "
                                      "attenuation and convergence per order.")
    what.add_argument("bag", help="rosbag2 directory (MCAP)")
    what.add_argument("--controller", choices=CONTROLLER_CHOICES,
                      help="the controller whose error signal is used (default: the bag's "
                           "FxLMS's, else B); the other FxLMS settings default to the bag's "
                           "(/fxlms/config) too")
    _fxlms_arguments(what)
    what.add_argument("--control-start", type=float, metavar="S",
                      help="when the controller switches on [s] (default: the recorded "
                           "controller's, else 0.5)")
    what.add_argument("--start", type=float, metavar="S", help="analysis window start [s]")
    what.add_argument("--end", type=float, metavar="S", help="analysis window end [s]")
    what.add_argument("--out", metavar="DIR", help="write the figure DIR/whatif.png")
    what.add_argument("--config", metavar="FILE",
                      help="the run's parameter file (its teeth_gear over the bag's "
                           "/rig/config)")
    _transport_arguments(what)
    maps = sub.add_parser("map", help="weight maps over speed: learn one",
                          description="Weight maps: the FxLMS's converged weights per "
                                      "mesh frequency (control/weight_map.py).")
    map_sub = maps.add_subparsers(dest="map_command", required=True, metavar="ACTION")
    learn = map_sub.add_parser("learn", help="learn a map over a slow sweep of the offline rig",
                               description="Hold the lowest speed while the FxLMS converges, "
                                           "sweep to the highest, keep each converged "
                                           "block's weights (studies/map_learning.py).")
    learn.add_argument("--out", metavar="FILE", required=True, help="the map's CSV file")
    learn.add_argument("--controller", choices=CONTROLLER_CHOICES, default="B")
    _fxlms_arguments(learn)
    learn.add_argument("--from", dest="low", type=positive_float, default=100.0, metavar="HZ",
                       help="the sweep's lowest mesh frequency (default 100)")
    learn.add_argument("--to", dest="high", type=positive_float, default=300.0, metavar="HZ",
                       help="its highest (default 300)")
    learn.add_argument("--rate", type=positive_float, default=2.0, metavar="HZ_PER_S",
                       help="sweep rate [Hz of mesh per s] (default 2)")
    learn.add_argument("--bin", type=positive_float, default=1.0, metavar="HZ",
                       help="speed bin of the map [Hz of mesh] (default 1)")
    learn.add_argument("--converged-db", type=float, default=10.0, metavar="DB",
                       help="a block is kept when at every order the residual is this far "
                            "below the controller's own contribution (default 10)")
    learn.add_argument("--config", metavar="FILE",
                       help="ROS 2 parameter YAML (sections plant_node, pid_node, /**)")
    learn.add_argument("--quiet", action="store_true", help="no progress bar")
    _transport_arguments(learn)
    cli_bags.add_parsers(sub)
    cli_drive.add_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            # Libraries' own deprecations (rclpy's imports) are not the user's business.
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.showwarning = _one_line_warning
            return _dispatch(args)
    except GearWhineError as exc:
        print(f"gear-whine: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("gear-whine: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout left (e.g. `| head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"gear-whine: warning: {message}", file=sys.stderr)


def _params(args: argparse.Namespace) -> int:
    from gear_whine_ros.physics.inverter import InverterParameters
    from gear_whine_ros.physics.parameters import parameter_table
    from gear_whine_ros.physics.sensors import SensorParameters

    print(parameter_table())
    print("\nThe rig's sensors (plant_node too; ideal by default):\n")
    print(parameter_table(SensorParameters))
    print("\nThe drive's inverter (plant_node too; ideal by default):\n")
    print(parameter_table(InverterParameters))
    return 0


def _dispatch(args: argparse.Namespace) -> int:
    commands = {"simulate": _simulate, "params": _params, "stiffness": _stiffness,
                "identify": _identify, "analyze": _analyze, "reproduce": _reproduce,
                "robustness": _robustness, "sweep": _sweep,
                "rig": _rig, "whatif": _whatif, "map": _map}
    commands.update(cli_bags.COMMANDS)
    commands.update(cli_drive.COMMANDS)
    return commands[args.command](args)  # argparse only lets known commands through


def _sections(config: str | None) -> dict:
    from pathlib import Path

    from gear_whine_ros.core.config import parse_parameter_files
    from gear_whine_ros.core.errors import ParameterError
    from gear_whine_ros.graph.plan import load_graph_parameters

    if not config:
        return {"plant_node": {}, "pid_node": {}}
    # rcl takes a file without node sections (empty, or a binary one read as a scalar);
    # a --config that sets nothing is a mistake here.
    if not parse_parameter_files((config,)):
        raise ParameterError(f"parameter file {config}: no node sections (each holding "
                             "'ros__parameters')")
    return load_graph_parameters((Path(config),))


def _pick(values: dict, cls: type) -> dict:
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in values.items() if k in names}


def _load(config: str | None, overrides: dict[str, float]):
    """Rig parameters and PID gains from a node-graph parameter file (config/rig.yaml)."""
    from gear_whine_ros.control.pid import PidGains
    from gear_whine_ros.physics.parameters import RigParameters

    sections = _sections(config)
    origin = config or "command line"
    plant = _pick(sections["plant_node"], RigParameters)
    params = RigParameters.from_mapping({**plant, **overrides}, origin=origin)
    return params, PidGains.from_mapping(_pick(sections["pid_node"], PidGains), origin=origin)


def _hardware(config: str | None) -> dict:
    """The rig's sensors and inverter from the parameter file's plant section (default
    ideal), as the keyword arguments of simulate and identify."""
    from gear_whine_ros.physics.inverter import InverterParameters
    from gear_whine_ros.physics.sensors import SensorParameters

    plant = _sections(config)["plant_node"]
    return {"sensors": SensorParameters(**_pick(plant, SensorParameters)),
            "inverter": InverterParameters(**_pick(plant, InverterParameters))}


def _transport(args: argparse.Namespace):
    """The transport of the options, else of the parameter file, else the default."""
    from gear_whine_ros.rig.transport import Transport

    values = _pick(_sections(getattr(args, "config", None))["plant_node"], Transport)
    if args.transport is not None:
        values["transport"] = args.transport
    if args.block_size is not None:
        values["block_size"] = args.block_size
    return Transport.from_mapping(values, origin=getattr(args, "config", None)
                                  or "command line")


def _simulate(args: argparse.Namespace) -> int:
    from gear_whine_ros.offline.simulate import check_output_dir, format_summary, simulate

    overrides = {}
    if args.dt is not None:
        overrides["time_step"] = args.dt
    if args.rate is not None:
        overrides["sensor_rate"] = args.rate
    overrides.update(_profiles(args))
    params, gains = _load(args.config, overrides)
    transport = _transport(args)
    control = _control(args, params, transport)
    hardware = _hardware(args.config)
    if args.out is not None:
        check_output_dir(args.out)  # refuse before spending minutes simulating
    result = simulate(params, args.duration, gains, out=args.out, progress=not args.quiet,
                      keep_rows=False, control=control, transport=transport, **hardware)
    print(format_summary(result.summary()))
    print(f"transport               {_describe(transport)}")
    if result.controller is not None:
        c = result.controller
        print(f"FxLMS                   {c.config.error_signal}, orders "
              f"{' '.join(map(str, c.config.harmonics))}, step {c.config.step_size:g} 1/s "
              f"(bound {c.step_bound:.3g})"
              + (f", {c.weight_map.source}, soft start over {c.config.map_settle:g} s"
                 if c.weight_map is not None else "")
              + f", on at {control.start_time:g} s"
              + (", DIVERGED: frozen and faded out" if c.diverged else ""))
        if c.invalid_samples:
            print(f"warning: {c.invalid_samples} invalid (NaN/inf) samples held", file=sys.stderr)
    if args.out is not None:
        total = sum(result.counts.values())
        print(f"bag                     {args.out} ({total} messages, "
              f"{len(result.counts)} topics)")
    return 0


def _describe(transport) -> str:
    if transport.blocks:
        return (f"blocks of {transport.block_size} (PID once per block, ripple "
                "synthesised by the motor)")
    return "samples (a held ripple sample per period)"


def _control(args: argparse.Namespace, params, transport):
    """The FxLMS setup the simulate options ask for (None without a controller)."""
    fxlms_options = (args.error_signal, args.secondary_path, args.step_size, args.harmonics,
                     args.leakage, args.output_limit, getattr(args, "weight_map", None))
    if args.controller == "none":
        if any(option is not None for option in fxlms_options):
            raise GearWhineError("FxLMS options need --controller A, B, C or D")
        return None
    from gear_whine_ros.contract.error_signals import CONTROLLERS
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.control.secondary_path import load_secondary_path
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.offline.identification import OPERATING_POINT, inverter_mismatch
    from gear_whine_ros.offline.simulate import Control

    signal = args.error_signal or CONTROLLERS[args.controller]
    table = args.secondary_path or str(secondary_path_file(signal, transport.blocks))
    path = load_secondary_path(table)
    _warn_operating_point(table, {k: getattr(params, k) for k in OPERATING_POINT})
    _warn_command_path(table, transport.blocks)
    if (message := inverter_mismatch(table, _hardware(args.config)["inverter"])) is not None:
        warnings.warn(message, stacklevel=2)
    if not 0.0 <= args.control_start < args.duration:
        raise GearWhineError(f"--control-start {args.control_start!r} must be in [0, "
                             f"{args.duration:g}) s (the run's duration)")
    # A wrong model of S is the rig's (its identification), so it comes with the
    # parameter file's fxlms_node section, as on the graph; the controller from options.
    section = _sections(getattr(args, "config", None)).get("fxlms_node", {})
    model_error = {k: section[k] for k in ("path_gain_error", "path_phase_error")
                   if k in section}
    weight_map = None
    if getattr(args, "weight_map", None):
        from gear_whine_ros.control.weight_map import load_weight_map

        weight_map = load_weight_map(args.weight_map)
    return Control(FxlmsConfig(error_signal=signal, **model_error, **_fxlms_options(args)),
                   path, start_time=args.control_start, weight_map=weight_map)


def _fxlms_options(args: argparse.Namespace) -> dict:
    """The FxlmsConfig fields the options of _fxlms_arguments set (the rest: defaults)."""
    options = {"step_size": args.step_size, "leakage": args.leakage,
               "output_limit": args.output_limit,
               "harmonics": None if args.harmonics is None else tuple(args.harmonics)}
    return {name: value for name, value in options.items() if value is not None}


def _warn_operating_point(table: str, run: dict[str, float], tolerance: float = 1e-9) -> None:
    """Warn if the table's header names another operating point than the run's."""
    from gear_whine_ros.offline.identification import operating_point_of

    recorded = operating_point_of(table)
    differs = [f"{k} {v:g} (run: {run[k]:g})" for k, v in recorded.items()
               if k in run and abs(run[k] - v) > tolerance * max(abs(v), 1.0)]
    if differs:
        warnings.warn(f"secondary path {table} was identified at another operating point: "
                      f"{'; '.join(differs)}; identify one for this run (gear-whine identify)",
                      stacklevel=3)


def _warn_command_path(table: str, blocks: bool) -> None:
    """Warn if the table holds the other transport's command path."""
    from gear_whine_ros.control.secondary_path import command_path_mismatch

    if (message := command_path_mismatch(table, blocks)) is not None:
        warnings.warn(message, stacklevel=3)


def _whatif(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.contract.error_signals import CONTROLLERS
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.control.secondary_path import load_secondary_path
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.rig.transport import Transport
    from gear_whine_ros.studies.recorded_settings import pick
    from gear_whine_ros.studies.whatif import read_recording, what_if
    from gear_whine_ros.studies.whatif_report import figure, format_table

    signal = args.error_signal or (CONTROLLERS[args.controller] if args.controller else None)
    recording = read_recording(args.bag, signal, _configured_teeth(args.config))
    recorded = recording.fxlms or {}
    if signal is not None:
        pick("error_signal", signal, recorded.get("error_signal"))
    if recorded.get("weight_map") is not None:
        warnings.warn("the run's FxLMS had a weight map; the what-if predicts from the "
                      "adapted weights alone, without it", stacklevel=1)
    # The recorded run's settings unless the command line gives others (then said).
    options = {name: pick(name, given, recorded.get(name), unit) for name, given, unit in (
        ("step_size", args.step_size, "1/s"), ("leakage", args.leakage, "1/s"),
        ("output_limit", args.output_limit, "N m"),
        ("harmonics", None if args.harmonics is None else list(args.harmonics), ""))}
    options = {k: (tuple(v) if k == "harmonics" else v) for k, v in options.items()
               if v is not None}
    config = FxlmsConfig(error_signal=recording.error_signal, **options)
    if args.transport is None and args.block_size is None and "transport" in recorded:
        kind = recorded["transport"]
        transport = (Transport(transport=kind) if kind == "samples"
                     else Transport(transport=kind, block_size=recorded["block_size"]))
    else:
        transport = _transport(args)
    table = args.secondary_path or str(secondary_path_file(recording.error_signal,
                                                           transport.blocks))
    if recorded.get("secondary_path") not in (None, "", Path(table).name):
        warnings.warn(f"the run's FxLMS used the table {recorded['secondary_path']}, the "
                      f"what-if uses {table} (--secondary-path)", stacklevel=1)
    path = load_secondary_path(table)
    _warn_command_path(table, transport.blocks)
    result = what_if(recording, config, path, args.control_start, args.start, args.end,
                     transport)
    # Measured from the bag, not set: a percent off is the same operating point.
    _warn_operating_point(table, {"mesh_frequency": result.mesh_frequency,
                                  "sensor_rate": 1.0 / recording.period}, tolerance=0.01)
    print(format_table(result, table))
    if args.out:
        print(f"figure {figure(result, Path(args.out))}")
    return 0


def _rig(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.graph.rig_launcher import run_rig
    from gear_whine_ros.studies.rig_report import findings, format_findings

    if args.check_realtime:
        return _check_realtime(Path(args.out) if args.out else None)
    missing = [flag for flag, value in (("--controller", args.controller),
                                        ("--duration", args.duration), ("--out", args.out))
               if value is None]
    if missing:
        args.rig_parser.error(f"the following arguments are required: {', '.join(missing)}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise GearWhineError(f"--domain-id {args.domain_id}: must be 0-232 (Fast DDS)")
    run = run_rig(args.controller, args.duration, Path(args.out), args.mode, args.rate,
                  Path(args.params) if args.params else None, args.domain_id,
                  echo=not args.quiet, foxglove=args.foxglove, transport=args.transport,
                  block_size=args.block_size, compose=args.compose,
                  namespace=args.namespace, profiles=_profiles(args),
                  weight_map=args.weight_map)
    failed = {name: code for name, code in run.exit_codes.items() if code not in (0, None)}
    if run.exit_codes.get("plant_node") != 0 or not run.bag.is_dir():
        print(f"rig: the plant stopped with exit code {run.exit_codes.get('plant_node')}; "
              f"logs in {run.out / 'logs'}", file=sys.stderr)
        return 1
    result = findings(run)
    print(format_findings(run, result))
    if result.missing or failed:
        if failed:
            print(f"rig: exit codes {failed}; logs in {run.out / 'logs'}", file=sys.stderr)
        return 1
    return 0


def _check_realtime(out) -> int:
    """`rig --check-realtime`: the host's lines, then the verdict of the run in `out`."""
    import json

    from gear_whine_ros.core.realtime_host import LABEL, host_report
    from gear_whine_ros.rig.plant_options import PlantOptions
    from gear_whine_ros.rig.realtime import verdict
    from gear_whine_ros.rig.realtime_options import RealtimeOptions

    plant, controllers = PlantOptions(), RealtimeOptions()
    print("\n".join(host_report({"plant_node": plant.realtime_cpu,
                                 "pid_node, fxlms_node (a drive's frames too)":
                                 controllers.realtime_cpu}, plant.realtime_priority)))
    if out is None:
        return 0
    path = out / "plant_summary.json"
    try:
        summary = json.loads(path.read_text())
        timing, rate = summary.get("timing"), float(summary["sensor_rate_hz"])
    except OSError as exc:
        raise GearWhineError(f"{path}: {exc.strerror}") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise GearWhineError(f"{path}: not a plant summary ({exc})") from None
    if not isinstance(timing, dict):
        print(f"{'last run':{LABEL}s}{out}: {summary.get('mode', '?')}, not a real-time run")
        return 0
    try:
        line = verdict(timing, rate)
    except (KeyError, TypeError, ValueError) as exc:
        raise GearWhineError(f"{path}: its timing lacks {exc}") from None
    print(f"{'last run':{LABEL}s}{out}: {line}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.studies.reproduce import run_study, write

    params, _ = _load(args.config, {})
    study = run_study(Path(args.out), params)
    path = write(study, Path(args.out))
    print(path.read_text())
    print(f"report {path}; wall time {study.wall_time:.1f} s")
    return 0


def _robustness(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.studies.robustness import load_preset, run_robustness
    from gear_whine_ros.studies.robustness_report import write

    if not 1 <= args.workers <= 64:
        raise GearWhineError(f"--workers {args.workers}: must be 1-64")
    preset = load_preset(Path(args.preset) if args.preset else None)
    study = run_robustness(Path(args.out), preset, workers=args.workers,
                           log=lambda line: print(line, flush=True))
    path = write(study, Path(args.out))
    print(path.read_text())
    print(f"report {path}; wall time {study.wall_time:.1f} s")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.studies.sweep import format_table, grid, run_sweep

    cells = grid(args.mesh_frequencies, args.loads, args.controllers)
    result = run_sweep(cells, Path(args.out), workers=args.workers or 2,
                       scheduler=args.scheduler,
                       serial=args.serial, log=lambda line: print(line, flush=True))
    print(format_table(result))
    print(f"results {Path(args.out) / 'results.csv'}; heatmaps {Path(args.out) / 'heatmaps'}")
    print(f"ran {result.ran} of {len(cells)} cells ({result.workers}) in "
          f"{result.wall_time:.1f} s")
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.studies import analysis, order_tracking
    params, _ = _load(args.config, {})  # the rig's modes in the figures
    data = analysis.load(args.bag, _configured_teeth(args.config))
    result = analysis.analyse(data, args.start, args.end)
    print(f"bag {args.bag}")
    print(result.table())
    if args.out:
        for path in analysis.figures({Path(args.bag).name: data},
                                     {Path(args.bag).name: result.window}, Path(args.out)):
            print(f"figure {path}")
    if args.baseline or order_tracking.is_non_stationary(data):
        _track_orders(args, params, data)
    return 0


def _track_orders(args: argparse.Namespace, params, data) -> None:
    """analyze's order tracking: a run-up (or a controlled run against its twin)."""
    from pathlib import Path

    from gear_whine_ros.physics.geometry import gear_geometry
    from gear_whine_ros.physics.linear_model import natural_frequencies
    from gear_whine_ros.physics.mesh_stiffness import mesh_stiffness
    from gear_whine_ros.studies import analysis, order_tracking

    lo, hi = order_tracking.speed_range(data)
    print(f"\norder tracking: mesh {lo:.1f}-{hi:.1f} Hz "
          f"({lo * 60 / data.teeth_gear:.0f}-{hi * 60 / data.teeth_gear:.0f} rpm)")
    tracks = {Path(args.bag).name: order_tracking.order_track(data)}
    runs = {Path(args.bag).name: data}
    attenuation = None
    if args.baseline:
        base = analysis.load(args.baseline, _configured_teeth(args.config))
        tracks[Path(args.baseline).name] = order_tracking.order_track(base)
        runs[Path(args.baseline).name] = base
        step = _recorded_step_size(args, data)
        attenuation = order_tracking.attenuation_vs_speed(
            tracks[Path(args.bag).name], tracks[Path(args.baseline).name], args.signal,
            time_constant=2.0 / step)  # the FxLMS's (control/fxlms.py)
        print(order_tracking.table(attenuation))
    if args.out:
        stiffness = mesh_stiffness(params, gear_geometry(params)).mean
        modes = natural_frequencies(params, stiffness)[0][1:]  # the first is the rotation
        for path in order_tracking.figures(tracks, runs, Path(args.out), args.signal, modes,
                                           attenuation):
            print(f"figure {path}")


def _map(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.contract.error_signals import CONTROLLERS
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.control.secondary_path import load_secondary_path
    from gear_whine_ros.core.errors import InputFileError
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.offline.simulate import Control
    from gear_whine_ros.studies.map_learning import learn_map

    out = Path(args.out)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputFileError(f"--out {out}: parent directory does not exist")
    if out.is_dir():  # refused before the sweep, not after it
        raise InputFileError(f"--out {out}: is a directory, give the map's file name")
    params, gains = _load(args.config, {})
    transport = _transport(args)
    signal = args.error_signal or CONTROLLERS[args.controller]
    table = args.secondary_path or str(secondary_path_file(signal, transport.blocks))
    _warn_command_path(table, transport.blocks)
    control = Control(FxlmsConfig(error_signal=signal, **_fxlms_options(args)),
                      load_secondary_path(table))
    learned = learn_map(params, control, args.low, args.high, args.rate, args.bin,
                        args.converged_db, gains, transport, progress=not args.quiet,
                        **_hardware(args.config))
    m = learned.weight_map
    learned.weight_map.write(out)
    print(f"map {out}: {signal}, orders {' '.join(map(str, m.orders))}, mesh "
          f"{m.frequency[0]:.1f}-{m.frequency[-1]:.1f} Hz, {learned.kept_bins} of "
          f"{learned.bins} bins of {args.bin:g} Hz ({learned.converged_blocks} of "
          f"{learned.blocks} blocks converged within {args.converged_db:g} dB), at "
          f"{m.load_torque:g} N m; {learned.duration:.1f} s simulated in "
          f"{learned.wall_time:.1f} s")
    return 0


def _configured_teeth(config: str | None) -> int | None:
    """teeth_gear as a parameter file sets it (any section), None where it does not: the
    bag's /rig/config then holds."""
    if config is None:
        return None
    sections = _sections(config)
    given = [section["teeth_gear"] for section in sections.values()
             if isinstance(section, dict) and "teeth_gear" in section]
    if not given:
        return None
    params, _ = _load(config, {})
    return params.teeth_gear


def _recorded_step_size(args: argparse.Namespace, data) -> float:
    """The controlled run's step size: the option's, else the bag's, else the default."""
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.studies.recorded_settings import pick

    recorded = data.fxlms["step_size"] if data.fxlms else None
    step = pick("step_size", args.step_size, recorded, "1/s")
    if step is None:
        step = FxlmsConfig().step_size
        warnings.warn(f"bag {args.bag} records no /fxlms/config: the tracking estimate assumes "
                      f"the default step size {step:g} 1/s (--step-size)", stacklevel=1)
    return float(step)


def _identify(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gear_whine_ros.contract.error_signals import CONTROLLERS
    from gear_whine_ros.core.errors import InputFileError
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.offline.identification import ChirpSettings, describe, identify, sine_dwell

    params, gains = _load(args.config, {})
    transport = _transport(args)
    signals = (ERROR_SIGNAL_CHOICES if args.error == "all"
               else (CONTROLLERS.get(args.error, args.error),))
    out = Path(args.out)
    if args.error == "all" and not out.is_dir():
        raise InputFileError(f"--out {out}: must be an existing directory for --error all")
    if args.error != "all" and not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputFileError(f"--out {out}: parent directory does not exist")
    settings = ChirpSettings()
    hardware = _hardware(args.config)
    paths = identify(params, gains, settings, signals, transport, **hardware)
    for name, path in paths.items():
        file = (secondary_path_file(name, transport.blocks, out) if args.error == "all"
                else out)
        path.save(file, comment=describe(params, settings, transport, **hardware))
        print(f"{name} -> {file}")
        for h in (1, 2, 3):
            f = h * params.mesh_frequency
            s = path(f)
            dwell = sine_dwell(params, name, h, gains=gains, transport=transport,
                               **hardware)
            i = int(abs(path.frequency - f).argmin())
            print(f"  order {h} ({f:g} Hz): |S| {abs(s):.5g}, "
                  f"{math.degrees(cmath.phase(s)):7.2f} deg, coherence {path.coherence[i]:.4f}; "
                  "sine dwell "
                  f"{20 * math.log10(abs(s) / abs(dwell)):+.3f} dB, "
                  f"{math.degrees(cmath.phase(s / dwell)):+.2f} deg")
    return 0


def _stiffness(args: argparse.Namespace) -> int:
    import numpy as np

    from gear_whine_ros.core.errors import InputFileError
    from gear_whine_ros.physics.geometry import gear_geometry
    from gear_whine_ros.physics.mesh_stiffness import mesh_stiffness

    params, _ = _load(args.config, {})
    table = mesh_stiffness(params, gear_geometry(params))
    theta, k = table.table(args.points)
    try:
        np.savetxt(args.out, np.column_stack([theta, k]), delimiter=",",
                   header="theta_g [rad], K_m [N/m]", fmt="%.12e")
    except OSError as exc:
        raise InputFileError(f"--out {args.out}: {exc.strerror}") from None
    print(f"wrote {args.points} rows to {args.out} (mean K_m {table.mean:.4e} N/m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
