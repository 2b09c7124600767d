"""A rig message as the nodes serialize it: the bag's CDR template with its stamp and
first value set (the Foxglove bridge's and node's tests send these)."""

from __future__ import annotations

import struct

from gear_whine_ros.bag.cdr_template import topic_template
from gear_whine_ros.contract.topics import FXLMS_WEIGHTS, MESH, MESH_FIELDS, TopicSpec

WEIGHT_FIELDS = ("w_cos_1", "w_sin_1", "w_cos_2", "w_sin_2", "w_cos_3", "w_sin_3")


def template_payload(spec: TopicSpec, stamp_ns: int, value: float) -> bytes:
    fields = MESH_FIELDS if spec is MESH else WEIGHT_FIELDS if spec is FXLMS_WEIGHTS else ()
    template = topic_template(spec, fields)
    data = bytearray(template.data)
    if template.stamp_offset is not None:
        struct.pack_into("<iI", data, template.stamp_offset, *divmod(stamp_ns, 1_000_000_000))
    offset, _ = next(iter(template.fields.values()))
    struct.pack_into("<d", data, offset, value)
    return bytes(data)
