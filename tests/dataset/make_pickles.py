#!/usr/bin/env python3
"""Writes traj_data.pkl variants with Python's own pickle + numpy for the C++ reader tests.

usage: make_pickles.py OUTDIR   (one sub-folder per case, plus expected.json)
"""
import json
import os
import pickle
import sys

import numpy as np

out = sys.argv[1]
T = 5
pos = np.array([[0.5 * i, 0.1 * i * i] for i in range(T)], dtype=np.float64)
yaw = np.array([0.1 * i - 0.2 for i in range(T)], dtype=np.float64)
cases = {}


def write(name, obj, protocol, patch=None):
    d = os.path.join(out, name)
    os.makedirs(d, exist_ok=True)
    blob = pickle.dumps(obj, protocol=protocol)
    if patch:
        blob = patch(blob)
    with open(os.path.join(d, "traj_data.pkl"), "wb") as f:
        f.write(blob)
    cases[name] = {"position": pos.tolist(), "yaw": yaw.tolist()}


for p in (2, 3, 4, 5):
    write(f"f8_protocol{p}", {"position": pos, "yaw": yaw, "delta": np.diff(np.c_[pos, yaw], axis=0)}, p)
write("f4", {"position": pos.astype(np.float32), "yaw": yaw.astype(np.float32)}, 4)
cases["f4"] = {"position": pos.astype(np.float32).astype(np.float64).tolist(), "yaw": yaw.astype(np.float32).astype(np.float64).tolist()}
ipos = np.arange(2 * T, dtype=np.int64).reshape(T, 2) - 3
write("i8", {"position": ipos, "yaw": np.arange(T, dtype=np.int64)}, 4)
cases["i8"] = {"position": ipos.astype(float).tolist(), "yaw": list(map(float, range(T)))}
write("fortran", {"position": np.asfortranarray(pos), "yaw": yaw}, 4)
write("yaw_column", {"position": pos, "yaw": yaw.reshape(T, 1)}, 4)
# Go Stanford style: object arrays of numpy scalars and of 1-element arrays.
obj_pos = np.empty((T, 2), dtype=object)
for i in range(T):
    for k in range(2):
        obj_pos[i, k] = np.float64(pos[i, k])
obj_yaw = np.empty((T,), dtype=object)
for i in range(T):
    obj_yaw[i] = np.array([yaw[i]])
write("object_arrays", {"position": obj_pos, "yaw": obj_yaw}, 4)
write("extra_keys", {"position": pos, "yaw": yaw, "note": "ignored", "speeds": [1, 2, 3]}, 4)
# numpy 2.x module paths (protocol 2 writes GLOBAL as text lines, so a text replacement is exact).
write("numpy2_paths", {"position": pos, "yaw": yaw}, 2,
      patch=lambda b: b.replace(b"numpy.core.multiarray", b"numpy._core.multiarray"))
# Failures.
write("missing_yaw", {"position": pos}, 4)
write("bad_shape", {"position": pos.reshape(-1), "yaw": yaw}, 4)
write("not_a_dict", [pos, yaw], 4)


class Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


write("evil_global", {"position": pos, "yaw": yaw, "x": Evil()}, 4)
with open(os.path.join(out, "expected.json"), "w") as f:
    json.dump(cases, f)
print("ok")
