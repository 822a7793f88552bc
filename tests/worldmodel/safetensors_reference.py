#!/usr/bin/env python3
"""Independent safetensors reader/writer (struct + json + numpy + torch) used by the C++ tests.

argv[1]: a file written by uniwm to check; argv[2]: a file to write for uniwm to read.
"""
import json
import struct
import sys

import numpy as np
import torch


def read(path):
    with open(path, "rb") as f:
        blob = f.read()
    (n,) = struct.unpack("<Q", blob[:8])
    assert n % 8 == 0, "header not padded to 8 bytes"
    header = json.loads(blob[8:8 + n])
    data = blob[8 + n:]
    out = {}
    for name, e in header.items():
        if name == "__metadata__":
            continue
        b, end = e["data_offsets"]
        raw = data[b:end]
        if e["dtype"] == "BF16":
            arr = torch.frombuffer(bytearray(raw), dtype=torch.bfloat16).float().numpy()
        else:
            arr = np.frombuffer(raw, dtype={"F32": "<f4", "F16": "<f2", "I64": "<i8", "I32": "<i4", "U8": "u1"}[e["dtype"]])
        out[name] = arr.reshape(e["shape"])
    return header.get("__metadata__", {}), out


def write(path, tensors, metadata):
    header, blobs, off = {"__metadata__": metadata}, [], 0
    for name, (dtype, arr) in tensors.items():
        raw = arr if isinstance(arr, bytes) else arr.tobytes()
        header[name] = {"dtype": dtype, "shape": list(arr.shape) if hasattr(arr, "shape") else [len(raw) // 2],
                        "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(blobs))


meta, t = read(sys.argv[1])
assert meta == {"who": "uniwm"}, meta
want = np.array([0.5, -1.25, 3.0, 1024.0], dtype=np.float32)
assert np.array_equal(t["t.f32"].reshape(-1), want), t["t.f32"]
assert t["t.f32"].shape == (2, 2)
assert np.array_equal(t["t.f16"].astype(np.float32), want), t["t.f16"]
assert np.array_equal(t["t.bf16"], want), t["t.bf16"]
assert list(t["t.i64"]) == [5, -6]

x = np.array([1.5, -2.0, 0.25], dtype=np.float32)
bf16 = torch.tensor(x).to(torch.bfloat16).view(torch.int16).numpy().astype("<i2")
bf16_arr = np.frombuffer(bf16.tobytes(), dtype="<u2")
write(sys.argv[2], {
    "x.f32": ("F32", x.astype("<f4")),
    "x.f16": ("F16", x.astype("<f2")),
    "x.bf16": ("BF16", bf16_arr),
    "x.u8": ("U8", np.array([[1, 2], [3, 4]], dtype=np.uint8)),
}, {"writer": "python"})
print("ok")
