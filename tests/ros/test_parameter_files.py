"""Parameter files are read as rcl reads them: rcl itself, through rclpy, is the oracle.

For every file (or files, given in order) of the corpus, the pre-check of the nodes'
main() (runtime.check_parameter_files) must refuse it exactly when rclpy.init refuses
it, and config.node_parameters / load_parameter_file must give each node what rcl gives
a node of that name and namespace (the overrides it hands the node).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node

from gear_whine_ros.core.config import load_parameter_files, node_parameters, parse_parameter_files
from gear_whine_ros.core.errors import GearWhineError, ParameterError
from gear_whine_ros.graph.plan import NODE_NAMES, parameter_files
from gear_whine_ros.ros.runtime import check_parameter_files
from tests.support import ROS_DOMAINS

DOMAIN_ID = ROS_DOMAINS.new()  # no node talks here
ASKED = ("plant_node", "pid_node")  # the nodes rcl is asked about, in each namespace
NAMESPACES = ("/", "/rig1", "/rig1/sub")
FQNS = tuple(f"{ns.rstrip('/')}/{node}" for ns in NAMESPACES for node in ASKED)

P = "ros__parameters"
LONG = "a" * 255  # rmw's longest node name; a namespace token may have 244 characters
BOOL_WORDS = ("Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON",
              "N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF",
              "tRue", "yES")

# id -> the texts of the files, given to rcl in this order (a str is one file)
CORPUS: dict[str, str | bytes | tuple[str | bytes, ...]] = {
    # node names: plain, absolute, namespaced, nested namespaces, wildcards
    "plain": f"plant_node:\n  {P}:\n    kp: 1\npid_node:\n  {P}:\n    kp: 2\n",
    "absolute": f"/plant_node:\n  {P}:\n    kp: 1\n",
    "namespaced": f"/rig1/plant_node:\n  {P}:\n    kp: 1\nrig1/pid_node:\n  {P}:\n    kp: 2\n",
    "nested namespace": f"rig1:\n  plant_node:\n    {P}:\n      kp: 1\n"
                        f"  pid_node:\n    {P}:\n      kp: 2\n",
    "nested two levels": f"rig1:\n  sub:\n    plant_node:\n      {P}:\n        kp: 1\n",
    "nested absolute": f"/rig1:\n  /plant_node:\n    {P}:\n      kp: 1\n",
    "nested slash end": f"rig1/:\n  plant_node:\n    {P}:\n      kp: 1\n",
    "nested then flat": f"rig1:\n  sub/plant_node:\n    {P}:\n      kp: 1\n"
                        f"  pid_node:\n    {P}:\n      kp: 2\n",
    "node after params": f"plant_node:\n  {P}:\n    kp: 1\n  pid_node:\n    {P}:\n      kp: 2\n",
    "all": f"/**:\n  {P}:\n    kp: 1\n",
    "all bare": f"'**':\n  {P}:\n    kp: 1\n",
    "one token": f"/*:\n  {P}:\n    kp: 1\n",
    "one token bare": f"'*':\n  {P}:\n    kp: 1\n",
    "any namespace": f"/**/plant_node:\n  {P}:\n    kp: 1\n",
    "one namespace": f"/*/plant_node:\n  {P}:\n    kp: 1\n",
    "in rig1": f"/rig1/*:\n  {P}:\n    kp: 1\n",
    "under rig1": f"rig1/**:\n  {P}:\n    kp: 1\n",
    "deep wildcard": f"/**/sub/*:\n  {P}:\n    kp: 1\n/*/*/pid_node:\n  {P}:\n    kd: 1\n",
    "nested wildcard": f"'**':\n  plant_node:\n    {P}:\n      kp: 1\n",
    "other nodes only": f"/other_node:\n  {P}:\n    kp: 1\n/rig2/**:\n  {P}:\n    ki: 1\n",
    "longest names": f"{LONG}:\n  {P}:\n    kp: 1\n/{'b' * 244}/plant_node:\n  {P}:\n"
                     "    kp: 2\n",
    # precedence: the order of the sections' first appearance, later values win
    "wildcard first": f"/**:\n  {P}:\n    kp: 1\n    ki: 1\nplant_node:\n  {P}:\n    kp: 2\n",
    "wildcard last": f"plant_node:\n  {P}:\n    kp: 2\n/**:\n  {P}:\n    kp: 1\n",
    "same name twice": f"plant_node:\n  {P}:\n    kp: 1\n/**:\n  {P}:\n    kp: 2\n"
                       f"plant_node:\n  {P}:\n    kp: 3\n",
    "spellings of a name": f"plant_node:\n  {P}:\n    kp: 1\n/plant_node:\n  {P}:\n    kp: 2\n",
    "duplicate key": f"plant_node:\n  {P}:\n    kp: 1\n    kp: 2\n",
    "type change": f"plant_node:\n  {P}:\n    kp: 1\n    kp: abc\n    ki: abc\n    ki: 1\n"
                   "    kd: [1]\n    kd: 2\n",
    "files later win": (f"/**:\n  {P}:\n    kp: 1\nplant_node:\n  {P}:\n    ki: 1\n",
                        f"/**:\n  {P}:\n    kp: 2\n    ki: 2\n"),
    "type change across files": (f"plant_node:\n  {P}:\n    kp: 5\n",
                                 f"plant_node:\n  {P}:\n    kp: five\n"),
    "scalar params after a file": (f"plant_node:\n  {P}:\n    kp: 5\n",
                                   f"plant_node:\n  {P}: 7\n"),
    "stale index": (f"plant_node:\n  {P}:\n    x: 1\n",  # 5 lands past x, then y takes it
                    f"pid_node:\n  {P}:\n    p: 1\n    q: 2\nplant_node:\n  {P}: 5\n",
                    f"plant_node:\n  {P}:\n    y: []\n"),
    "stale index then more": (f"plant_node:\n  {P}:\n    x: 1\n",
                              f"pid_node:\n  {P}:\n    p: 1\n    q: 2\nplant_node:\n"
                              f"  {P}: 5\nplant_node:\n  {P}:\n    y: 1\n"),
    # values of every type
    "bools": f"plant_node:\n  {P}:\n" + "".join(
        f"    b{i}: {word}\n" for i, word in enumerate(BOOL_WORDS)),
    "integers": f"plant_node:\n  {P}:\n    a: 0\n    b: -0\n    c: +5\n    d: 0x1F\n"
                "    e: 0X1f\n    f: 017\n    g: 08\n    h: -0x10\n    i: 9223372036854775807\n"
                "    j: -9223372036854775808\n    k: 9223372036854775808\n    l: 1_000\n"
                "    m: 0x\n    n: 1e3\n    o: 0b101\n",
    "doubles": f"plant_node:\n  {P}:\n    a: 1.5\n    b: 1.\n    c: .5\n    d: -2.5e-3\n"
               "    e: 1E+3\n    f: .inf\n    g: -.Inf\n    h: +.INF\n    i: .nan\n    j: .NaN\n"
               "    k: inf\n    l: -Infinity\n    m: nan(1)\n    n: 0x1.8p1\n    o: 1e309\n"
               "    p: 1e-400\n    q: 4.9e-324\n    r: 0x1p-1074\n    s: 2.2250738585072014e-308\n"
               "    t: 5e\n    u: -.nan\n    v: 1.7976931348623157e308\n    w: 0.0e-999\n",
    "strings": f"plant_node:\n  {P}:\n    a: abc\n    b: '5'\n    c: \"true\"\n    d: !!str 5\n"
               "    e: !!str yes\n    f: null\n    g: ~\n    h: ''\n    i: \"a\\0b\"\n"
               "    j: |\n      two\n      lines\n    k: >-\n      folded\n      5\n"
               "    l: |-\n      7\n    m: !!int '5'\n    n: ! 5\n"
               "    o: !<tag:yaml.org,2002:str> 6\n    p: 'it''s'\n    q: \"\\u00e9\"\n"
               "    r: ' 5'\n    s: &anchor 9\n",
    "arrays": f"plant_node:\n  {P}:\n    a: [1, 2]\n    b: [1.5, -2.0]\n    c: [true, no]\n"
              "    d: [a, 'b', \"5\"]\n    e: []\n    f:\n      - 1\n      - 2\n    g: [[1, 2]]\n"
              "    h: [!!str 5, x]\n    i: [.inf, 1.0]\n",
    "array then key": f"plant_node:\n  {P}:\n    a: [[1, 2], 3]\n    b: 1\n",
    "mapping in array": f"plant_node:\n  {P}:\n    a: [{{x: 1}}]\n    b: 2\n",
    "nested parameters": f"plant_node:\n  {P}:\n    a:\n      b: 1\n      c:\n        d: 2\n"
                         "    e.f: 3\n    a.b: 4\n",
    "dotted then nested": f"plant_node:\n  {P}:\n    x:\n      a.b:\n        c: 1\n      d: 2\n"
                          "    y: 3\n",
    "empty nested": f"plant_node:\n  {P}:\n    a: {{}}\n    b: 1\n",
    "empty nested then node": f"plant_node:\n  {P}:\n    a: {{}}\n    pid_node:\n"
                              f"      {P}:\n        kp: 1\n",
    "flow": f"{{plant_node: {{{P}: {{kp: 1, ki: [1, 2]}}}}, pid_node: {{{P}: {{}}}}}}\n",
    "documents": f"plant_node:\n  {P}:\n    kp: 1\n---\npid_node:\n  {P}:\n    kp: 2\n...\n",
    "crlf": f"plant_node:\r\n  {P}:\r\n    kp: 1\r\n",
    "utf-16": f"plant_node:\n  {P}:\n    s: é\n".encode("utf-16"),
    "comments only": "# nothing here\n",
    "empty": "",
    "scalar document": "hello\n",
    "empty section": "plant_node: {}\n",
    "empty parameters": f"plant_node:\n  {P}: {{}}\n",
    "key starting like params": f"plant_node:\n  {P}_x:\n    kp: 1\n",
    "nul in a name": f"\"plant_node\\0junk\":\n  {P}:\n    kp: 1\n",
    "anchored section": f"plant_node: &a\n  {P}:\n    kp: 1\n",
    "quoted names": f"'plant_node':\n  \"{P}\":\n    'kp': 1\n",
    "rig files": tuple(p.read_text() for p in parameter_files("B")),
    "rig files none": tuple(p.read_text() for p in parameter_files("none")),
    # refused
    "not yaml": f"plant_node:\n  {P}:\n    kp: [1\n",
    "tab": f"plant_node:\n\t{P}:\n",
    "bad mapping": "a: b: c\n",
    "top sequence": "- just\n- a list\n",
    "sequence as section": "plant_node: [1]\n",
    "no params key": "plant_node:\n  kp: 1\n",
    "null section": "plant_node:\n",
    "scalar section": "plant_node: 5\n",
    "params at top": f"{P}:\n  kp: 1\n",
    "null params": f"plant_node:\n  {P}:\n",
    "scalar params": f"plant_node:\n  {P}: 5\n",
    "sequence params": f"plant_node:\n  {P}: [1, 2]\n",
    "null value": f"plant_node:\n  {P}:\n    kp:\n",
    "mixed array": f"plant_node:\n  {P}:\n    a: [1, x]\n",
    "int and double": f"plant_node:\n  {P}:\n    a: [1, 2.0]\n",
    "bool and int": f"plant_node:\n  {P}:\n    a: [true, 1]\n",
    "two arrays": f"plant_node:\n  {P}:\n    a: [[1], [2]]\n",
    "alias": f"plant_node:\n  {P}:\n    a: &x 1\n    b: *x\n",
    "merge key": f"base: &b {{kp: 1}}\nplant_node:\n  {P}:\n    <<: *b\n",
    "empty key": f"'':\n  {P}:\n    kp: 1\n",
    "empty parameter name": f"plant_node:\n  {P}:\n    '': 1\n",
    "dash in name": f"plant-node:\n  {P}:\n    kp: 1\n",
    "digit first": f"1plant:\n  {P}:\n    kp: 1\n",
    "partial wildcard": f"plant_*:\n  {P}:\n    kp: 1\n",
    "triple star": f"/***:\n  {P}:\n    kp: 1\n",
    "space in namespace": f"/rig 1/plant_node:\n  {P}:\n    kp: 1\n",
    "repeated slash": f"rig1//plant_node:\n  {P}:\n    kp: 1\n",
    "leading double slash": f"//plant_node:\n  {P}:\n    kp: 1\n",
    "trailing slash": f"plant_node/:\n  {P}:\n    kp: 1\n",
    "digit namespace": f"/1rig/plant_node:\n  {P}:\n    kp: 1\n",
    "nested absolute node": f"/rig1/:\n  /plant_node:\n    {P}:\n      kp: 1\n",
    "name too long": f"{LONG}a:\n  {P}:\n    kp: 1\n",
    "namespace too long": f"/{'b' * 245}/plant_node:\n  {P}:\n    kp: 1\n",
    "value outside params": f"plant_node:\n  {P}:\n    kp: 1\n  other: 2\n",
    "not utf-8": b"plant_node:\n  " + P.encode() + b":\n    s: \xff\xfe\x00\n",
    "complex key": f"? [a, b]\n: {P}\n",
    "digit key": f"1:\n  {P}:\n    kp: 1\n",
    "bad second file": (f"plant_node:\n  {P}:\n    kp: 1\n", "- a\n"),
}


@dataclass
class Verdict:
    """What one reader made of a corpus entry: refused (why), or each node's parameters."""

    refused: str | None = None
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)


