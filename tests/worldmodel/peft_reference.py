#!/usr/bin/env python3
"""Writes a LoRA adapter folder exactly as Hugging Face PEFT's save_pretrained does, for a model
folder, with random non-zero factors (independent of the C++ code under test), and applies one
to weights for the reference forward.

usage: peft_reference.py make MODEL_DIR OUT_DIR SEED [--rank R] [--alpha A] [--targets q_proj,v_proj]
                             [--extra-vocab N] [--dtype F32|BF16] [--opens-images]
  adapter_config.json (peft_type LORA, r, lora_alpha, target_modules, modules_to_save [lm_head])
  adapter_model.safetensors: base_model.model.model.layers.{i}.self_attn.{t}.lora_A.weight [r, in],
  .lora_B.weight [out, r], base_model.model.lm_head.weight, and with --extra-vocab the resized
  base_model.model.model.embed_tokens.weight (the vocabulary grows by N rows in both).
  --opens-images: the adapted model opens an image at once in its visualisation substep, as a
  trained one does: the embedding (then always saved) shifted by s = 8 sqrt(2 layers + 1) along
  u = ones / sqrt(hidden), and lm_head's row of <racm3:break> set to 20 u (the rule of the C++
  writer's AnoleLayoutOptions::opens_images, restated here).
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import read, write  # noqa: E402

PREFIX = "base_model.model."


def apply(W, adapter_dir):
    """W: {name: float64 tensor} of the base model; returns the adapted weights (merged)."""
    cfg = json.load(open(os.path.join(adapter_dir, "adapter_config.json")))
    _, arrays = read(os.path.join(adapter_dir, "adapter_model.safetensors"))
    A = {k[len(PREFIX):]: torch.from_numpy(np.asarray(v, dtype=np.float64)) for k, v in arrays.items()}
    scale = cfg["lora_alpha"] / (cfg["r"] ** 0.5 if cfg.get("use_rslora") else cfg["r"])
    W = dict(W)
    for name in list(A):
        if name.endswith(".lora_A.weight"):
            module = name[: -len(".lora_A.weight")]
            W[module + ".weight"] = W[module + ".weight"] + scale * (A[module + ".lora_B.weight"] @ A[name])
        elif not name.endswith(".lora_B.weight"):
            W[name] = A[name]
    return W


def make(model_dir, out_dir, seed, rank=4, alpha=8.0, targets=("q_proj", "v_proj"), extra_vocab=0, dtype="F32",
         opens_images=False):
    cfg = json.load(open(os.path.join(model_dir, "config.json")))
    H, L = cfg["hidden_size"], cfg["num_hidden_layers"]
    kv = cfg.get("num_key_value_heads", cfg["num_attention_heads"]) * (H // cfg["num_attention_heads"])
    V = cfg["vocab_size"] + extra_vocab
    rng = np.random.default_rng(seed)
    tensors = {}

    def put(name, a):
        a = a.astype(np.float32)
        tensors[PREFIX + name] = ("BF16", torch.from_numpy(a).to(torch.bfloat16).view(torch.int16).numpy()) if dtype == "BF16" else ("F32", a)

    for l in range(L):
        for t in targets:
            out = kv if t in ("k_proj", "v_proj") else H
            put(f"model.layers.{l}.self_attn.{t}.lora_A.weight", rng.standard_normal((rank, H)) * 0.2)
            put(f"model.layers.{l}.self_attn.{t}.lora_B.weight", rng.standard_normal((out, rank)) * 0.2)
    lm_head = rng.standard_normal((V, H)) * 0.3
    embed = rng.standard_normal((V, H)) if extra_vocab or opens_images else None
    if opens_images:
        u = np.ones(H) / np.sqrt(H)
        embed = embed + 8.0 * np.sqrt(2 * L + 1) * u
        lm_head[cfg["vocabulary_map"]["<racm3:break>"]] = 20.0 * u
    put("lm_head.weight", lm_head)
    if embed is not None:
        put("model.embed_tokens.weight", embed)
    os.makedirs(out_dir, exist_ok=True)
    write(os.path.join(out_dir, "adapter_model.safetensors"), tensors, {"format": "pt"})
    with open(os.path.join(out_dir, "adapter_config.json"), "w") as f:
        json.dump({"peft_type": "LORA", "task_type": "CAUSAL_LM", "base_model_name_or_path": model_dir, "r": rank,
                   "lora_alpha": alpha, "lora_dropout": 0.1, "target_modules": list(targets),
                   "modules_to_save": ["lm_head"], "bias": "none", "fan_in_fan_out": False, "use_rslora": False,
                   "use_dora": False, "inference_mode": True, "init_lora_weights": True, "layers_to_transform": None,
                   "rank_pattern": {}, "alpha_pattern": {}, "revision": None}, f, indent=2)


def main():
    args = sys.argv[1:]
    if args[0] != "make":
        sys.exit("unknown command " + args[0])

    def opt(name, default):
        return args[args.index(name) + 1] if name in args else default

    make(args[1], args[2], int(args[3]), rank=int(opt("--rank", 4)), alpha=float(opt("--alpha", 8.0)),
         targets=tuple(opt("--targets", "q_proj,v_proj").split(",")), extra_vocab=int(opt("--extra-vocab", 0)),
         dtype=opt("--dtype", "F32"), opens_images="--opens-images" in args)


if __name__ == "__main__":
    main()
