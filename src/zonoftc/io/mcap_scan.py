"""A fast sequential scan of an MCAP file's messages, for the bag reader's common case.

``rosbags`` reads an MCAP bag message by message (a few microseconds each); a one-hour 1 kHz
bag of three topics holds ten million messages. :func:`scan` walks the file's records itself
(MCAP specification: magic, then records ``opcode u8, length u64, body``; Chunk records hold
records of their own, uncompressed, zstd or lz4) and hands out, per chunk, the messages of
each channel as offsets into the chunk's bytes, so that the caller decodes a block of
same-layout messages with one numpy gather. Only Channel (0x04), Message (0x05) and Chunk
(0x06) records are read; the others are skipped by their length.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zonoftc.errors import ConfigError

__all__ = ["Block", "scan"]

MAGIC = b"\x89MCAP0\r\n"
_HDR = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


@dataclass
class Block:
    """Messages of one channel in one chunk: ``data`` the chunk's bytes, ``offset`` (m,) and
    ``length`` (m,) of each message's payload in it, ``log_time`` (m,) [ns]."""

    data: bytes
    offset: np.ndarray
    length: np.ndarray
    log_time: np.ndarray

    def uniform(self) -> np.ndarray | None:
        """The payloads as an (m, L) uint8 array when they all have one length L."""
        if self.length.size == 0 or not np.all(self.length == self.length[0]):
            return None
        L = int(self.length[0])
        buf = np.frombuffer(self.data, dtype=np.uint8)
        return buf[self.offset[:, None] + np.arange(L)]

    def raws(self) -> list[bytes]:
        d = self.data
        return [d[o:o + n] for o, n in zip(self.offset.tolist(), self.length.tolist(),
                                            strict=True)]


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    if kind == "":
        return data
    if kind == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ConfigError(f"MCAP chunk compression {kind!r} is not supported")


def _string(b: bytes, o: int) -> tuple[str, int]:
    n = int.from_bytes(b[o:o + 4], "little")
    return b[o + 4:o + 4 + n].decode("utf-8"), o + 4 + n


def _records(b: bytes, o: int, end: int, topics: dict[int, str], want: set[str],
             out: dict[int, tuple[list, list, list]]) -> int:
    """Walk records b[o:end]: Channel records fill ``topics``; Message records of channels on
    ``want`` topics go to ``out`` (id -> offsets, lengths, log times). Returns the end."""
    unpack_h, unpack_m = _HDR.unpack_from, _MSG.unpack_from
    while o < end:
        op, ln = unpack_h(b, o)
        body = o + 9
        if op == 0x05:
            ch, _seq, log_time, _pub = unpack_m(b, body)
            acc = out.get(ch)
            if acc is not None:
                acc[0].append(body + 22)
                acc[1].append(ln - 22)
                acc[2].append(log_time)
        elif op == 0x04:
            cid = int.from_bytes(b[body:body + 2], "little")
            topic, _ = _string(b, body + 4)
            topics[cid] = topic
            if topic in want:
                out.setdefault(cid, ([], [], []))
        o = body + ln
    return o


def scan(path: str | Path, want: set[str]) -> Iterator[tuple[dict[int, str], dict[int, Block]]]:
    """Yield, per chunk (or per run of top-level messages), the channel topics seen so far
    and the chunk's :class:`Block` of each channel on a ``want`` topic.

    Raises
    ------
    ConfigError
        Not an MCAP file, or a record that runs past the file's end.
    """
    p = Path(path)
    topics: dict[int, str] = {}
    with p.open("rb") as fh:
        if fh.read(8) != MAGIC:
            raise ConfigError(f"{p}: not an MCAP file")
        while True:
            head = fh.read(9)
            if len(head) < 9:
                return
            op, ln = _HDR.unpack(head)
            body = fh.read(ln)
            if len(body) != ln:
                raise ConfigError(f"{p}: truncated MCAP record (opcode {op:#x})")
            if op == 0x06:
                _st, _en, size, _crc = struct.unpack_from("<QQQI", body, 0)
                kind, o = _string(body, 28)
                n = int.from_bytes(body[o:o + 8], "little")
                data = _decompress(kind, body[o + 8:o + 8 + n], size)
                out: dict[int, tuple[list, list, list]] = {c: ([], [], []) for c, t in
                                                           topics.items() if t in want}
                _records(data, 0, len(data), topics, want, out)
                yield topics, {c: Block(data, np.array(a[0], np.int64), np.array(a[1], np.int64),
                                        np.array(a[2], np.int64)) for c, a in out.items() if a[0]}
            elif op in (0x04, 0x05):
                rec = head + body
                out = {c: ([], [], []) for c, t in topics.items() if t in want}
                _records(rec, 0, len(rec), topics, want, out)
                blocks = {c: Block(rec, np.array(a[0], np.int64), np.array(a[1], np.int64),
                                   np.array(a[2], np.int64)) for c, a in out.items() if a[0]}
                if blocks:
                    yield topics, blocks
            elif op == 0x02:  # footer
                return
