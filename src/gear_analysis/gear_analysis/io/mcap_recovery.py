"""Recover the readable prefix of an MCAP file that was never closed (killed or truncated).

A recorder killed with SIGKILL (or a disk that filled up) leaves an MCAP file with no summary,
no footer and no ``metadata.yaml`` next to it: ``rosbags`` and the ``mcap`` indexed readers refuse
it, although every chunk written before the kill is intact. This module reads such a file as a
stream of records (MCAP specification, "Records": ``opcode u8, length u64, body``; chunks hold
schema, channel and message records, optionally compressed and with a CRC-32 of the
uncompressed records) and keeps everything up to the last complete, consistent record. It stops
at the first record that is cut off or that does not parse, and says where and why.

Only the record layout is read here; decoding the messages is the caller's business (the rig
typestore). Supported chunk compression: none, and ``zstd`` when the ``zstandard`` module is
importable (rosbags writes uncompressed chunks unless asked otherwise).
"""
from __future__ import annotations

import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, \
    0x05, 0x06
OP_DATA_END = 0x0F
#: Largest record accepted [B]: a length field beyond this is corruption, not data.
MAX_RECORD_BYTES = 1 << 31


class RecoveryError(ValueError):
    """The file is not MCAP at all (no magic), or not even its first record is readable."""


@dataclass(frozen=True)
class RecoveredChannel:
    """One channel (topic) of a recovered file."""

    channel_id: int
    topic: str
    msgtype: str
    message_encoding: str
    schema_encoding: str
    schema_data: bytes


@dataclass
class Recovery:
    """What :func:`recover_mcap` read.

    Attributes
    ----------
    path : str
        The MCAP file.
    file_bytes : int
        Size of the file [B].
    good_bytes : int
        Offset just past the last complete record kept [B].
    complete_chunks : int
        Chunks read completely [1].
    closed : bool
        Whether the file ended properly (DataEnd or Footer record reached).
    stop_reason : str
        Why reading stopped (empty when the file ended properly).
    channels : dict
        ``{channel_id: RecoveredChannel}``.
    messages : list of (channel_id, log_time_ns, bytes)
        Every complete message in file order.
    """

    path: str
    file_bytes: int
    good_bytes: int = 0
    complete_chunks: int = 0
    closed: bool = False
    stop_reason: str = ''
    channels: dict = field(default_factory=dict)
    messages: list = field(default_factory=list)

    def summary(self) -> str:
        """One line for the user: what was kept and what was lost."""
        lost = self.file_bytes - self.good_bytes
        text = (f'recovered {len(self.messages)} messages in {self.complete_chunks} complete '
                f'chunks ({self.good_bytes} of {self.file_bytes} bytes)')
        if not self.closed:
            text += f'; the last {lost} bytes were lost ({self.stop_reason})'
        elif lost:
            text += f'; the data section is complete (the {lost} bytes after it hold indexes)'
        return text


class _Cut(Exception):
    """A record is incomplete or inconsistent; reading stops before it."""


def _u16(b: bytes, o: int) -> tuple[int, int]:
    if o + 2 > len(b):
        raise _Cut('field past the record end')
    return struct.unpack_from('<H', b, o)[0], o + 2


def _u32(b: bytes, o: int) -> tuple[int, int]:
    if o + 4 > len(b):
        raise _Cut('field past the record end')
    return struct.unpack_from('<I', b, o)[0], o + 4


def _u64(b: bytes, o: int) -> tuple[int, int]:
    if o + 8 > len(b):
        raise _Cut('field past the record end')
    return struct.unpack_from('<Q', b, o)[0], o + 8


def _bytes32(b: bytes, o: int) -> tuple[bytes, int]:
    n, o = _u32(b, o)
    if o + n > len(b):
        raise _Cut('string past the record end')
    return b[o:o + n], o + n


def _str(b: bytes, o: int) -> tuple[str, int]:
    raw, o = _bytes32(b, o)
    try:
        return raw.decode('utf-8'), o
    except UnicodeDecodeError:
        raise _Cut('a string is not UTF-8') from None


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        try:
            import zstandard
        except ImportError:
            raise _Cut('zstd chunk, and the zstandard module is not installed') from None
        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise _Cut(f'zstd chunk does not decompress: {exc}') from None
    raise _Cut(f'unsupported chunk compression {compression!r}')


