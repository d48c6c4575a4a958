"""The wire protocol between the firmware and the host, as pure functions on bytes.

Binary frames (``frames``), host -> device commands and their replies (``commands``), the
stream decoder that finds both in a byte stream (``decoder``), frames to samples in SI
units (``samples``), and the authors' original text lines (``text``). Nothing here does
I/O: the decoders are fed bytes and return what they found, so every case (split frames,
flipped bits, garbage, truncation) is tested on bytes. The byte layout is in
docs/protocol.md.
"""

from .commands import (Command, CommandDecoder, Reply, check_command, decode_reply, encode_reply,
    encode_set_settings, rate_to_mhz)
from .decoder import DecoderStats, FrameDecoder
from .frames import (APPLIED, BAD_COMMAND, BAD_CRC, BAD_FILTER, BAD_RATE, BAD_SETTINGS, CHIP_FAILED,
    CMD_SET_SETTINGS, CMD_SYNC, CMD_VERSION, COMMAND_SIZE, CRC_SIZE, HEADER_SIZE, MAX_SENSORS, READING_SIZE,
    REPLY_SIZE, REPLY_STATUS, REPLY_SYNC, RESTART_JUMP, STATUS_ERROR, SYNC, VERSION, Frame, FrameError, Reading,
    crc16, decode_frame, decode_settings, encode_frame, encode_settings, frame_length)
from .samples import frame_to_sample, frames_to_samples, sample_readings
from .text import TextLineDecoder, TextRecord, TextStats, text_record_to_sample

__all__ = [
    "APPLIED",
    "BAD_COMMAND",
    "BAD_CRC",
    "BAD_FILTER",
    "BAD_RATE",
    "BAD_SETTINGS",
    "CHIP_FAILED",
    "CMD_SET_SETTINGS",
    "CMD_SYNC",
    "CMD_VERSION",
    "COMMAND_SIZE",
    "CRC_SIZE",
    "Frame",
    "FrameError",
    "HEADER_SIZE",
    "MAX_SENSORS",
    "READING_SIZE",
    "REPLY_SIZE",
    "REPLY_STATUS",
    "REPLY_SYNC",
    "RESTART_JUMP",
    "Reading",
    "STATUS_ERROR",
    "SYNC",
    "VERSION",
    "crc16",
    "decode_frame",
    "decode_settings",
    "encode_frame",
    "encode_settings",
    "frame_length",
    "Command",
    "CommandDecoder",
    "Reply",
    "check_command",
    "decode_reply",
    "encode_reply",
    "encode_set_settings",
    "rate_to_mhz",
    "DecoderStats",
    "FrameDecoder",
    "frame_to_sample",
    "frames_to_samples",
    "sample_readings",
    "TextLineDecoder",
    "TextRecord",
    "TextStats",
    "text_record_to_sample",
]
