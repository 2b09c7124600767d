"""Reading ROS 2 parameter files (``config/*.yaml``) exactly as rcl reads ``--params-file``.

The files are standard ``ros2 run ... --ros-args --params-file`` files:

    /**:
      ros__parameters:
        use_sim_time: true
    plant_node:
      ros__parameters:
        load_torque: 20.0
    rig1:
      pid_node:                # the same as a section named /rig1/pid_node
        ros__parameters:
          kp: 2.5

The parser below is rcl's (rcl_yaml_param_parser/src/parse.c: parse_file_events,
parse_key, parse_value, get_value; namespace.c) run on the same libyaml events, so a
file is refused exactly when rcl refuses it and values get rcl's types. Where rcl
releases differ (when a node's name leaves the namespace: RCL_KEEPS_NODE_NAME), it
follows the installed one. Files given
together fill one set of sections, as rcl's `--params-file` flags do.
A section's name says which nodes it applies to as rclpy matches it (rclpy's node.cpp,
_populate_node_parameters_from_rcl_params): a leading '/' is implied, '/*' stands for one
namespace token or node name, '/**' for any number of them; 'plant_node' and
'/plant_node' are two sections for one node. A node gets its sections in the order
their names first appear in the files, a later value of a parameter replacing an
earlier one.

For the project's nodes (load_parameter_file), a section that applies to none of them,
or a wildcard key that none of the nodes it applies to has, is an error naming the
file, the section and the key.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gear_whine_ros.core.errors import InputFileError, ParameterError

ROS_PARAMETERS = frozenset({"use_sim_time"})  # every ROS node has these
PARAMS_KEY = "ros__parameters"
STR_TAG = "tag:yaml.org,2002:str"
NODE_LEVEL, PARAMS_LEVEL = 1, 2  # rcl's map levels: node names, then parameters

# rcl's variant holds one value per type; the first set one in this order is the value
# (rcl_yaml_variant_copy, rclpy's _parameter_from_rcl_variant).
SLOTS = ("bool", "integer", "double", "string",
         "bool_array", "integer_array", "double_array", "string_array")
TRUE_WORDS = frozenset(("Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE",
                        "on", "On", "ON"))
FALSE_WORDS = frozenset(("N", "n", "no", "No", "NO", "false", "False", "FALSE",
                         "off", "Off", "OFF"))
SPECIAL_DOUBLES = frozenset((".nan", ".NaN", ".NAN", ".inf", ".Inf", ".INF",
                             "+.inf", "+.Inf", "+.INF", "-.inf", "-.Inf", "-.INF"))
TOKEN = "[A-Za-z0-9_]"
NODE_NAME_MAX = 255  # rmw/validate_node_name.h
NAMESPACE_MAX = 245  # rmw/validate_namespace.h: the topic limit 255 - 8, less 2


def _rcl_keeps_node_name() -> bool:
    """Whether the installed rcl keeps a node's name in the namespace until the node's
    mapping ends, as rcl_yaml_param_parser 10.1.3 (Kilted) does, rather than dropping it
    at its ros__parameters key, as 9.2.8 (Jazzy) does: a key after ros__parameters in a
    node's mapping then names a node inside it (plant_node/other), not beside it.
    Without the rcl wheels (a ROS-free use), the newer rule."""
    try:
        version = importlib.metadata.version("ros-rcl-yaml-param-parser")
    except importlib.metadata.PackageNotFoundError:
        return True
    return tuple(int(p) for p in re.findall(r"\d+", version)[:3]) >= (10, 1, 3)


RCL_KEEPS_NODE_NAME = _rcl_keeps_node_name()

# rcl converts a plain scalar with the C library's strtoll (base 0) and strtod: calling
# the same functions gives the same answer for every spelling (hex, octal, 'infinity',
# 'nan(...)', hex floats) and the same refusal on a range error (overflow, or an
# underflow that loses precision), where rcl keeps the text as a string.
_LIBC = ctypes.CDLL(None, use_errno=True)
_LIBC.strtoll.restype = ctypes.c_longlong
_LIBC.strtoll.argtypes = (ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p), ctypes.c_int)
_LIBC.strtod.restype = ctypes.c_double
_LIBC.strtod.argtypes = (ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p))


@dataclass
class Parameter:
    """One parameter of a section: its name, the file that last set it, rcl's value slots."""

    name: str
    origin: Path
    slots: dict[str, Any] = field(default_factory=dict)

    @property
    def value(self) -> Any:
        """The value a node gets; None where rcl has none (an empty array or mapping)."""
        return next((self.slots[s] for s in SLOTS if s in self.slots), None)


