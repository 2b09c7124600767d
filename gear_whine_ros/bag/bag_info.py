"""`gear-whine bag info BAG`: what `ros2 bag info` shows, for any bag this project reads."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from gear_whine_ros.bag.bag_reader import Bag, read_bag
from gear_whine_ros.core.errors import InputFileError


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _time(ns: int) -> str:
    stamp = datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%b %d %Y %H:%M:%S")
    return f"{stamp}.{ns % 1_000_000_000:09d} ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def describe(bag: Bag) -> str:
    """The info text of a bag read with read_bag (strictly or salvaged)."""
    start = int(bag.time_ns.min()) if len(bag.time_ns) else 0
    end = int(bag.time_ns.max()) if len(bag.time_ns) else 0
    width = max((len(t) for t in bag.topics), default=0)
    refusals = [f"{f.path.name}: {f.refusal}" for f in bag.files if f.refusal]
    if bag.finished and not bag.problems:
        state = "complete"
    else:
        way_out = (f"`bag repair` cannot repair it: {'; '.join(refusals)}" if refusals
                   else f"`gear-whine bag repair {bag.path}`")
        state = ("NOT INTACT (unfinished or damaged): "
                 + "; ".join(bag.problems or ["no metadata.yaml"]) + f" ({way_out})")
    lines = [
        f"Files:             {', '.join(f.path.name for f in bag.files)}",
        f"Bag size:          {_size(sum(f.size for f in bag.files))}",
        "Storage id:        mcap",
        f"State:             {state}",
        f"Duration:          {(end - start) / 1e9:.9f}s",
        f"Start:             {_time(start)}",
        f"End:               {_time(end)}",
        f"Messages:          {len(bag.time_ns)}",
        f"Chunks:            {sum(len(f.chunks) for f in bag.files)}",
        "Topic information:" + ("" if bag.topics else " (none)"),
    ]
    lines += [f"  Topic: {t.name:<{width}} | Type: {t.msgtype} | Count: {t.count} | "
              f"Serialization Format: {t.message_encoding}" for t in bag.topics.values()]
    return "\n".join(lines)


def info(path: str | Path) -> tuple[str, bool]:
    """The info text and whether the bag is complete (an incomplete one is salvaged)."""
    try:
        bag = read_bag(path)  # strict: intact and consistent with its metadata.yaml
    except InputFileError as exc:
        try:
            bag = read_bag(path, strict=False)  # what can be salvaged, and what is wrong
        except InputFileError:
            raise exc from None
        if bag.finished:  # the files are intact: the inconsistency is in metadata.yaml
            bag.files[0].problems.append(str(exc))
    return describe(bag), bag.finished and not bag.problems
