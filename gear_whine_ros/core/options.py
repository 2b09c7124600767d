"""Options as dataclass fields: a unit, an allowed range or choices, a description and a
source on every field, validated and tabulated the same way for every options class
(the rig's parameters, the sensors', the inverter's, the transport, the nodes' options).

    @dataclass(frozen=True)
    class Options:
        rate: float = spec(10.0, "Hz", "what it is", "where the value comes from", **POSITIVE)

        def __post_init__(self) -> None:
            for f in dataclasses.fields(self):
                check(f, getattr(self, f.name))
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import field
from typing import Any, TypeVar

from gear_whine_ros.core.errors import ParameterError

INF = math.inf
T = TypeVar("T")


def spec(
    default: float | int | str,
    unit: str,
    description: str,
    source: str,
    low: float = -INF,
    high: float = INF,
    low_open: bool = False,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A dataclass field carrying its unit, allowed range and source as metadata."""
    meta = {
        "unit": unit,
        "description": description,
        "source": source,
        "low": low,
        "high": high,
        "low_open": low_open,
        "choices": choices,
    }
    return field(default=default, metadata=meta)


POSITIVE = {"low": 0.0, "low_open": True}
NON_NEGATIVE = {"low": 0.0}


def coerce(f: dataclasses.Field, value: Any, origin: str) -> Any:
    """Accept ints for floats (YAML writes 20 for 20.0); refuse everything else by name."""
    kind = type(f.default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{origin}: parameter '{f.name}' must be true or false, "
                                 f"got {value!r}")
        return value
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ParameterError(
            f"{origin}: parameter '{f.name}' must be {kind.__name__}, got {value!r}"
        )
    return value


def from_mapping(cls: type[T], values: Mapping[str, Any], origin: str) -> T:
    """An instance of a dataclass made with spec() from a flat mapping (a parameter
    file's section): an unknown key is refused by name with the known ones, ints are
    taken for floats (coerce), and every message names `origin`."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ParameterError(f"{origin}: unknown parameter "
                             f"{', '.join(repr(k) for k in unknown)} (known: "
                             f"{', '.join(fields)}; `gear-whine params` describes them)")
    kwargs = {k: coerce(fields[k], v, origin) for k, v in values.items()}
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise ParameterError(f"{origin}: {exc}") from None


def check(f: dataclasses.Field, value: Any) -> None:
    """Refuse a value outside its field's choices or range, naming it."""
    meta = f.metadata
    if meta.get("choices"):
        if value not in meta["choices"]:
            raise ParameterError(
                f"parameter '{f.name}' = {value!r} is not one of {', '.join(meta['choices'])}"
            )
        return
    if isinstance(value, (str, bool)):
        return
    low, high, low_open = meta["low"], meta["high"], meta["low_open"]
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ParameterError(
            f"parameter '{f.name}' = {value!r} is outside the allowed range "
            f"{bracket}{low:g}, {high:g}] {meta['unit']}"
        )


def parameter_table(cls: type) -> str:
    """Markdown table of every parameter of `cls` (fields made with spec): name, default,
    unit, range, description, source."""
    rows = ["| parameter | default | unit | allowed | description | source |",
            "|---|---|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        m = f.metadata
        default = f"`{f.default!r}`" if f.default != "" else "(empty)"
        kinds = "true, false" if isinstance(f.default, bool) else allowed(m)
        rows.append(f"| `{f.name}` | {default} | {m['unit']} | {kinds} | "
                    f"{m['description']} | {m['source']} |")
    return "\n".join(rows)


def allowed(meta: Mapping[str, Any]) -> str:
    if meta["choices"]:
        return ", ".join(meta["choices"])
    if meta["unit"] == "path":
        return "file"
    if meta["unit"] == "profile":
        return "a profile"
    bracket = "(" if meta["low_open"] else "["
    return f"{bracket}{meta['low']:g}, {meta['high']:g}]"