@dataclass
class Section:
    """A node name of the files (as written) and its parameters, in rcl's order."""

    name: str
    origin: Path
    parameters: list[Parameter] = field(default_factory=list)
    # Values rcl stores past the last parameter (a value right under ros__parameters,
    # written at an index left from before): the parameter added at that index takes them.
    spare: dict[int, dict[str, Any]] = field(default_factory=dict)

    def applies_to(self, fqn: str) -> bool:
        """Whether the node of fully qualified name `fqn` gets this section's parameters."""
        name = self.name if self.name.startswith("/") else f"/{self.name}"
        return re.fullmatch(name.replace("/*", f"(/{TOKEN}+)"), fqn) is not None


def parse_parameter_files(paths: Sequence[str | Path]) -> list[Section]:
    """The sections of `--params-file` files given in this order, as rcl builds them.

    One InputFileError or ParameterError names the file, the reason and the line of the
    first thing rcl would refuse.
    """
    sections: dict[str, Section] = {}
    for path in paths:
        _FileParser(Path(path), sections).parse()
    return list(sections.values())


def node_parameters(sections: Sequence[Section], fqn: str) -> dict[str, Any]:
    """The parameters rcl gives the node of fully qualified name `fqn` (/rig1/plant_node):
    those of every section that applies to it, a later value replacing an earlier one."""
    return {p.name: p.value for s in sections if s.applies_to(fqn) for p in s.parameters}


def load_parameter_files(paths: Sequence[str | Path], nodes: tuple[str, ...],
                         known: dict[str, set[str]] | None = None,
                         namespace: str = "/") -> dict[str, dict[str, Any]]:
    """Each node's parameters from `--params-file` files (in this order) in `namespace`.

    Without `known`, what rcl gives each node. known: the parameter names of each node;
    with it a key of a wildcard section goes only to the nodes that know it (where rcl
    gives it to all and a node ignores what it does not declare), and must be known to
    one of the nodes the section applies to.
    """
    sections = parse_parameter_files(paths)
    fqns = {node: qualified_name(namespace, node) for node in nodes}
    for section in sections:
        targets = [node for node in nodes if section.applies_to(fqns[node])]
        if not targets:
            raise ParameterError(
                f"parameter file {section.origin}: section '{section.name}' applies to "
                f"none of the nodes {', '.join(fqns.values())}")
        if known is None or "*" not in section.name:
            continue  # a node's own section is checked by the caller, who knows its node
        for parameter in section.parameters:
            if not any(_knows(known, node, parameter.name) for node in targets):
                raise ParameterError(
                    f"parameter file {parameter.origin}: section '{section.name}': no node "
                    f"has a parameter '{parameter.name}'")
    result = {node: node_parameters(sections, fqn) for node, fqn in fqns.items()}
    if known is None:
        return result
    for node, values in result.items():
        own = {p.name for s in sections if "*" not in s.name and s.applies_to(fqns[node])
               for p in s.parameters}
        result[node] = {k: v for k, v in values.items() if k in own or _knows(known, node, k)}
    return result


def _knows(known: dict[str, set[str]], node: str, name: str) -> bool:
    return name in known.get(node, set()) or name in ROS_PARAMETERS


