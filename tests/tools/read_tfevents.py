#!/usr/bin/env python3
"""An independent reader of TensorBoard event files, for the tests: TFRecord
framing with masked CRC-32C checks, and a minimal protobuf decoder for
tensorflow.Event / Summary / Summary.Value / Summary.Image. Prints one JSON
object: {"version": ..., "scalars": {tag: [[step, value], ...]},
"images": {tag: [[step, width, height, png_bytes_ok], ...]}}."""
import json
import struct
import sys


def crc32c(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def masked(data):
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def fields(buf):
    """Yields (field number, wire type, value) of one protobuf message."""
    i = 0
    while i < len(buf):
        key, i = varint(buf, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            v, i = varint(buf, i)
        elif wire == 1:
            v, i = buf[i:i + 8], i + 8
        elif wire == 2:
            n, i = varint(buf, i)
            v, i = buf[i:i + n], i + n
        elif wire == 5:
            v, i = buf[i:i + 4], i + 4
        else:
            raise ValueError("unsupported wire type %d" % wire)
        yield num, wire, v


def varint(buf, i):
    shift = result = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7


def main(path):
    data = open(path, 'rb').read()
    out = {"version": None, "scalars": {}, "images": {}, "records": 0}
    i = 0
    while i < len(data):
        header = data[i:i + 8]
        (length,) = struct.unpack('<Q', header)
        (len_crc,) = struct.unpack('<I', data[i + 8:i + 12])
        assert len_crc == masked(header), "length CRC mismatch at %d" % i
        payload = data[i + 12:i + 12 + length]
        (data_crc,) = struct.unpack('<I', data[i + 12 + length:i + 16 + length])
        assert data_crc == masked(payload), "data CRC mismatch at %d" % i
        i += 16 + length
        out["records"] += 1
        step = 0
        summary = None
        for num, wire, v in fields(payload):
            if num == 2:
                step = v
            elif num == 3:
                out["version"] = v.decode()
            elif num == 5:
                summary = v
        if summary is None:
            continue
        for num, wire, value in fields(summary):
            tag, simple, image = None, None, None
            for n2, w2, v2 in fields(value):
                if n2 == 1:
                    tag = v2.decode()
                elif n2 == 2:
                    (simple,) = struct.unpack('<f', v2)
                elif n2 == 4:
                    image = dict((n3, v3) for n3, w3, v3 in fields(v2))
            if simple is not None:
                out["scalars"].setdefault(tag, []).append([step, simple])
            if image is not None:
                png_ok = image.get(4, b'')[:8] == b'\x89PNG\r\n\x1a\n'
                out["images"].setdefault(tag, []).append([step, image.get(2), image.get(1), png_ok])
    print(json.dumps(out))


if __name__ == '__main__':
    main(sys.argv[1])
