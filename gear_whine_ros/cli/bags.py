"""The bag commands of gear-whine: `replay`, `bag info`, `bag repair`."""

from __future__ import annotations

import argparse
import os

from gear_whine_ros.cli.args import non_negative_float, positive_float
from gear_whine_ros.core.errors import GearWhineError


def add_parsers(sub) -> None:
    play = sub.add_parser(
        "replay", help="play a bag back onto the ROS graph (as ros2 bag play)",
        description="Publish a bag's messages with their recorded timing scaled by the rate "
                    "(this project's bags and standard rosbag2 MCAP bags).")
    play.add_argument("bag", help="rosbag2 directory or .mcap file")
    play.add_argument("--rate", "-r", type=positive_float, default=1.0,
                      help="playback speed (default 1)")
    play.add_argument("--loop", "-l", action="store_true", help="play again from the start")
    play.add_argument("--topics", nargs="+", metavar="T", default=(), help="only these topics")
    play.add_argument("--start-offset", type=non_negative_float, default=0.0, metavar="S",
                      help="skip the first S seconds of the bag")
    play.add_argument("--playback-duration", type=non_negative_float, default=0.0, metavar="S",
                      help="play S seconds of bag time (default: to the end)")
    play.add_argument("--clock", type=positive_float, nargs="?", const=40.0, default=0.0,
                      metavar="HZ",
                      help="publish /clock from the bag time at HZ (default 40 when given)")
    play.add_argument("--remap", nargs="+", metavar="OLD:=NEW", default=(),
                      help="publish topic OLD as NEW")
    play.add_argument("--wait-for-subscribers", type=non_negative_float, default=1.0, metavar="S",
                      help="wait up to S seconds for a subscriber on every topic (default 1)")
    play.add_argument("--domain-id", type=int, metavar="N",
                      help="ROS_DOMAIN_ID, 0-232 (default: the environment's)")

    bag = sub.add_parser("bag", help="bag tools: info, repair",
                         description="Inspect or repair rosbag2 (MCAP) bags.")
    tools = bag.add_subparsers(dest="bag_command", required=True, metavar="TOOL")
    info = tools.add_parser("info", help="duration, start/end, per-topic type and count")
    info.add_argument("bag", help="rosbag2 directory or .mcap file")
    repair = tools.add_parser("repair", help="finalise a bag whose recorder was killed",
                              description="Keep every complete chunk, write the summary, "
                                          "index and metadata.yaml; the original file is "
                                          "kept as .orig.")
    repair.add_argument("bag", help="rosbag2 directory or .mcap file")


def replay(args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter

    from gear_whine_ros.replay_node import ReplayNode
    from gear_whine_ros.ros.runtime import run_node

    if args.domain_id is not None:
        if not 0 <= args.domain_id <= 232:
            raise GearWhineError(f"--domain-id {args.domain_id}: must be 0-232 (Fast DDS)")
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    overrides = [
        Parameter("bag", value=str(args.bag)),
        Parameter("rate", value=float(args.rate)),
        Parameter("loop", value=bool(args.loop)),
        Parameter("start_offset", value=float(args.start_offset)),
        Parameter("playback_duration", value=float(args.playback_duration)),
        Parameter("clock", value=float(args.clock)),
        Parameter("wait_for_subscribers", value=float(args.wait_for_subscribers)),
    ]
    if args.topics:
        overrides.append(Parameter("topics", Parameter.Type.STRING_ARRAY, list(args.topics)))
    if args.remap:
        overrides.append(Parameter("remap", Parameter.Type.STRING_ARRAY, list(args.remap)))
    return run_node(lambda: ReplayNode(parameter_overrides=overrides), "gear-whine replay", [])


def bag(args: argparse.Namespace) -> int:
    if args.bag_command == "info":
        from gear_whine_ros.bag.bag_info import info

        text, complete = info(args.bag)
        print(text)
        return 0 if complete else 1
    from gear_whine_ros.bag.repair import repair

    print(repair(args.bag).summary())
    return 0


COMMANDS = {"replay": replay, "bag": bag}