def load_parameter_file(path: str | Path, nodes: tuple[str, ...],
                        known: dict[str, set[str]] | None = None,
                        namespace: str = "/") -> dict[str, dict[str, Any]]:
    """Each node's parameters from one parameter file: load_parameter_files of it."""
    return load_parameter_files((path,), nodes, known, namespace)


def qualified_name(namespace: str, node: str) -> str:
    """The fully qualified name rcl gives node `node` in `namespace` ('rig1' is '/rig1')."""
    if not isinstance(namespace, str):
        raise ParameterError(f"namespace {namespace!r}: must be a string")
    absolute = namespace if namespace.startswith("/") else f"/{namespace}"
    reason = namespace_error(absolute) or _node_name_error(node)
    if reason:
        raise ParameterError(f"node {node!r} in namespace {namespace!r}: {reason}")
    return f"{absolute.rstrip('/')}/{node}"


class _FileParser:
    """rcl's parse_file_events for one file, adding to the sections of the files before.

    The fields are rcl's parser state (parse.c): where a key is expected, whether a
    sequence is open and of which type, the map level and depth, and the namespace
    tracker's node and parameter names with their counts (namespace.c).
    """

    def __init__(self, path: Path, sections: dict[str, Section]) -> None:
        self.path, self.sections = path, sections
        self.is_key, self.is_seq, self.seq_type = True, False, ""
        self.level, self.depth, self.is_new_map = NODE_LEVEL, 0, False
        self.section: Section | None = None  # rcl's node_idx
        self.index = 0  # rcl's parameter_idx
        self.node_ns: str | None = None
        self.node_count = 0
        self.param_ns: str | None = None
        self.param_count = 0

    def fail(self, reason: str, line: int) -> ParameterError:
        return ParameterError(f"parameter file {self.path}: {reason} (line {line})")

    def parse(self) -> None:
        try:
            data = self.path.read_bytes()  # libyaml decodes it (UTF-8, or UTF-16 by BOM)
        except OSError as exc:
            raise InputFileError(f"parameter file {self.path}: cannot read: "
                                 f"{exc.strerror}") from None
        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml, as rcl uses
        events = yaml.parse(data, Loader=loader)
        while True:
            try:
                event = next(events)
            except StopIteration:
                return
            except yaml.reader.ReaderError as exc:
                raise InputFileError(f"parameter file {self.path}: not UTF-8 or UTF-16 text "
                                     f"(byte {exc.position})") from None
            except yaml.YAMLError as exc:
                mark = getattr(exc, "problem_mark", None)
                where = f" at line {mark.line + 1}" if mark is not None else ""
                raise InputFileError(f"parameter file {self.path}: not valid YAML{where}"
                                     ) from None
            self.event(event)

    def event(self, event: yaml.Event) -> None:
        line = event.start_mark.line + 1
        if isinstance(event, yaml.ScalarEvent):
            if self.is_key:
                self.key(event.value, line)
                self.is_key = False
            else:
                self.value(event, line)
        elif isinstance(event, yaml.SequenceStartEvent):
            if self.is_key:
                what = "node sections" if self.depth == 0 else "a key"
                raise self.fail(f"need {what}, not a sequence", line)
            if self.level < PARAMS_LEVEL:
                raise self.fail(f"a sequence outside '{PARAMS_KEY}'", line)
            self.is_seq, self.seq_type = True, ""
        elif isinstance(event, yaml.SequenceEndEvent):
            self.is_seq, self.is_key = False, True
        elif isinstance(event, yaml.MappingStartEvent):
            self.depth += 1
            self.is_new_map, self.is_key = True, True
            names = self.node_count + (0 if RCL_KEEPS_NODE_NAME else 1)  # with the node's
            if self.level == PARAMS_LEVEL and self.depth - names == 2:
                self.is_new_map = False  # the mapping of ros__parameters itself
        elif isinstance(event, yaml.MappingEndEvent):
            if self.level == PARAMS_LEVEL:
                if self.param_count > 0:
                    self.param_ns, self.param_count = _pop(self.param_ns, self.param_count,
                                                           ".")
                else:
                    self.level -= 1
            elif self.level == NODE_LEVEL and self.depth == self.node_count + 1:
                self.node_ns, self.node_count = _pop(self.node_ns, self.node_count, "/")
            self.depth -= 1
        elif isinstance(event, yaml.AliasEvent):
            raise self.fail("aliases (*name) are not supported", line)

    def key(self, text: str, line: int) -> None:
        if text == "":
            raise self.fail("an empty key", line)
        text = _c_string(text)
        if self.level == NODE_LEVEL:
            if not text.startswith(PARAMS_KEY):  # rcl compares the first 15 characters
                self.node_ns, self.node_count = _push(self.node_ns, self.node_count, text,
                                                      "/")
                return
            if self.node_count == 0 or self.node_ns is None:
                raise self.fail(f"'{PARAMS_KEY}' is not inside a node section", line)
            reason = _section_name_error(self.node_ns)
            if reason:
                raise self.fail(f"node name '{self.node_ns}': {reason}", line)
            self.section = self.sections.setdefault(
                self.node_ns, Section(self.node_ns, self.path))
            if not RCL_KEEPS_NODE_NAME:
                self.node_ns, self.node_count = _pop(self.node_ns, self.node_count, "/")
            self.level = PARAMS_LEVEL
            return
        section = self.section
        assert section is not None  # the params level is entered with a section
        if self.is_new_map:  # the previous key names this mapping: a parameter namespace
            if self.index >= len(section.parameters):
                raise self.fail("a mapping where a parameter name belongs", line)
            self.param_ns = section.parameters[self.index].name
            self.param_count += 1
            self.is_new_map = False
        if self.param_ns is None:
            self.index = self.find_parameter(text)
        else:
            self.index = self.find_parameter(self.param_ns)
            section.parameters[self.index].name = f"{self.param_ns}.{text}"

    def find_parameter(self, name: str) -> int:
        """The index of parameter `name` of the section, added at the end if new."""
        assert self.section is not None
        parameters = self.section.parameters
        for i, parameter in enumerate(parameters):
            if parameter.name == name:
                return i
        parameters.append(Parameter(name, self.path,
                                    self.section.spare.pop(len(parameters), {})))
        return len(parameters) - 1

    def value(self, event: yaml.ScalarEvent, line: int) -> None:
        if self.level < PARAMS_LEVEL:
            raise self.fail(f"a value outside '{PARAMS_KEY}'", line)
        section = self.section
        assert section is not None
        if not section.parameters:
            raise self.fail(f"'{PARAMS_KEY}' must hold a mapping of parameters", line)
        if self.index < len(section.parameters):
            parameter = section.parameters[self.index]
            parameter.origin = self.path
            slots, what = parameter.slots, f"parameter '{parameter.name}'"
        else:
            slots, what = section.spare.setdefault(self.index, {}), f"'{PARAMS_KEY}'"
        quoted = event.style in ("'", '"')
        if not quoted and event.value == "":
            raise self.fail(f"{what} has no value", line)
        kind, value = _convert(_c_string(event.value), quoted, event.tag)
        if not self.is_seq:
            slots[kind] = value
            self.is_key = True
            return
        if self.seq_type == "":
            self.seq_type = kind
            slots[f"{kind}_array"] = []
        elif self.seq_type != kind:
            raise self.fail(f"the array of {what} mixes {self.seq_type} and {kind} values",
                            line)
        slots[f"{kind}_array"].append(value)


