#!/usr/bin/env python3
"""A `command` camera program for the hardware-path tests: asks `gonio sim`'s camera socket
(protocol in sim/README.md, "The camera socket") for one frame and writes it as a 16-bit RGB PNG
holding the 12-bit data right-aligned (values 0..4095, as libcamera --raw and machine-vision
tools write them). Python 3 standard library only.

    [camera]
    backend = "command"
    command = "python3 tests/camera/sim_camera.py --socket SOCK --exposure-us {exposure_us} --out {out}"
    max_dn = 4095

--raw FILE also writes the socket's raw bytes (u16 little-endian RGB), for tests that compare.
Exits 1 with a message on stderr when the socket is missing or answers with an error.
"""

import argparse
import json
import socket
import struct
import sys
import zlib


def png_rgb16(width, height, pixels):
    """A PNG of 16-bit RGB from `pixels`, a flat list of width*height*3 values (row-major)."""
    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)

    stride = width * 3
    rows = bytearray()
    for y in range(height):
        rows.append(0)  # filter type None
        rows += struct.pack(">%dH" % stride, *pixels[y * stride:(y + 1) * stride])
    ihdr = struct.pack(">IIBBBBB", width, height, 16, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(bytes(rows), 6)) + chunk(b"IEND", b""))


def read_exactly(f, n):
    data = f.read(n)
    if data is None or len(data) != n:
        raise RuntimeError("the camera socket closed after %d of %d pixel bytes"
                           % (0 if data is None else len(data), n))
    return data


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--socket", required=True, help="gonio sim's camera socket")
    ap.add_argument("--exposure-us", required=True, type=int, help="exposure, microseconds")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--raw", help="also write the socket's raw pixel bytes here")
    a = ap.parse_args()
    try:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(a.socket)
        f = s.makefile("rwb")
        f.write(json.dumps({"exposure_us": a.exposure_us}).encode() + b"\n")
        f.flush()
        header = json.loads(f.readline() or b"{}")
        if "error" in header or "bytes" not in header:
            raise RuntimeError("the camera socket answered %r" % (header,))
        w, h, ch = header["width"], header["height"], header["channels"]
        if ch != 3 or header["bytes"] != w * h * 6:
            raise RuntimeError("unexpected frame header %r" % (header,))
        raw = read_exactly(f, header["bytes"])
        s.close()
    except (OSError, ValueError, RuntimeError) as e:
        print("sim_camera.py: %s: %s" % (a.socket, e), file=sys.stderr)
        return 1
    pixels = struct.unpack("<%dH" % (w * h * 3), raw)
    if max(pixels) > 4095:
        print("sim_camera.py: a value above 12 bits (%d)" % max(pixels), file=sys.stderr)
        return 1
    with open(a.out, "wb") as out:
        out.write(png_rgb16(w, h, pixels))
    if a.raw:
        with open(a.raw, "wb") as out:
            out.write(raw)
    return 0


if __name__ == "__main__":
    sys.exit(main())
