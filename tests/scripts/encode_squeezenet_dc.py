#!/usr/bin/env python3
"""Test helper: writes a dense SqueezeNet v1.0 .caffemodel (as laid out by scripts/fetch_data.sh)
in the Deep Compression format of songhan/SqueezeNet-Deep-Compression's compressed_SqueezeNet.net,
so that an offline mirror can serve it. The publisher's codebook order cannot be recovered from the
dense weights (it is sorted here), so the bytes differ from the publisher's file, but decoding gives
back the dense model exactly.

Usage: encode_squeezenet_dc.py DENSE.caffemodel OUT.net
"""
import struct
import sys


def varint(b, i):
    r = s = 0
    while True:
        c = b[i]
        i += 1
        r |= (c & 0x7F) << s
        s += 7
        if c < 0x80:
            return r, i


def fields(b):
    """(number, payload) of the length-delimited fields of a protobuf message."""
    i, out = 0, []
    while i < len(b):
        key, i = varint(b, i)
        if key & 7 != 2:
            sys.exit(f"unexpected wire type {key & 7} (field {key >> 3})")
        n, i = varint(b, i)
        out.append((key >> 3, b[i:i + n]))
        i += n
    return out


def main():
    dense, out_path = sys.argv[1], sys.argv[2]
    counts, bodies = [], []
    for number, layer in fields(open(dense, "rb").read()):
        if number != 100:
            continue
        blobs = [payload for f, payload in fields(layer) if f == 7]
        data = [dict(fields(blob))[5] for blob in blobs]
        weights, bias = data
        words = [weights[i:i + 4] for i in range(0, len(weights), 4)]
        zero = b"\0\0\0\0"
        values = sorted({w for w in words if w != zero}, key=lambda w: struct.unpack("<f", w)[0])
        if len(values) > 255:
            sys.exit(f"{len(values)} distinct weights in a layer: not a Deep Compression model")
        book = [zero] + values
        while len(book) < 256:  # unused entries
            book.append(struct.pack("<f", 1000.0 + len(book)))
        code_of = {w: c for c, w in enumerate(book)}
        codes, gaps, prev = bytearray(), [], -1
        for pos, w in enumerate(words):
            if w == zero:
                continue
            while pos - prev - 1 > 15:  # filler entry of code 0, 16 positions on
                codes.append(0)
                gaps.append(15)
                prev += 16
            codes.append(code_of[w])
            gaps.append(pos - prev - 1)
            prev = pos
        if len(gaps) % 2:
            gaps.append(0)
        packed = bytes(gaps[i] | gaps[i + 1] << 4 for i in range(0, len(gaps), 2))
        counts.append(len(codes))
        bodies.append(b"".join(book) + bias + bytes(codes) + packed)
    with open(out_path, "wb") as out:
        out.write(struct.pack(f"<{len(counts)}I", *counts))
        for body in bodies:
            out.write(body)


main()