def _push(ns: str | None, count: int, name: str, separator: str) -> tuple[str, int]:
    """rcl's add_name_to_ns: append a name, with a separator unless one ends `ns`."""
    if count == 0 or ns is None:
        return name, 1
    return f"{ns}{'' if ns.endswith(separator) else separator}{name}", count + 1


def _pop(ns: str | None, count: int, separator: str) -> tuple[str | None, int]:
    """rcl's rem_name_from_ns: drop what follows the last separator (one name counted)."""
    if count == 0:
        return ns, 0
    if count == 1 or ns is None:
        return None, 0
    cut = ns.rfind(separator)
    return (ns[:cut] if cut >= 0 else ns), count - 1


def _c_string(text: str) -> str:
    """rcl keeps scalars as C strings: a NUL (a "\\0" escape) ends them."""
    return text.split("\0", 1)[0]


def _convert(text: str, quoted: bool, tag: str | None) -> tuple[str, Any]:
    """rcl's get_value: the type and value of a scalar (parse.c)."""
    if tag == STR_TAG or quoted:
        return "string", text
    if text in TRUE_WORDS or text in FALSE_WORDS:
        return "bool", text in TRUE_WORDS
    integer = _c_number(text, integer=True)
    if integer is not None:
        return "integer", int(integer)
    if text in SPECIAL_DOUBLES:  # YAML's spellings; strtod reads the letters after '.'
        number = float(text.lstrip("+-."))
        return "double", -number if text.startswith("-") else number
    double = _c_number(text, integer=False)
    if double is not None:
        return "double", float(double)
    return "string", text


