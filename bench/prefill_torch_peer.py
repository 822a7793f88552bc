#!/usr/bin/env python3
"""PyTorch's CPU BF16 on the shapes of bench/backbone_bench's Anole-layer prefill, its speed
peer: one Chameleon decoder layer (hidden 4096, 32 heads, MLP 11008, q/k layer norm, RoPE,
causal softmax attention) over T tokens with BF16 weights and activations, as Hugging Face runs
a model loaded with torch_dtype=bfloat16; and the layer's biggest matmul alone. Best of 3 after
a warm-up; FLOPs counted as backbone_bench counts them (matmuls, causal attention as computed).

usage: prefill_torch_peer.py THREADS [TOKENS=784]
"""
import math
import sys
import time

import torch
import torch.nn.functional as F

H, HEADS, INTER = 4096, 32, 11008


def best_of(fn, reps=3):
    fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def rotate_half(x):
    h = x.shape[-1] // 2
    return torch.cat((-x[..., h:], x[..., :h]), dim=-1)


def main():
    threads = int(sys.argv[1])
    T = int(sys.argv[2]) if len(sys.argv) > 2 else 784
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    bf = torch.bfloat16
    d = H // HEADS

    def w(o, i):
        return (torch.randn(o, i) / math.sqrt(i)).to(bf)

    W = {"q": w(H, H), "k": w(H, H), "v": w(H, H), "o": w(H, H), "gate": w(INTER, H), "up": w(INTER, H), "down": w(H, INTER)}
    norm = torch.ones(H, dtype=bf)
    x = torch.randn(T, H).to(bf)
    inv_freq = 1.0 / (10000.0 ** (torch.arange(0, d, 2, dtype=torch.float32) / d))
    freqs = torch.outer(torch.arange(T, dtype=torch.float32), inv_freq)
    emb = torch.cat((freqs, freqs), dim=-1)
    cos, sin = emb.cos()[:, None, :].to(bf), emb.sin()[:, None, :].to(bf)
    mask = torch.full((T, T), float("-inf")).triu(1).to(bf)

    def rms(v):
        return norm * (v * torch.rsqrt(v.float().pow(2).mean(-1, keepdim=True) + 1e-5).to(bf))

    def layer():
        with torch.no_grad():
            a = rms(x)
            q = F.linear(a, W["q"]).reshape(T, HEADS, d)
            k = F.linear(a, W["k"]).reshape(T, HEADS, d)
            v = F.linear(a, W["v"]).reshape(T, HEADS, d)
            q = F.layer_norm(q, (d,), eps=1e-5)
            k = F.layer_norm(k, (d,), eps=1e-5)
            q = q * cos + rotate_half(q) * sin
            k = k * cos + rotate_half(k) * sin
            scores = torch.einsum("thd,shd->hts", q, k) / math.sqrt(d) + mask
            att = torch.einsum("hts,shd->thd", scores.softmax(-1), v).reshape(T, H)
            h = x + F.linear(att, W["o"])
            m = rms(h)
            return h + F.linear(F.silu(F.linear(m, W["gate"])) * F.linear(m, W["up"]), W["down"])

    per_token = 2.0 * (4 * H * H + 3 * H * INTER)
    attn = sum(2.0 * 2.0 * H * (t + 1) for t in range(T))
    s = best_of(layer)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), mkldnn bf16 {torch.backends.mkldnn.is_available()}")
    print(f"layer prefill T={T} bf16: {s * 1e3:.1f} ms, {(per_token * T + attn) / s / 1e9:.1f} GFLOP/s, {T / s:.1f} tokens/s")
    a = torch.randn(T, H).to(bf)
    s = best_of(lambda: F.linear(a, W["gate"]))
    print(f"matmul [{T}, {H}] x [{H}, {INTER}] bf16: {s * 1e3:.2f} ms, {2.0 * T * H * INTER / s / 1e9:.1f} GFLOP/s")


if __name__ == "__main__":
    main()
