"""Reads the few facts of an MP4 file that the tests check, from its boxes (ISO/IEC 14496-12)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

CONTAINERS = {b"moov", b"trak", b"mdia", b"minf", b"stbl"}


@dataclass
class Mp4:
    top_level: list[str]  # box types in file order, e.g. ["ftyp", "moov", "mdat"]
    codec: str  # sample entry of the video track, e.g. "avc1"
    width: int
    height: int
    samples: int  # frames in the video track


def _boxes(data: bytes, start: int, end: int):
    while start + 8 <= end:
        size, kind = struct.unpack(">I4s", data[start : start + 8])
        header = 8
        if size == 1:
            size, header = struct.unpack(">Q", data[start + 8 : start + 16])[0], 16
        elif size == 0:
            size = end - start
        yield kind, start + header, start + size
        start += size


def read_mp4(data: bytes) -> Mp4:
    top = [kind.decode("latin-1") for kind, _, _ in _boxes(data, 0, len(data))]
    found: dict[str, object] = {}

    def walk(start: int, end: int) -> None:
        for kind, body, stop in _boxes(data, start, end):
            if kind in CONTAINERS:
                walk(body, stop)
            elif kind == b"stsd" and "codec" not in found:
                entry = body + 8  # version/flags, entry count
                found["codec"] = data[entry + 4 : entry + 8].decode("latin-1")
                # VisualSampleEntry: 8 bytes of SampleEntry, 16 reserved, then width, height.
                found["width"], found["height"] = struct.unpack(">HH", data[entry + 8 + 24 : entry + 8 + 28])
            elif kind == b"stsz" and "samples" not in found:
                found["samples"] = struct.unpack(">I", data[body + 8 : body + 12])[0]

    for kind, body, stop in _boxes(data, 0, len(data)):
        if kind == b"moov":
            walk(body, stop)
    return Mp4(top, found["codec"], found["width"], found["height"], found["samples"])