class _Reader:
    def __init__(self, out: Recovery) -> None:
        self.out = out
        self.schemas: dict[int, tuple[str, str, bytes]] = {}

    def record(self, op: int, body: bytes) -> bool:
        """Handle one record; True when the file's data section ended properly."""
        if op == OP_SCHEMA:
            sid, o = _u16(body, 0)
            name, o = _str(body, o)
            enc, o = _str(body, o)
            data, o = _bytes32(body, o)
            self.schemas[sid] = (name, enc, data)
        elif op == OP_CHANNEL:
            cid, o = _u16(body, 0)
            sid, o = _u16(body, o)
            topic, o = _str(body, o)
            enc, o = _str(body, o)
            if sid not in self.schemas:
                raise _Cut(f'channel {topic!r} names unknown schema {sid}')
            name, s_enc, data = self.schemas[sid]
            self.out.channels[cid] = RecoveredChannel(cid, topic, name, enc, s_enc, data)
        elif op == OP_MESSAGE:
            cid, o = _u16(body, 0)
            _seq, o = _u32(body, o)
            log_time, o = _u64(body, o)
            _pub, o = _u64(body, o)
            if cid not in self.out.channels:
                raise _Cut(f'message on unknown channel {cid}')
            self.out.messages.append((cid, log_time, bytes(body[o:])))
        elif op == OP_CHUNK:
            self.chunk(body)
        elif op in (OP_DATA_END, OP_FOOTER):
            return True
        return False     # header, indexes, attachments, metadata, statistics: not needed

    def chunk(self, body: bytes) -> None:
        _start, o = _u64(body, 0)
        _end, o = _u64(body, o)
        size, o = _u64(body, o)
        crc, o = _u32(body, o)
        compression, o = _str(body, o)
        n, o = _u64(body, o)
        if o + n > len(body):
            raise _Cut('chunk records past the chunk end')
        records = _decompress(body[o:o + n], compression, size)
        if len(records) != size:
            raise _Cut(f'chunk holds {len(records)} bytes, its header says {size}')
        if crc and zlib.crc32(records) != crc:
            raise _Cut('chunk CRC mismatch')
        # A chunk is all or nothing: parse it completely before keeping any of it.
        n_msgs, n_chan = len(self.out.messages), dict(self.out.channels)
        schemas = dict(self.schemas)
        try:
            p = 0
            while p < len(records):
                if p + 9 > len(records):
                    raise _Cut('record header past the chunk end')
                op = records[p]
                length = struct.unpack_from('<Q', records, p + 1)[0]
                if p + 9 + length > len(records):
                    raise _Cut('record past the chunk end')
                if op == OP_CHUNK:
                    raise _Cut('nested chunk')
                self.record(op, records[p + 9:p + 9 + length])
                p += 9 + length
        except _Cut:
            del self.out.messages[n_msgs:]
            self.out.channels = n_chan
            self.schemas = schemas
            raise
        self.out.complete_chunks += 1


def recover_mcap(path: str | Path) -> Recovery:
    """Read the complete records of an MCAP file, closed or not.

    Parameters
    ----------
    path : path-like
        The ``.mcap`` file.

    Returns
    -------
    Recovery
        Channels and messages up to the last complete record, and where reading stopped.

    Raises
    ------
    RecoveryError
        Not an MCAP file (wrong magic), or unreadable.
    """
    path = Path(path)
    try:
        with open(path, 'rb') as fh:
            size = os.fstat(fh.fileno()).st_size
            if size < len(MAGIC) or fh.read(len(MAGIC)) != MAGIC:
                raise RecoveryError(f'{path} is not an MCAP file (no MCAP magic at its start)')
            # mapped, not read: a long recording need not fit in memory twice
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
                return _scan(path, data)
    except OSError as exc:
        raise RecoveryError(f'cannot read {path}: {exc.strerror}') from None


def _scan(path: Path, data) -> Recovery:
    out = Recovery(path=str(path), file_bytes=len(data))
    reader = _Reader(out)
    p = len(MAGIC)
    out.good_bytes = p
    while True:
        if p == len(data):
            out.stop_reason = 'the file ends without a summary (the writer did not close it)'
            break
        if p + 9 > len(data):
            out.stop_reason = f'record header cut off at byte {p}'
            break
        op = data[p]
        length = struct.unpack_from('<Q', data, p + 1)[0]
        if length > MAX_RECORD_BYTES:
            out.stop_reason = f'implausible record length {length} at byte {p}'
            break
        if p + 9 + length > len(data):
            what = 'chunk' if op == OP_CHUNK else f'record 0x{op:02x}'
            out.stop_reason = (f'{what} at byte {p} is cut off ({len(data) - p - 9} of '
                               f'{length} bytes)')
            break
        try:
            ended = reader.record(op, data[p + 9:p + 9 + length])
        except _Cut as exc:
            out.stop_reason = f'record 0x{op:02x} at byte {p} is corrupt: {exc}'
            break
        p += 9 + length
        out.good_bytes = p
        if ended:
            out.closed = True
            break
    return out
