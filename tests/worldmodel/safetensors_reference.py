#!/usr/bin/env python3
"""Independent safetensors reader/writer (struct + json + numpy + torch) used by the C++ tests.

argv[1]: a file written by uniwm to check; argv[2]: a file to write for uniwm to read.
"""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import read, write  # noqa: E402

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
