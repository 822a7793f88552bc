#!/usr/bin/env python3
"""memory_bank.py's arithmetic, literally, to check the published-code compatibility setting
(AttentionMemory::published_quirks). Written from the official code's CustomAnoleAttention:
in a memory layer the parent attention appends the normed K/V to the cache, then the memory
path recomputes q and k without q/k norm, stores the span's un-normed K/V (initialisation
pass) or replaces the span's queries by their attention over the stored K/V, appends the
un-normed K/V to the cache a second time and runs SDPA over the whole cache (is_causal for the
prompt: top-left aligned, as torch does when the key length differs).

usage: memory_bank_reference.py MODEL_DIR CASE.json OURS.f32 [TOL]
CASE.json: {"prompt": [...], "span": [begin, end], "layers": [...], "decode": [...]}
OURS.f32: for each layer the extracted K then V ([span, kv_dim]), the prompt's last logits, then
one row of logits per decoded token. Prints the max abs difference; exits 1 above TOL (1e-4).
"""
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from chameleon_reference import DT, load_safetensors, rms_norm, rotate_half  # noqa: E402


class Model:
    def __init__(self, cfg, W, memory_layers):
        self.cfg, self.W, self.memory_layers = cfg, W, set(memory_layers)
        self.H, self.nh = cfg["hidden_size"], cfg["num_attention_heads"]
        self.nkv = cfg.get("num_key_value_heads", self.nh)
        self.d = self.H // self.nh
        self.stored = {}  # layer -> (k, v) un-normed, [1, nkv, span, d]

    def rope(self, x, positions):
        theta = self.cfg.get("rope_theta", 10000.0)
        inv = 1.0 / (theta ** (torch.arange(0, self.d, 2, dtype=DT) / self.d))
        f = torch.outer(torch.tensor(positions, dtype=DT), inv)
        emb = torch.cat((f, f), dim=-1)
        return x * emb.cos()[None, None] + rotate_half(x) * emb.sin()[None, None]

    def norm_heads(self, x, p, which):
        x = F.layer_norm(x.transpose(1, 2), (self.d,), eps=1e-5)
        return (x * self.W[p + f"self_attn.{which}_norm.weight"] + self.W[p + f"self_attn.{which}_norm.bias"]).transpose(1, 2)

    def sdpa(self, q, k, v, is_causal):
        """F.scaled_dot_product_attention as torch documents it (Debian's torch predates it):
        is_causal masks with ones(L, S).tril(0), aligned top-left when S differs from L."""
        rep = self.nh // self.nkv
        k, v = k.repeat_interleave(rep, 1), v.repeat_interleave(rep, 1)
        s = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
        if is_causal:
            keep = torch.ones(q.shape[2], k.shape[2], dtype=torch.bool).tril(0)
            s = s.masked_fill(~keep, float("-inf"))
        return s.softmax(-1) @ v

    def forward(self, tokens, cache, span, init, use_memory):
        W, eps = self.W, self.cfg.get("rms_norm_eps", 1e-5)
        T = len(tokens)
        first = cache[0][0].shape[2] if cache[0][0] is not None else 0
        positions = list(range(first, first + T))
        x = W["model.embed_tokens.weight"][torch.tensor(tokens)]
        for l in range(self.cfg["num_hidden_layers"]):
            p = f"model.layers.{l}."
            a = rms_norm(x, W[p + "input_layernorm.weight"], eps)
            shape = lambda t, h: t.reshape(1, T, h, self.d).transpose(1, 2)  # noqa: E731
            q = shape(a @ W[p + "self_attn.q_proj.weight"].T, self.nh)
            k = shape(a @ W[p + "self_attn.k_proj.weight"].T, self.nkv)
            v = shape(a @ W[p + "self_attn.v_proj.weight"].T, self.nkv)
            qn, kn = self.rope(self.norm_heads(q, p, "q"), positions), self.rope(self.norm_heads(k, p, "k"), positions)
            ks, vs = cache[l]
            append = lambda ks, vs, k, v: (k if ks is None else torch.cat((ks, k), 2), v if vs is None else torch.cat((vs, v), 2))  # noqa: E731
            ks, vs = append(ks, vs, kn, v)  # the parent attention's cache update
            if use_memory and l in self.memory_layers:
                qr, kr = self.rope(q, positions), self.rope(k, positions)
                if init:
                    self.stored[l] = (kr[:, :, span[0]:span[1]].clone(), v[:, :, span[0]:span[1]].clone())
                elif l in self.stored and T > 1:  # the call's input holds the span (the prompt)
                    sk, sv = self.stored[l]
                    qr = qr.clone()
                    qr[:, :, span[0]:span[1]] = self.sdpa(qr[:, :, span[0]:span[1]], sk, sv, False)
                ks, vs = append(ks, vs, kr, v)  # appended a second time
                att = self.sdpa(qr, ks, vs, T > 1)
            else:
                rep = self.nh // self.nkv
                mask = torch.full((T, ks.shape[2]), float("-inf"), dtype=DT).triu(first + 1)
                s = qn @ ks.repeat_interleave(rep, 1).transpose(-1, -2) / math.sqrt(self.d) + mask
                att = s.softmax(-1) @ vs.repeat_interleave(rep, 1)
            cache[l] = (ks, vs)
            x = x + att.transpose(1, 2).reshape(T, self.H) @ W[p + "self_attn.o_proj.weight"].T
            h = rms_norm(x, W[p + "post_attention_layernorm.weight"], eps)
            x = x + (F.silu(h @ W[p + "mlp.gate_proj.weight"].T) * (h @ W[p + "mlp.up_proj.weight"].T)) @ W[p + "mlp.down_proj.weight"].T
        x = rms_norm(x, W["model.norm.weight"], eps)
        return x[-1] @ W["lm_head.weight"].T


def main():
    model_dir, case_path, ours_path = sys.argv[1:4]
    tol = float(sys.argv[4]) if len(sys.argv) > 4 else 1e-4
    cfg = json.load(open(f"{model_dir}/config.json"))
    case = json.load(open(case_path))
    m = Model(cfg, load_safetensors(f"{model_dir}/model.safetensors"), case["layers"])
    L = cfg["num_hidden_layers"]
    m.forward(case["prompt"], [(None, None)] * L, case["span"], init=True, use_memory=True)  # initialisation pass
    parts = []
    for l in case["layers"]:
        k, v = m.stored[l]
        parts += [k.transpose(1, 2).reshape(-1), v.transpose(1, 2).reshape(-1)]
    cache = [(None, None)] * L
    parts.append(m.forward(case["prompt"], cache, case["span"], init=False, use_memory=True))
    for t in case["decode"]:
        parts.append(m.forward([t], cache, case["span"], init=False, use_memory=True))
    ref = torch.cat(parts).numpy()
    ours = np.fromfile(ours_path, dtype="<f4")
    if ours.shape != ref.shape:
        print(f"size {ours.shape} against the reference's {ref.shape}")
        sys.exit(1)
    diff = float(np.abs(ours - ref).max())
    print(f"max_abs_diff {diff:.3e} absmax {np.abs(ref).max():.3e}")
    sys.exit(0 if diff <= tol else 1)


if __name__ == "__main__":
    main()