def _write(directory: Path, name: str, texts: str | bytes | tuple[str | bytes, ...]
           ) -> list[Path]:
    paths = []
    for i, text in enumerate(texts if isinstance(texts, tuple) else (texts,)):
        path = directory / f"{name.replace(' ', '_')}.{i}.yaml"
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_bytes(text.encode())  # as written: no newline translation
        paths.append(path)
    return paths


def _ask_rcl(args: list[str]) -> Verdict:
    """rclpy.init with `args` in a context of its own; the overrides of a node per FQN."""
    context = Context()
    try:
        rclpy.init(context=context, args=args)
    except rclpy_implementation.RCLError as exc:
        return Verdict(refused=" ".join(str(exc).split()))
    try:
        verdict = Verdict()
        for fqn in FQNS:
            namespace, _, name = fqn.rpartition("/")
            node = Node(name, namespace=namespace or "/", context=context,
                        start_parameter_services=False, enable_rosout=False)
            # what rcl matched to this node: the values it would declare from the files
            verdict.nodes[fqn] = {n: p.value for n, p in node._parameter_overrides.items()}
            node.destroy_node()
        return verdict
    finally:
        rclpy.shutdown(context=context)


def _ask_ours(paths: list[Path]) -> Verdict:
    args = ["--ros-args", *(a for p in paths for a in ("--params-file", str(p)))]
    try:
        check_parameter_files(args)
    except GearWhineError as exc:
        return Verdict(refused=str(exc))
    sections = parse_parameter_files(paths)
    return Verdict(nodes={fqn: node_parameters(sections, fqn) for fqn in FQNS})


