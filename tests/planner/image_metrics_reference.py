#!/usr/bin/env python3
"""scikit-image's SSIM and PSNR of two images, the reference for `uniwm metrics image`.

usage: image_metrics_reference.py A.png B.png   -> {"ssim": ..., "psnr": ...}
"""
import json
import sys

import numpy as np
from PIL import Image
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

a = np.asarray(Image.open(sys.argv[1]).convert("RGB"))
b = np.asarray(Image.open(sys.argv[2]).convert("RGB"))
s = structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=255,
                          channel_axis=2)
p = peak_signal_noise_ratio(a, b, data_range=255)
print(json.dumps({"ssim": float(s), "psnr": float(p)}))
