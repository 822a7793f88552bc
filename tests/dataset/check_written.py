#!/usr/bin/env python3
"""Loads a trajectory folder written by uniwm with Python's pickle + numpy and prints it as JSON."""
import json
import pickle
import sys

import numpy as np

d = pickle.load(open(sys.argv[1] + "/traj_data.pkl", "rb"))
assert d["position"].dtype == np.float64 and d["yaw"].dtype == np.float64
print(json.dumps({k: np.asarray(v).tolist() for k, v in d.items()}))
