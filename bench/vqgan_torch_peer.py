#!/usr/bin/env python3
"""PyTorch's CPU convolutions on the Chameleon VQGAN (full Anole vq_config, random float32
weights), the speed peer of bench/vqgan_bench: encode (pixels -> codes) and decode (codes ->
pixels) at the given sizes (448 by default), in NCHW and channels-last layouts, best of 2
after a warm-up.

usage: vqgan_torch_peer.py THREADS [SIZE...]
"""
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "worldmodel"))
import vqgan_reference as ref  # noqa: E402

FULL_VQ = {"embed_dim": 256, "num_embeddings": 8192, "latent_channels": 256, "base_channels": 128,
           "in_channels": 3, "out_channels": 3, "channel_multiplier": [1, 1, 2, 2, 4], "num_res_blocks": 2,
           "attn_resolutions": [], "attn_type": "vanilla", "resolution": 512, "double_latent": False}


def best_of(fn, reps=2):
    fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    threads = int(sys.argv[1])
    sizes = [int(s) for s in sys.argv[2:]] or [448]
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    W = {n: torch.randn(s) / (max(1, int(torch.tensor(s[1:]).prod())) ** 0.5 if len(s) > 1 else 1.0)
         for n, s in ref.shapes(FULL_VQ).items()}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), mkldnn {torch.backends.mkldnn.is_available()}")
    with torch.no_grad():
        for layout in ("nchw", "channels_last"):
            fmt = torch.channels_last if layout == "channels_last" else torch.contiguous_format
            Wl = {n: (w.contiguous(memory_format=fmt) if w.dim() == 4 else w) for n, w in W.items()}
            for size in sizes:
                x = torch.rand(1, 3, size, size).mul(2).sub(1).contiguous(memory_format=fmt)
                e = Wl[ref.P + "quantize.embedding.weight"]

                def encode():
                    z = ref.encode_latent(FULL_VQ, Wl, x)
                    flat = z[0].permute(1, 2, 0).reshape(-1, z.shape[1])
                    return ((flat ** 2).sum(1, keepdim=True) + (e ** 2).sum(1) - 2 * flat @ e.T).argmin(1)

                grid = size // 16
                codes = [(i * 2654435761) % 8192 for i in range(grid * grid)]
                enc = best_of(encode)
                dec = best_of(lambda: ref.decode_pixels(FULL_VQ, Wl, codes, grid))
                print(f"pytorch {layout} {size}px threads {threads}: encode {enc * 1000:.0f} ms, decode {dec * 1000:.0f} ms")


if __name__ == "__main__":
    main()
