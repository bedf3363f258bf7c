"""Checks the record layout of a ROS bag (format 2.0) before rosbag reads it. ROS-free.

rosbag's reader believes the lengths and positions a bag states: a record length read from
a damaged file becomes one ``read()`` of that many bytes, an entry count a loop of that many
reads, the index position a seek. :func:`layout_problem` walks the top-level records with
every length and position checked against the file's size first, and the index section
against what the walk found, so that a truncated, random or damaged bag is refused with
what is wrong. Only record headers and the small index and connection records are read;
chunk data are skipped over, so the check costs far less than reading the bag. Inside a
chunk rosbag reads from an in-memory copy of the chunk, whose size is checked here, so a
wrong length there can only fail, not make it read or allocate past the file.

Layout (http://wiki.ros.org/Bags/Format/2.0): "#ROSBAG V2.0\\n", then records of
``uint32 header_len, header, uint32 data_len, data``; a header is fields of
``uint32 len, name=value``. The bag header (op 3) comes first and gives the index position,
chunk (op 5) and index data (op 4) records follow, and at the index position the
connection (op 7) and chunk info (op 6) records close the file.
"""

from __future__ import annotations

import os
import pathlib
import struct

MAGIC = b"#ROSBAG V2.0\n"
OP_BAG_HEADER, OP_INDEX_DATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 3, 4, 5, 6, 7
_NAMES = {3: "bag header", 4: "index data", 5: "chunk", 6: "chunk info", 7: "connection"}
#: Record headers hold a few short fields; message definitions live in connection data.
MAX_HEADER_BYTES = 1 << 20
MAX_CONNECTION_BYTES = 16 << 20
CHUNK_COMPRESSIONS = ("none", "bz2", "lz4")
REINDEX_HINT = "'rosbag reindex' recovers the messages before the cut"


class _Bad(Exception):
    """What is wrong, at the point the walk found it."""


def layout_problem(path: str | os.PathLike) -> str | None:
    """What is wrong with the bag at ``path`` (missing, empty, not a bag, truncated, a length
    or position that points outside the file or disagrees with the index), or None when its
    records are laid out as rosbag expects."""
    path = pathlib.Path(path)
    try:
        size = path.stat().st_size
        if size == 0:
            return "the file is empty (0 bytes)"
        with open(path, "rb") as f:
            return _walk(f, size)
    except _Bad as bad:
        return str(bad)
    except OSError as err:
        return f"cannot read it ({err.strerror or err})"


