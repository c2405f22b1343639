"""The binary per-cycle message of the trial logs: ailc_hw.JointState in protobuf, its schema built
from a descriptor here (no protoc step) and registered in every file as a FileDescriptorSet, the
form Foxglove and the mcap readers decode.

One message per control cycle, 1 kHz: slot, the backend's sample time t [s], the cycle's lateness
[ns], and as float32 (7 significant digits; an encoder count of the A465 is 1.6e-5 rad, 60 times
coarser than float32 at pi) the measured q and desired q_d [rad], nu (controller units) and the
torque written [N m]. qbar (= position scale x (q_d - q)) and theta_k(slot) are not repeated per
cycle: the reader rebuilds qbar from q, q_d and the trial's units, and theta from /learning.

Every field is fixed-width (fixed32, double, sfixed64, packed floats) and always written, so the
message of an n-joint arm is always the same bytes long: a block of cycles is one numpy record
array (encode_block, ~0.1 us a message; protobuf's SerializeToString takes 6.4 us, which was 2/3
of the writer's CPU), and a reader turns a block back the same way. The wire bytes are plain
protobuf (fields in number order, tag then value); the tests decode them with the protobuf
library. Logs of the first binary layout (version 1: varint slot, zigzag lateness) carry their own
schema, and are read through it (decode_with_schema)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

NAME = "ailc_hw.JointState"
_F = descriptor_pb2.FieldDescriptorProto
_FIELDS = (("slot", _F.TYPE_FIXED32, _F.LABEL_OPTIONAL), ("t", _F.TYPE_DOUBLE, _F.LABEL_OPTIONAL),
           ("lateness_ns", _F.TYPE_SFIXED64, _F.LABEL_OPTIONAL),
           ("q", _F.TYPE_FLOAT, _F.LABEL_REPEATED), ("q_d", _F.TYPE_FLOAT, _F.LABEL_REPEATED),
           ("nu", _F.TYPE_FLOAT, _F.LABEL_REPEATED), ("tau", _F.TYPE_FLOAT, _F.LABEL_REPEATED))
ARRAYS = ("q", "q_d", "nu", "tau")
_WIRE_FIXED64, _WIRE_LEN, _WIRE_FIXED32 = 1, 2, 5


def _file() -> descriptor_pb2.FileDescriptorProto:
    f = descriptor_pb2.FileDescriptorProto(name="ailc_hw/joint_state.proto", package="ailc_hw",
                                           syntax="proto3")
    m = f.message_type.add(name="JointState")
    for number, (name, kind, label) in enumerate(_FIELDS, 1):
        m.field.add(name=name, number=number, type=kind, label=label)
    return f


def _message_class(files: descriptor_pb2.FileDescriptorSet):
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(NAME))


JointState = _message_class(descriptor_pb2.FileDescriptorSet(file=[_file()]))


def schema_data() -> bytes:
    """The schema as MCAP's protobuf profile wants it: a serialized FileDescriptorSet."""
    return descriptor_pb2.FileDescriptorSet(file=[_file()]).SerializeToString()


@lru_cache(maxsize=8)
def wire_dtype(n: int) -> np.dtype:
    """One message as a packed numpy record: each field's tag byte, then its value (a packed array:
    tag, byte length, n float32)."""
    fields = [("slot_tag", "u1"), ("slot", "<u4"), ("t_tag", "u1"), ("t", "<f8"),
              ("lateness_tag", "u1"), ("lateness_ns", "<i8")]
    for name in ARRAYS:
        fields += [(name + "_tag", "u1"), (name + "_len", "u1"), (name, "<f4", (n,))]
    return np.dtype(fields)


def _tags(n: int) -> dict[str, int]:
    tags = {"slot_tag": 1 << 3 | _WIRE_FIXED32, "t_tag": 2 << 3 | _WIRE_FIXED64,
            "lateness_tag": 3 << 3 | _WIRE_FIXED64}
    for number, name in enumerate(ARRAYS, 4):
        tags[name + "_tag"] = number << 3 | _WIRE_LEN
        tags[name + "_len"] = 4 * n
    return tags


def empty_block(rows: int, n: int) -> np.ndarray:
    """A record array of ``rows`` messages with their tags set; fill the values, then tobytes()."""
    if 4 * n > 127:  # the packed arrays' byte length is a one-byte varint
        raise ValueError(f"{n} joints: the fixed layout holds at most 31")
    block = np.zeros(rows, wire_dtype(n))
    for name, value in _tags(n).items():
        block[name] = value
    return block


def encode(slot: int, t: float, lateness_ns: int, q, q_d, nu, tau) -> bytes:
    """One message (tests and single messages; the writer fills blocks)."""
    block = empty_block(1, len(q))
    block["slot"], block["t"], block["lateness_ns"] = slot, t, lateness_ns
    for name, value in zip(ARRAYS, (q, q_d, nu, tau)):
        block[name] = value
    return block.tobytes()


def decode_block(datas: list[bytes]) -> dict | None:
    """Messages of this layout, all of one length, back to arrays in one pass; None when they are
    not (another layout, another writer): the caller then decodes with the file's schema."""
    if not datas:
        return None
    size = len(datas[0])
    n, rest = divmod(size - 31, 16)  # 23 bytes of scalars, then 4 arrays of 2 + 4 n
    if rest or n < 1 or n > 31:
        return None
    raw = b"".join(datas)
    if len(raw) != size * len(datas):
        return None
    block = np.frombuffer(raw, wire_dtype(n))
    for name, value in _tags(n).items():
        if not np.all(block[name] == value):
            return None
    out = {"slot": block["slot"].astype(np.int64), "t": block["t"].astype(float),
           "lateness_ns": block["lateness_ns"].astype(np.int64)}
    for name in ARRAYS:
        out[name] = block[name].astype(float)
    return out


@lru_cache(maxsize=8)
def _class_for(schema: bytes):
    return _message_class(descriptor_pb2.FileDescriptorSet.FromString(schema))


def decode_with_schema(data: bytes, schema: bytes) -> dict:
    """One message through the schema its file registered (any layout this project wrote)."""
    m = _class_for(schema).FromString(data)
    out = {"slot": m.slot, "t": m.t, "lateness_ns": m.lateness_ns}
    for name in ARRAYS:
        out[name] = list(getattr(m, name))
    return out


def decode(data: bytes) -> dict:
    """One message of this layout, through the protobuf library."""
    return decode_with_schema(data, schema_data())
