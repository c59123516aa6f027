"""The Khepera I/II serial protocol, sans-I/O: bytes in, events out; no sockets, no asyncio."""

from protocol.codec import (
    DEFAULT_ERROR_FORMS,
    Command,
    ErrorForms,
    ErrorReply,
    Reply,
    Value,
    decode_command,
    decode_reply,
    encode_command,
    encode_error,
    encode_reply,
    make_reply,
)
from protocol.commands import COMMANDS, CommandSpec, Field, Kind
from protocol.errors import (
    KheperaError,
    LineTooLong,
    MalformedCommand,
    MalformedReply,
    OutOfRange,
    ProtocolError,
    UnknownCommand,
    WrongArity,
)
from protocol.framing import MAX_LINE, LineFramer
from protocol.host import Answered, Corrupt, HostEvent, HostSession, Lost, Refused, Stray
from protocol.robot import BadLine, RobotEvent, RobotSession
from protocol.robot_model import RobotModel, SensorPose, load_robot_model

__all__ = [
    "COMMANDS", "DEFAULT_ERROR_FORMS", "MAX_LINE", "Answered", "BadLine", "Command",
    "CommandSpec", "Corrupt", "ErrorForms", "ErrorReply", "Field", "HostEvent", "HostSession",
    "KheperaError", "Kind", "LineFramer", "LineTooLong", "Lost", "MalformedCommand",
    "MalformedReply", "OutOfRange", "ProtocolError", "Refused", "Reply", "RobotEvent", "RobotModel",
    "RobotSession", "SensorPose", "Stray", "UnknownCommand", "Value", "WrongArity",
    "decode_command", "decode_reply", "encode_command", "encode_error", "encode_reply",
    "load_robot_model", "make_reply",
]
