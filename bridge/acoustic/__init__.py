"""The acoustic link between vehicles: messages, the bit-packed frame codec, TDMA, the modem, transports.

``messages`` are the records (NAV, OBSTACLE, MODE, SURFACE); ``codec`` packs
them DCCL-style into frames of at most ``frame_bytes`` with a CRC-16 and an
optional truncated HMAC; ``mac`` holds the TDMA slot arithmetic and the send
queue; ``modem`` puts them together over an ``AcousticTransport`` (Zenoh
between processes, memory in the lockstep simulator).  The channel itself
(delay, range, loss, collisions) is emulation: ``vehicle_model.acoustic_channel``.
Layout and figures: ``docs/acoustic.md``.
"""

from bridge.acoustic.codec import (
    AcousticDecodeError,
    AuthError,
    CrcError,
    Field,
    Frame,
    FrameCodec,
    MalformedFrameError,
    MessageSchema,
    RejectCause,
    ReplayError,
    decode_frame,
    encode_frame,
    frame_size_bytes,
    message_bits,
)
from bridge.acoustic.mac import SendQueue, TdmaSchedule, air_time_s, cycle_length_s, propagation_s, slot_length_s
from bridge.acoustic.messages import (
    AcousticMessage,
    FormationPattern,
    MessageType,
    ModeMessage,
    NavHealth,
    NavMessage,
    ObstacleMessage,
    SurfaceEvent,
    SurfaceMessage,
)
from bridge.acoustic.modem import AcousticModem, ReceivedMessage
from bridge.acoustic.transport import (
    DEFAULT_ZENOH_CONFIG,
    AcousticTransport,
    MemoryAcousticTransport,
    ZenohAcousticTransport,
    ZenohLinkConfig,
    open_zenoh_session,
    rx_key,
    tx_key,
    zenoh_config,
)

__all__ = [
    "DEFAULT_ZENOH_CONFIG",
    "AcousticDecodeError",
    "AcousticMessage",
    "AcousticModem",
    "AcousticTransport",
    "AuthError",
    "CrcError",
    "Field",
    "FormationPattern",
    "Frame",
    "FrameCodec",
    "MalformedFrameError",
    "MemoryAcousticTransport",
    "MessageSchema",
    "MessageType",
    "ModeMessage",
    "NavHealth",
    "NavMessage",
    "ObstacleMessage",
    "ReceivedMessage",
    "RejectCause",
    "ReplayError",
    "SendQueue",
    "SurfaceEvent",
    "SurfaceMessage",
    "TdmaSchedule",
    "ZenohAcousticTransport",
    "ZenohLinkConfig",
    "air_time_s",
    "cycle_length_s",
    "decode_frame",
    "encode_frame",
    "frame_size_bytes",
    "message_bits",
    "open_zenoh_session",
    "propagation_s",
    "rx_key",
    "slot_length_s",
    "tx_key",
    "zenoh_config",
]
