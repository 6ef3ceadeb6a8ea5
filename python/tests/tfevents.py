"""A reader of TensorBoard event files written from the format's
description (records framed by length and masked CRC-32C; Event protocol
buffers), independent of posa's writer: no TensorFlow, no protobuf."""

import struct


def _crc_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_TABLE = _crc_table()


def crc32c(data):
    c = 0xFFFFFFFF
    for b in data:
        c = _TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def masked_crc32c(data):
    c = crc32c(data)
    return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF


def records(path):
    """The records' data, every CRC checked (ValueError on a mismatch). A
    truncated last record ends the file, as TensorBoard's reader does."""
    with open(path, "rb") as f:
        blob = f.read()
    at, out = 0, []
    while at + 12 <= len(blob):
        header = blob[at:at + 8]
        (length,) = struct.unpack("<Q", header)
        (length_crc,) = struct.unpack("<I", blob[at + 8:at + 12])
        if masked_crc32c(header) != length_crc:
            raise ValueError(f"record at byte {at}: bad length CRC")
        end = at + 12 + length
        if end + 4 > len(blob):
            break  # truncated
        data = blob[at + 12:end]
        (data_crc,) = struct.unpack("<I", blob[end:end + 4])
        if masked_crc32c(data) != data_crc:
            raise ValueError(f"record at byte {at}: bad data CRC")
        out.append(data)
        at = end + 4
    return out


def _varint(buf, at):
    shift = value = 0
    while True:
        b = buf[at]
        at += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, at


def fields(buf):
    """A protocol buffer message as {field number: [values]}: ints for
    varints, bytes for length-delimited fields, raw 4 or 8 bytes for the
    fixed ones."""
    out, at = {}, 0
    while at < len(buf):
        key, at = _varint(buf, at)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, at = _varint(buf, at)
        elif wire == 1:
            value, at = buf[at:at + 8], at + 8
        elif wire == 2:
            n, at = _varint(buf, at)
            value, at = buf[at:at + n], at + n
        elif wire == 5:
            value, at = buf[at:at + 4], at + 4
        else:
            raise ValueError(f"wire type {wire} is not used by Event")
        out.setdefault(number, []).append(value)
    return out


def events(path):
    """Each Event as a dict: wall_time, step, file_version, values (tag ->
    float for scalars, tag -> str for text tensors) and plugins (tag ->
    plugin name of a text tensor)."""
    out = []
    for data in records(path):
        e = fields(data)
        event = {"wall_time": struct.unpack("<d", e[1][0])[0], "step": e.get(2, [0])[0],
                 "file_version": e[3][0].decode() if 3 in e else None, "values": {},
                 "plugins": {}}
        for summary in e.get(5, []):
            for value in fields(summary).get(1, []):
                v = fields(value)
                tag = v[1][0].decode()
                if 2 in v:
                    event["values"][tag] = struct.unpack("<f", v[2][0])[0]
                elif 8 in v:
                    tensor = fields(v[8][0])
                    assert tensor[1][0] == 7  # DT_STRING
                    event["values"][tag] = tensor[8][0].decode()
                    if 9 in v:  # SummaryMetadata.plugin_data.plugin_name
                        event["plugins"][tag] = fields(fields(v[9][0])[1][0])[1][0].decode()
        out.append(event)
    return out