def _walk(f, size: int) -> str | None:
    start = f.read(len(MAGIC))
    if start != MAGIC:
        if start.startswith(b"#ROSBAG V"):
            return f"bag format {start[9:].strip().decode(errors='replace')!r} is not the 2.0 this reads"
        return f"not a ROS bag: it does not begin with '#ROSBAG V2.0' (first bytes {start[:8]!r})"
    op, header, data_pos, data_len = _record(f, size)
    if op != OP_BAG_HEADER:
        raise _Bad(f"the first record is a {_name(op)} record, not the bag header")
    index_pos = _u64(header, "index_pos", data_pos)
    conn_count = _u32(header, "conn_count", data_pos)
    chunk_count = _u32(header, "chunk_count", data_pos)
    if index_pos == 0:
        return f"it is not indexed (the recording was cut short?); {REINDEX_HINT}"
    if index_pos > size or (index_pos == size and (conn_count or chunk_count)):
        return (
            f"truncated: its index should be at byte {index_pos}, the file ends at byte {size}, "
            f"so it is not indexed; {REINDEX_HINT}"
        )
    f.seek(data_pos + data_len)
    chunks, connections, chunk_infos = set(), 0, []
    after_chunk = False
    while f.tell() < size:
        at = f.tell()
        op, header, data_pos, data_len = _record(f, size)
        if at < index_pos:
            if op == OP_CHUNK:
                compression = header.get(b"compression", b"").decode(errors="replace")
                if compression not in CHUNK_COMPRESSIONS:
                    raise _Bad(f"the chunk at byte {at} has unknown compression {compression!r}")
                claimed = _u32(header, "size", at)
                if compression == "none" and claimed != data_len:
                    raise _Bad(f"the chunk at byte {at} holds {data_len} bytes, its header says {claimed} (damaged?)")
                chunks.add(at)
            elif op == OP_INDEX_DATA and after_chunk:
                count = _u32(header, "count", at)
                if _u32(header, "ver", at) != 1 or data_len != 12 * count:
                    raise _Bad(f"the index data at byte {at} has {data_len} bytes for {count} entries (damaged file?)")
            else:
                raise _Bad(f"a {_name(op)} record at byte {at}, where chunks and their index data belong")
            after_chunk = True
        elif at == index_pos or connections or chunk_infos:
            if op == OP_CONNECTION and not chunk_infos:
                if data_len > MAX_CONNECTION_BYTES:
                    raise _Bad(f"the connection record at byte {at} claims {data_len} bytes")
                f.seek(data_pos)
                _fields(f.read(data_len), at)  # the data is the connection's header
                connections += 1
            elif op == OP_CHUNK_INFO:
                count = _u32(header, "count", at)
                if data_len != 8 * count:
                    raise _Bad(f"the chunk info at byte {at} has {data_len} bytes for {count} connections (damaged?)")
                chunk_infos.append(_u64(header, "chunk_pos", at))
            else:
                raise _Bad(f"a {_name(op)} record at byte {at}, in the index")
        else:
            raise _Bad(f"the index position {index_pos} is not the start of a record")
        f.seek(data_pos + data_len)
    if index_pos < size and not (connections or chunk_infos):
        raise _Bad(f"the index position {index_pos} is not the start of a record")
    if connections != conn_count or len(chunk_infos) != chunk_count:
        return (
            f"truncated or damaged: its index holds {connections} connections and {len(chunk_infos)} chunks, "
            f"its header counts {conn_count} and {chunk_count}"
        )
    stray = [p for p in chunk_infos if p not in chunks]
    if stray:
        return f"its index points at byte {stray[0]} for a chunk, where no chunk starts"
    return None


def _record(f, size: int) -> tuple[int, dict[bytes, bytes], int, int]:
    """(op, header fields, position and length of the data) of the record at f's position,
    its lengths checked against the end of the file; f is left at the data."""
    at = f.tell()
    header_len = _length(f, size, at, "header")
    if header_len > MAX_HEADER_BYTES:
        raise _Bad(f"the record at byte {at} claims a {header_len}-byte header (damaged file?)")
    header = _fields(f.read(header_len), at)
    data_len = _length(f, size, at, "data")
    op = header.get(b"op")
    if op is None or len(op) != 1:
        raise _Bad(f"the record at byte {at} has no op field (damaged file?)")
    return op[0], header, f.tell(), data_len


def _length(f, size: int, at: int, what: str) -> int:
    raw = f.read(4)
    if len(raw) < 4:
        raise _Bad(f"truncated: the record at byte {at} is cut off in its {what} length (file size {size})")
    (n,) = struct.unpack("<I", raw)
    if f.tell() + n > size:
        raise _Bad(
            f"truncated or damaged: the record at byte {at} claims {n} bytes of {what}, "
            f"the file ends {size - f.tell()} bytes later"
        )
    return n


def _fields(header: bytes, at: int) -> dict[bytes, bytes]:
    fields, i = {}, 0
    while i < len(header):
        if i + 4 > len(header):
            raise _Bad(f"the record at byte {at} has a header field cut off (damaged file?)")
        (n,) = struct.unpack_from("<I", header, i)
        field = header[i + 4 : i + 4 + n]
        if len(field) != n or b"=" not in field:
            raise _Bad(f"the record at byte {at} has a malformed header field (damaged file?)")
        name, value = field.split(b"=", 1)
        fields[name] = value
        i += 4 + n
    return fields


def _u32(header: dict[bytes, bytes], name: str, at: int) -> int:
    value = header.get(name.encode())
    if value is None or len(value) != 4:
        raise _Bad(f"the record at byte {at} has no 4-byte {name} field")
    return struct.unpack("<I", value)[0]


def _u64(header: dict[bytes, bytes], name: str, at: int) -> int:
    value = header.get(name.encode())
    if value is None or len(value) != 8:
        raise _Bad(f"the record at byte {at} has no 8-byte {name} field")
    return struct.unpack("<Q", value)[0]


def _name(op: int) -> str:
    return _NAMES.get(op, f"op {op}")
