#!/usr/bin/env python3
"""Independent reference of the Chameleon language model forward pass (PyTorch, float64),
written from the Hugging Face ChameleonModel equations, to check `uniwm forward`.

usage: chameleon_reference.py MODEL_DIR TOKENS(comma) LOGITS.f32 [TOL] [--adapter PEFT_DIR]
Prints the max abs difference; exits 1 when it exceeds TOL (default 1e-4).
"""
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import read  # noqa: E402

DT = torch.float64


def load_safetensors(path):
    _, arrays = read(path)
    return {name: torch.from_numpy(np.asarray(a, dtype=np.float64)) for name, a in arrays.items()}


def rms_norm(x, w, eps):
    return w * (x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + eps))


def rotate_half(x):
    h = x.shape[-1] // 2
    return torch.cat((-x[..., h:], x[..., :h]), dim=-1)


def forward(cfg, W, tokens):
    H, nh, nkv = cfg["hidden_size"], cfg["num_attention_heads"], cfg.get("num_key_value_heads", cfg["num_attention_heads"])
    d = H // nh
    eps = cfg.get("rms_norm_eps", 1e-5)
    theta = cfg.get("rope_theta", 10000.0)
    swin = cfg.get("swin_norm", False)
    T = len(tokens)
    x = W["model.embed_tokens.weight"][torch.tensor(tokens)]
    inv_freq = 1.0 / (theta ** (torch.arange(0, d, 2, dtype=DT) / d))
    freqs = torch.outer(torch.arange(T, dtype=DT), inv_freq)
    emb = torch.cat((freqs, freqs), dim=-1)
    cos, sin = emb.cos()[:, None, :], emb.sin()[:, None, :]
    mask = torch.full((T, T), float("-inf"), dtype=DT).triu(1)
    for l in range(cfg["num_hidden_layers"]):
        p = f"model.layers.{l}."
        a_in = x if swin else rms_norm(x, W[p + "input_layernorm.weight"], eps)
        q = (a_in @ W[p + "self_attn.q_proj.weight"].T).reshape(T, nh, d)
        k = (a_in @ W[p + "self_attn.k_proj.weight"].T).reshape(T, nkv, d)
        v = (a_in @ W[p + "self_attn.v_proj.weight"].T).reshape(T, nkv, d)
        q = F.layer_norm(q, (d,), eps=1e-5) * W[p + "self_attn.q_norm.weight"] + W[p + "self_attn.q_norm.bias"]
        k = F.layer_norm(k, (d,), eps=1e-5) * W[p + "self_attn.k_norm.weight"] + W[p + "self_attn.k_norm.bias"]
        q = q * cos + rotate_half(q) * sin
        k = k * cos + rotate_half(k) * sin
        rep = nh // nkv
        k = k.repeat_interleave(rep, dim=1)
        v = v.repeat_interleave(rep, dim=1)
        scores = torch.einsum("thd,shd->hts", q, k) / math.sqrt(d) + mask
        att = torch.einsum("hts,shd->thd", scores.softmax(-1), v).reshape(T, H)
        o = att @ W[p + "self_attn.o_proj.weight"].T
        if swin:
            x = x + rms_norm(o, W[p + "input_layernorm.weight"], eps)
            m = F.silu(x @ W[p + "mlp.gate_proj.weight"].T) * (x @ W[p + "mlp.up_proj.weight"].T)
            x = x + rms_norm(m @ W[p + "mlp.down_proj.weight"].T, W[p + "post_attention_layernorm.weight"], eps)
        else:
            x = x + o
            h = rms_norm(x, W[p + "post_attention_layernorm.weight"], eps)
            m = F.silu(h @ W[p + "mlp.gate_proj.weight"].T) * (h @ W[p + "mlp.up_proj.weight"].T)
            x = x + m @ W[p + "mlp.down_proj.weight"].T
    x = rms_norm(x, W["model.norm.weight"], eps)
    return x @ W["lm_head.weight"].T


def main():
    args = sys.argv[1:]
    adapter = None
    if "--adapter" in args:
        adapter = args[args.index("--adapter") + 1]
        del args[args.index("--adapter"):args.index("--adapter") + 2]
    model_dir, tokens, logits_path = args[0], [int(t) for t in args[1].split(",")], args[2]
    tol = float(args[3]) if len(args) > 3 else 1e-4
    cfg = json.load(open(f"{model_dir}/config.json"))
    index = f"{model_dir}/model.safetensors.index.json"
    if os.path.exists(index):
        W = {}
        for shard in sorted(set(json.load(open(index))["weight_map"].values())):
            W.update(load_safetensors(f"{model_dir}/{shard}"))
    else:
        W = load_safetensors(f"{model_dir}/model.safetensors")
    if adapter:
        from peft_reference import apply
        W = apply(W, adapter)
    ref = forward(cfg, W, tokens).numpy()
    ours = np.fromfile(logits_path, dtype="<f4").reshape(ref.shape)
    diff = float(np.abs(ours - ref).max())
    print(f"max_abs_diff {diff:.3e} logits_absmax {np.abs(ref).max():.3e}")
    sys.exit(0 if diff <= tol else 1)


if __name__ == "__main__":
    main()