def _typed(value: Any) -> Any:
    """A value comparable with type (True is not 1) and NaN equal to NaN."""
    if isinstance(value, list):
        return [_typed(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return ("float", "nan")
    return (type(value).__name__, value)


def _typed_nodes(nodes: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {fqn: {k: _typed(v) for k, v in values.items()} for fqn, values in nodes.items()}


@pytest.fixture(scope="module")
def ros_environment() -> Iterator[None]:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
        patch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    directory = tmp_path_factory.mktemp("parameter_files")
    return {name: _write(directory, name, texts) for name, texts in CORPUS.items()}


@pytest.mark.parametrize("name", CORPUS)
def test_files_read_as_rcl_reads_them(ros_environment: None, corpus: dict[str, list[Path]],
                                      name: str) -> None:
    paths = corpus[name]
    rcl = _ask_rcl(["--ros-args", *(a for p in paths for a in ("--params-file", str(p)))])
    ours = _ask_ours(paths)
    assert (ours.refused is None) == (rcl.refused is None), (ours.refused, rcl.refused)
    if ours.refused is not None:
        assert "\n" not in ours.refused
        assert ours.refused.startswith("parameter file ")
        assert any(str(p) in ours.refused for p in paths), ours.refused
        return
    assert _typed_nodes(ours.nodes) == _typed_nodes(rcl.nodes)
    for namespace in NAMESPACES:  # the loader too, where every section is for its nodes
        try:
            loaded = load_parameter_files(paths, NODE_NAMES, namespace=namespace)
        except ParameterError as exc:
            assert "applies to none of the nodes" in str(exc)
            continue
        prefix = namespace.rstrip("/")
        assert _typed_nodes({f"{prefix}/{node}": loaded[node] for node in ASKED}) == \
            _typed_nodes({f"{prefix}/{node}": rcl.nodes[f"{prefix}/{node}"] for node in ASKED})


def test_corpus_has_both_verdicts_and_real_overrides(corpus: dict[str, list[Path]]) -> None:
    """The corpus exercises both sides: files rcl refuses and files giving nodes values."""
    refused = given = 0
    for paths in corpus.values():
        verdict = _ask_ours(paths)
        refused += verdict.refused is not None
        given += any(verdict.nodes.values())
    assert refused >= 30 and given >= 40, (refused, given)


@pytest.mark.parametrize("layout, accepted", [
    (("--params-file", "{bad}"), True),  # not a ROS argument: rcl leaves it to the program
    (("--ros-args", "--params-file", "{good}", "--", "--params-file", "{bad}"), True),
    (("--ros-args", "-p", "kp:=1", "--params-file", "{bad}"), False),
    (("--ros-args", "-p", "kp:=1", "--params-file", "{good}"), True),
    (("--ros-args", "--params-file", "{good}", "--ros-args", "--params-file", "{bad}"), False),
    (("--ros-args", "--params-file", "{good}", "--params-file", "{bad}"), False),
    (("--ros-args", "--params-file"), False),
    (("--ros-args", "--log-level", "info", "--params-file", "{good}"), True),
])
def test_the_parameter_files_are_the_ones_rcl_takes(ros_environment: None, tmp_path: Path,
                                                    layout: tuple[str, ...],
                                                    accepted: bool) -> None:
    good, bad = tmp_path / "good.yaml", tmp_path / "bad.yaml"
    good.write_text(f"plant_node:\n  {P}:\n    kp: 1\n")
    bad.write_text("- a\n")
    args = [a.format(good=good, bad=bad) for a in layout]
    rcl = _ask_rcl(args)
    assert (rcl.refused is None) == accepted, rcl.refused
    if accepted:
        check_parameter_files(args)
    else:
        with pytest.raises(GearWhineError, match=r"parameter file|--params-file"):
            check_parameter_files(args)