def _c_number(text: str, integer: bool) -> int | float | None:
    """strtoll (base 0) or strtod of `text` if it reads all of it without a range error."""
    raw = text.encode()
    buffer = ctypes.create_string_buffer(raw)
    end = ctypes.c_char_p()
    ctypes.set_errno(0)
    if integer:
        number = _LIBC.strtoll(buffer, ctypes.byref(end), 0)
    else:
        number = _LIBC.strtod(buffer, ctypes.byref(end))
    read = (ctypes.cast(end, ctypes.c_void_p).value or 0) - ctypes.addressof(buffer)
    if ctypes.get_errno() != 0 or raw == b"" or read != len(raw):
        return None
    return number


def _section_name_error(name: str) -> str | None:
    """rcl's _validate_name of a section's node name: None if valid, else the reason."""
    if name in ("/**", "/*"):
        return None
    namespace, slash, node = name.rpartition("/")
    if slash:
        prefix = f"{namespace}/"  # the namespace with the last '/', made absolute
        absolute = prefix if prefix.startswith("/") else f"/{prefix}"
        tokens = absolute[1:-1].split("/") if absolute != "/" else []
        for token in tokens:
            if token == "":
                return "contains repeated '/'"
            if token not in ("*", "**"):
                reason = namespace_error(f"/{token}")
                if reason:
                    return reason
    if node in ("*", "**"):
        return None
    return _node_name_error(node)


def _node_name_error(node: str) -> str | None:
    """rmw_validate_node_name: None if valid, else rmw's reason."""
    problems = (
        (node == "", "node name must not be empty"),
        (not re.fullmatch(f"{TOKEN}*", node),
         "node name must not contain characters other than alphanumerics or '_'"),
        (node[:1].isdigit(), "node name must not start with a number"),
        (len(node) > NODE_NAME_MAX, f"node name length should not exceed '{NODE_NAME_MAX}'"),
    )
    return next((reason for bad, reason in problems if bad), None)


def namespace_error(namespace: str) -> str | None:
    """rmw_validate_namespace of an absolute namespace: None if valid, else rmw's reason."""
    if namespace == "/":
        return None
    problems = (
        (namespace.endswith("/"), "namespace must not end with a '/', unless only a '/'"),
        (not re.fullmatch(f"(/|{TOKEN})*", namespace),
         "namespace must not contain characters other than alphanumerics, '_', or '/'"),
        ("//" in namespace, "namespace must not contain repeated '/'"),
        (re.search("/[0-9]", namespace) is not None,
         "namespace must not have a token that starts with a number"),
        (len(namespace) > NAMESPACE_MAX, f"namespace should not exceed '{NAMESPACE_MAX}'"),
    )
    return next((reason for bad, reason in problems if bad), None)
