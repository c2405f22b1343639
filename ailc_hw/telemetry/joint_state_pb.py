"""The binary per-cycle message of the trial logs: ailc_hw.JointState in protobuf, its schema built
from a descriptor here (no protoc step) and registered in every file as a FileDescriptorSet, the
form Foxglove and the mcap readers decode.

One message per control cycle, 1 kHz: slot, the backend's sample time t [s], the cycle's lateness
[ns], and as float32 (7 significant digits; an encoder count of the A465 is 1.6e-5 rad, 60 times
coarser than float32 at pi) the measured q and desired q_d [rad], nu (controller units) and the
torque written [N m]. qbar (= position scale x (q_d - q)) and theta_k(slot) are not repeated per
cycle: the reader rebuilds qbar from q, q_d and the trial's units, and theta from /learning."""

from __future__ import annotations

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

NAME = "ailc_hw.JointState"
_F = descriptor_pb2.FieldDescriptorProto
_FIELDS = (("slot", _F.TYPE_UINT32, _F.LABEL_OPTIONAL), ("t", _F.TYPE_DOUBLE, _F.LABEL_OPTIONAL),
           ("lateness_ns", _F.TYPE_SINT64, _F.LABEL_OPTIONAL),
           ("q", _F.TYPE_FLOAT, _F.LABEL_REPEATED), ("q_d", _F.TYPE_FLOAT, _F.LABEL_REPEATED),
           ("nu", _F.TYPE_FLOAT, _F.LABEL_REPEATED), ("tau", _F.TYPE_FLOAT, _F.LABEL_REPEATED))


def _file() -> descriptor_pb2.FileDescriptorProto:
    f = descriptor_pb2.FileDescriptorProto(name="ailc_hw/joint_state.proto", package="ailc_hw",
                                           syntax="proto3")
    m = f.message_type.add(name="JointState")
    for number, (name, kind, label) in enumerate(_FIELDS, 1):
        m.field.add(name=name, number=number, type=kind, label=label)
    return f


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_file())
JointState = message_factory.GetMessageClass(_POOL.FindMessageTypeByName(NAME))


def schema_data() -> bytes:
    """The schema as MCAP's protobuf profile wants it: a serialized FileDescriptorSet."""
    return descriptor_pb2.FileDescriptorSet(file=[_file()]).SerializeToString()


def encode(slot: int, t: float, lateness_ns: int, q, q_d, nu, tau) -> bytes:
    return JointState(slot=slot, t=t, lateness_ns=lateness_ns, q=q, q_d=q_d, nu=nu,
                      tau=tau).SerializeToString()


def decode(data: bytes) -> dict:
    m = JointState.FromString(data)
    return {"slot": m.slot, "t": m.t, "lateness_ns": m.lateness_ns, "q": list(m.q),
            "q_d": list(m.q_d), "nu": list(m.nu), "tau": list(m.tau)}
