"""Independent safetensors reading and writing (struct + json + numpy + torch), shared by the
Python reference scripts of the tests."""
import json
import struct

import numpy as np
import torch

_NUMPY = {"F32": "<f4", "F16": "<f2", "I64": "<i8", "I32": "<i4", "U8": "u1"}


def read(path):
    """Returns (metadata, {name: numpy array}); BF16 is decoded to float32 through torch."""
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
            arr = np.frombuffer(raw, dtype=_NUMPY[e["dtype"]])
        out[name] = arr.reshape(e["shape"])
    return header.get("__metadata__", {}), out


def write(path, tensors, metadata):
    """tensors: {name: (dtype, numpy array)}."""
    header, blobs, off = {"__metadata__": metadata}, [], 0
    for name, (dtype, arr) in tensors.items():
        raw = arr.tobytes()
        header[name] = {"dtype": dtype, "shape": list(arr.shape), "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(blobs))
