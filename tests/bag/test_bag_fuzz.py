"""Fuzzing the bag reading path: truncated and byte-flipped bags all end in the clean
error (InputFileError, one line), never another exception, a hang or wrong data.

The .mcap file is covered by CRCs (chunks, data section, summary) and structural
checks, so every truncation and every flipped byte there must be refused. A flip in
metadata.yaml may land in a field no reader can check (a QoS depth, a comment's
whitespace); there the outcome must be the clean error or exactly the original data.
The cases are a fixed, seeded set (repeatable in CI) plus hypothesis's own.
"""

from __future__ import annotations

import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gear_whine_ros.bag.mcap_reader import read_mcap
from gear_whine_ros.bag.rig_bag import read_rig_bag
from gear_whine_ros.errors import InputFileError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.simulate import simulate

SEED = 20261213
TRUNCATIONS = 200  # evenly spread cut points, plus every record boundary
FLIPS = 400  # evenly spread byte positions, each XORed with a seeded non-zero byte
METADATA_FLIPS = 150


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("fuzz") / "rig"
    simulate(RigParameters(), 0.12, out=path, progress=False)  # 2 chunks, a summary
    return path, read_rig_bag(path)


def _same_data(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for topic, fields in a.items():
        for key, value in fields.items():
            other = b[topic].get(key)
            if isinstance(value, np.ndarray):
                if not (isinstance(other, np.ndarray) and np.array_equal(value, other)):
                    return False
            elif isinstance(value, dict):
                if value.keys() != other.keys() or not all(
                        np.array_equal(value[k], other[k]) for k in value):
                    return False
            elif value != other:
                return False
    return True


def _outcome(bag: Path, original_data: dict) -> str:
    """'error' (the clean one), 'same' (read the original data) or 'WRONG: ...'."""
    try:
        data = read_rig_bag(bag)
    except InputFileError as exc:
        return "error" if "\n" not in str(exc) and str(exc) else f"WRONG: message {exc!r}"
    except Exception as exc:  # what this test looks for
        return f"WRONG: {type(exc).__name__}: {exc}"
    return "same" if _same_data(data, original_data) else "WRONG: other data"


def _mutant(original: Path, where: Path, name: str, content: bytes) -> Path:
    shutil.copytree(original, where)
    (where / name).write_bytes(content)
    return where


def _record_boundaries(mcap: bytes) -> list[int]:
    """Offsets of every record start in the file (and the closing magic)."""
    import struct

    pos, out = 8, [8]
    while pos + 9 <= len(mcap):
        _, length = struct.unpack_from("<BQ", mcap, pos)
        pos += 9 + length
        out.append(pos)
        if mcap[pos:] == mcap[:8]:
            break
    return out


def test_every_truncated_and_flipped_mcap_is_a_clean_error(original, tmp_path: Path) -> None:
    bag, data = original
    mcap = (bag / "rig.mcap").read_bytes()
    rng = random.Random(SEED)
    cuts = sorted({*np.linspace(0, len(mcap) - 1, TRUNCATIONS).astype(int).tolist(),
                   *(b + d for b in _record_boundaries(mcap) for d in (-1, 0, 1)
                     if 0 <= b + d < len(mcap))})
    flips = np.linspace(0, len(mcap) - 1, FLIPS).astype(int).tolist()
    outcomes: dict[str, int] = {}
    wrong = []
    for i, cut in enumerate(cuts):
        case = _mutant(bag, tmp_path / f"cut{i}", "rig.mcap", mcap[:cut])
        result = _outcome(case, data)
        outcomes["truncated: " + result] = outcomes.get("truncated: " + result, 0) + 1
        if result != "error":
            wrong.append((f"cut at {cut}", result))
        shutil.rmtree(case)
    for i, pos in enumerate(flips):
        mutated = bytearray(mcap)
        mutated[pos] ^= rng.randrange(1, 256)
        case = _mutant(bag, tmp_path / f"flip{i}", "rig.mcap", bytes(mutated))
        result = _outcome(case, data)
        outcomes["flipped: " + result] = outcomes.get("flipped: " + result, 0) + 1
        if result != "error":
            wrong.append((f"flip at {pos}", result))
        shutil.rmtree(case)
    print(f"\nmcap fuzz: {len(cuts)} truncations + {len(flips)} flips of a {len(mcap)}-byte "
          f"file: {outcomes}")
    assert not wrong, wrong[:10]


def test_flipped_metadata_is_a_clean_error_or_the_same_data(original, tmp_path: Path) -> None:
    bag, data = original
    meta = (bag / "metadata.yaml").read_bytes()
    rng = random.Random(SEED + 1)
    outcomes: dict[str, int] = {}
    for i, pos in enumerate(np.linspace(0, len(meta) - 1, METADATA_FLIPS).astype(int)):
        mutated = bytearray(meta)
        mutated[pos] ^= rng.randrange(1, 256)
        case = _mutant(bag, tmp_path / f"meta{i}", "metadata.yaml", bytes(mutated))
        result = _outcome(case, data)
        outcomes[result] = outcomes.get(result, 0) + 1
        assert not result.startswith("WRONG"), (pos, result)
        shutil.rmtree(case)
    print(f"\nmetadata fuzz: {METADATA_FLIPS} flips of {len(meta)} bytes: {outcomes}")


@settings(max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(min_value=0), flips=st.lists(
    st.tuples(st.integers(min_value=0), st.integers(1, 255)), max_size=4))
def test_hypothesis_mutations_are_a_clean_error_or_the_same_data(original, tmp_path: Path,
                                                                 cut: int, flips) -> None:
    bag, _ = original
    mcap = bytearray((bag / "rig.mcap").read_bytes())
    for pos, mask in flips:
        mcap[pos % len(mcap)] ^= mask
    content = bytes(mcap[: len(mcap) - cut % 64]) if cut % 3 == 0 else bytes(mcap)
    path = tmp_path / "mutant.mcap"
    path.write_bytes(content)
    try:
        read_mcap(path)  # the bare file: the same reader without metadata.yaml
    except InputFileError as exc:
        assert "\n" not in str(exc)
        return
    assert content == (bag / "rig.mcap").read_bytes()  # only the unmutated file reads


def test_the_cli_reports_a_corrupt_bag_in_one_line_with_exit_2(original, tmp_path: Path) -> None:
    bag, _ = original
    mcap = (bag / "rig.mcap").read_bytes()
    case = _mutant(bag, tmp_path / "cut", "rig.mcap", mcap[: len(mcap) // 2])
    for command in (["analyze", str(case)], ["replay", str(case)]):
        run = subprocess.run([sys.executable, "-m", "gear_whine_ros", *command],
                             capture_output=True, text=True, timeout=120, check=False)
        assert run.returncode == 2, run.stderr
        assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr
        assert "repair" in run.stderr


REPAIR_CASES = 120


def test_repair_and_info_of_mutated_bags_end_in_a_clean_error_or_an_intact_bag(
        original, tmp_path: Path) -> None:
    from gear_whine_ros.bag.bag_info import info
    from gear_whine_ros.bag.bag_reader import read_bag
    from gear_whine_ros.bag.repair import repair

    bag, _ = original
    mcap = (bag / "rig.mcap").read_bytes()
    rng = random.Random(SEED + 2)
    outcomes: dict[str, int] = {}
    for i in range(REPAIR_CASES):
        mutated = bytearray(mcap)
        if i % 2:
            mutated = mutated[: rng.randrange(len(mcap))]
        for _ in range(rng.randrange(1, 4)):
            if mutated:
                mutated[rng.randrange(len(mutated))] ^= rng.randrange(1, 256)
        case = _mutant(bag, tmp_path / f"repair{i}", "rig.mcap", bytes(mutated))
        for name, tool in (("info", info), ("repair", repair)):
            try:
                tool(case)
            except InputFileError as exc:
                assert "\n" not in str(exc)
                result = "clean error"
            else:
                result = "ok"
            outcomes[f"{name}: {result}"] = outcomes.get(f"{name}: {result}", 0) + 1
        if result == "ok":
            read_bag(case)  # a repair that succeeds leaves an intact bag
        shutil.rmtree(case)
    print(f"\nrepair fuzz: {REPAIR_CASES} mutated bags: {outcomes}")
    assert outcomes.get("repair: ok", 0) > REPAIR_CASES // 2  # most damage is repairable
