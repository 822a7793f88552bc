#!/usr/bin/env python3
"""Independent reference of the Chameleon VQGAN and the Hugging Face Chameleon image processor
(PyTorch float64 + Pillow), written from the architecture (Hugging Face ChameleonVQVAE and the
decoder of Meta's vqgan.py), to check the C++ tokenizer.

usage:
  vqgan_reference.py make FOLDER SEED [--dtype BF16|F32] [--shards N]
      writes a small random Chameleon folder: config.json (vq_config), preprocessor_config.json,
      model-0000K-of-0000N.safetensors shards and model.safetensors.index.json
  vqgan_reference.py ids FOLDER CODES(comma)
      prints the vocabulary ids of VQ codes, as HF's ChameleonImageVocabularyMapping gives them
  vqgan_reference.py pillow CASES.json
      each case {"src", "dst", "width", "height", "filter"} (filter: Pillow's resample code)
  vqgan_reference.py run FOLDER SIZE CASES.json
      each case {"image", "codes", "encoded", "pixels", "decoded"}: writes to "encoded"
      {"indices": [...], "gaps": [...]} (codes and the distance gap to the second-best code);
      decodes "codes" to "pixels" (float32, H x W x 3, channels last) and "decoded" (PNG)
"""
import json
import os
import sys

import numpy as np
from PIL import Image

if sys.argv[1:2] != ["pillow"]:  # torch takes seconds to import; the resize check needs none of it
    import torch
    import torch.nn.functional as F
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from safetensors_io import read, write  # noqa: E402

P = "model.vqmodel."

SMALL_VQ = {
    "embed_dim": 16, "num_embeddings": 96, "latent_channels": 32, "base_channels": 32,
    "in_channels": 3, "out_channels": 3, "channel_multiplier": [1, 2, 2], "num_res_blocks": 1,
    "attn_resolutions": [16], "attn_type": "vanilla", "resolution": 64, "double_latent": False,
    "dropout": 0.0,
}


# ---- the architecture, as tensor shapes ---------------------------------------------------

def resnet_shapes(name, cin, cout):
    s = {f"{name}.norm1.weight": [cin], f"{name}.norm1.bias": [cin],
         f"{name}.conv1.weight": [cout, cin, 3, 3], f"{name}.conv1.bias": [cout],
         f"{name}.norm2.weight": [cout], f"{name}.norm2.bias": [cout],
         f"{name}.conv2.weight": [cout, cout, 3, 3], f"{name}.conv2.bias": [cout]}
    if cin != cout:
        s[f"{name}.nin_shortcut.weight"] = [cout, cin, 1, 1]
        s[f"{name}.nin_shortcut.bias"] = [cout]
    return s


def attn_shapes(name, c):
    s = {f"{name}.norm.weight": [c], f"{name}.norm.bias": [c]}
    for m in ("q", "k", "v", "proj_out"):
        s[f"{name}.{m}.weight"] = [c, c, 1, 1]
        s[f"{name}.{m}.bias"] = [c]
    return s


def shapes(vq):
    mult, base, nres = vq["channel_multiplier"], vq["base_channels"], vq["num_res_blocks"]
    attn = vq.get("attn_resolutions") or []
    s = {}
    e = P + "encoder."
    s[e + "conv_in.weight"], s[e + "conv_in.bias"] = [base, 3, 3, 3], [base]
    c, res = base, vq["resolution"]
    for i, m in enumerate(mult):
        for b in range(nres):
            s.update(resnet_shapes(f"{e}down.{i}.block.{b}", c, base * m))
            c = base * m
            if res in attn:
                s.update(attn_shapes(f"{e}down.{i}.attn.{b}", c))
        if i != len(mult) - 1:
            s[f"{e}down.{i}.downsample.conv.weight"], s[f"{e}down.{i}.downsample.conv.bias"] = [c, c, 3, 3], [c]
            res //= 2
    s.update(resnet_shapes(e + "mid.block_1", c, c))
    s.update(attn_shapes(e + "mid.attn_1", c))
    s.update(resnet_shapes(e + "mid.block_2", c, c))
    s[e + "norm_out.weight"], s[e + "norm_out.bias"] = [c], [c]
    s[e + "conv_out.weight"], s[e + "conv_out.bias"] = [vq["latent_channels"], c, 3, 3], [vq["latent_channels"]]
    s[P + "quant_conv.weight"], s[P + "quant_conv.bias"] = [vq["embed_dim"], vq["latent_channels"], 1, 1], [vq["embed_dim"]]
    s[P + "post_quant_conv.weight"], s[P + "post_quant_conv.bias"] = [vq["latent_channels"], vq["embed_dim"], 1, 1], [vq["latent_channels"]]
    s[P + "quantize.embedding.weight"] = [vq["num_embeddings"], vq["embed_dim"]]
    d = P + "decoder."
    c = base * mult[-1]
    res = vq["resolution"] // 2 ** (len(mult) - 1)
    s[d + "conv_in.weight"], s[d + "conv_in.bias"] = [c, vq["latent_channels"], 3, 3], [c]
    s.update(resnet_shapes(d + "mid.block_1", c, c))
    s.update(attn_shapes(d + "mid.attn_1", c))
    s.update(resnet_shapes(d + "mid.block_2", c, c))
    for i in reversed(range(len(mult))):
        for b in range(nres + 1):
            s.update(resnet_shapes(f"{d}up.{i}.block.{b}", c, base * mult[i]))
            c = base * mult[i]
            if res in attn:
                s.update(attn_shapes(f"{d}up.{i}.attn.{b}", c))
        if i != 0:
            s[f"{d}up.{i}.upsample.conv.weight"], s[f"{d}up.{i}.upsample.conv.bias"] = [c, c, 3, 3], [c]
            res *= 2
    s[d + "norm_out.weight"], s[d + "norm_out.bias"] = [c], [c]
    s[d + "conv_out.weight"], s[d + "conv_out.bias"] = [3, c, 3, 3], [3]
    return s


def make(folder, seed, dtype="BF16", shards=2):
    os.makedirs(folder, exist_ok=True)
    rng = np.random.default_rng(seed)
    vq = dict(SMALL_VQ)
    tensors = {}
    for name, shape in shapes(vq).items():
        if "norm" in name and name.endswith(".weight"):
            a = 1.0 + 0.1 * rng.standard_normal(shape)
        elif name.endswith(".bias"):
            a = 0.05 * rng.standard_normal(shape)
        elif "embedding" in name:
            a = rng.standard_normal(shape)
        else:
            fan_in = int(np.prod(shape[1:]))
            a = rng.standard_normal(shape) / np.sqrt(fan_in)
        tensors[name] = a.astype(np.float32)
    names = sorted(tensors)
    per = (len(names) + shards - 1) // shards
    weight_map = {}
    for k in range(shards):
        part = names[k * per:(k + 1) * per]
        fname = f"model-{k + 1:05d}-of-{shards:05d}.safetensors"
        out = {}
        for n in part:
            a = tensors[n]
            if dtype == "BF16":
                out[n] = ("BF16", torch.from_numpy(a).to(torch.bfloat16).view(torch.int16).numpy())
            else:
                out[n] = ("F32", a)
            weight_map[n] = fname
        write(os.path.join(folder, fname), out, {"format": "pt"})
    with open(os.path.join(folder, "model.safetensors.index.json"), "w") as f:
        json.dump({"metadata": {"total_size": 0}, "weight_map": weight_map}, f, indent=1)
    # Anole's layout in small: specials, the image codes (here at shuffled ids, so that nothing
    # may assume an offset), then the image markers.
    codes = vq["num_embeddings"]
    vocab = {"<s>": 0, "<pad>": 1, "</s>": 2, "<unk>": 3}
    for code, vid in enumerate(4 + rng.permutation(codes)):
        vocab["IMGIMG" + "".join(chr(ord("A") + int(d)) for d in str(code)) + "Z"] = int(vid)
    vocab.update({"<eoss>": codes + 4, "<racm3:break>": codes + 5, "<reserved08706>": codes + 6, "<image>": codes + 7})
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"model_type": "chameleon", "vq_config": vq, "vocabulary_map": vocab}, f, indent=1)
    with open(os.path.join(folder, "preprocessor_config.json"), "w") as f:
        json.dump({"crop_size": {"height": 64, "width": 64}, "do_center_crop": True, "do_convert_rgb": True,
                   "do_normalize": True, "do_rescale": True, "do_resize": True, "image_mean": [1.0, 1.0, 1.0],
                   "image_processor_type": "ChameleonImageProcessor", "image_std": [1.0, 1.0, 1.0],
                   "processor_class": "ChameleonProcessor", "resample": 1, "rescale_factor": 0.0078,
                   "size": {"shortest_edge": 64}}, f, indent=1)


# ---- the network ----------------------------------------------------------------------------

def load(folder):
    with open(os.path.join(folder, "config.json")) as f:
        vq = json.load(f)["vq_config"]
    with open(os.path.join(folder, "model.safetensors.index.json")) as f:
        files = sorted(set(json.load(f)["weight_map"].values()))
    W = {}
    for fn in files:
        _, arrays = read(os.path.join(folder, fn))
        W.update({n: torch.from_numpy(np.asarray(a, dtype=np.float64)) for n, a in arrays.items()})
    return vq, W


def conv(W, name, x, stride=1, padding=1):
    return F.conv2d(x, W[name + ".weight"], W[name + ".bias"], stride=stride, padding=padding)


def gn(W, name, x):
    return F.group_norm(x, 32, W[name + ".weight"], W[name + ".bias"], eps=1e-6)


def swish(x):
    return x * torch.sigmoid(x)


def resnet(W, name, x):
    h = conv(W, name + ".conv1", swish(gn(W, name + ".norm1", x)))
    h = conv(W, name + ".conv2", swish(gn(W, name + ".norm2", h)))
    if name + ".nin_shortcut.weight" in W:
        x = conv(W, name + ".nin_shortcut", x, padding=0)
    return x + h


def attention(W, name, x):
    h = gn(W, name + ".norm", x)
    q, k, v = (conv(W, f"{name}.{m}", h, padding=0) for m in ("q", "k", "v"))
    b, c, hh, ww = q.shape
    q = q.reshape(b, c, hh * ww).permute(0, 2, 1)
    w = torch.softmax(torch.bmm(q, k.reshape(b, c, hh * ww)) * c ** -0.5, dim=2)
    out = torch.bmm(v.reshape(b, c, hh * ww), w.permute(0, 2, 1)).reshape(b, c, hh, ww)
    return x + conv(W, name + ".proj_out", out, padding=0)


def encode_latent(vq, W, x):
    e = P + "encoder."
    x = conv(W, e + "conv_in", x)
    attn = vq.get("attn_resolutions") or []
    res = vq["resolution"]
    for i in range(len(vq["channel_multiplier"])):
        for b in range(vq["num_res_blocks"]):
            x = resnet(W, f"{e}down.{i}.block.{b}", x)
            if res in attn:
                x = attention(W, f"{e}down.{i}.attn.{b}", x)
        if i != len(vq["channel_multiplier"]) - 1:
            x = conv(W, f"{e}down.{i}.downsample.conv", F.pad(x, (0, 1, 0, 1)), stride=2, padding=0)
            res //= 2
    x = resnet(W, e + "mid.block_2", attention(W, e + "mid.attn_1", resnet(W, e + "mid.block_1", x)))
    x = conv(W, e + "conv_out", swish(gn(W, e + "norm_out", x)))
    return conv(W, P + "quant_conv", x, padding=0)


def decode_pixels(vq, W, codes, grid):
    d = P + "decoder."
    emb = W[P + "quantize.embedding.weight"][torch.tensor(codes)]
    x = emb.reshape(1, grid, grid, -1).permute(0, 3, 1, 2)
    x = conv(W, d + "conv_in", conv(W, P + "post_quant_conv", x, padding=0))
    x = resnet(W, d + "mid.block_2", attention(W, d + "mid.attn_1", resnet(W, d + "mid.block_1", x)))
    attn = vq.get("attn_resolutions") or []
    res = vq["resolution"] // 2 ** (len(vq["channel_multiplier"]) - 1)
    for i in reversed(range(len(vq["channel_multiplier"]))):
        for b in range(vq["num_res_blocks"] + 1):
            x = resnet(W, f"{d}up.{i}.block.{b}", x)
            if res in attn:
                x = attention(W, f"{d}up.{i}.attn.{b}", x)
        if i != 0:
            x = conv(W, f"{d}up.{i}.upsample.conv", F.interpolate(x, scale_factor=2.0, mode="nearest"))
            res *= 2
    return conv(W, d + "conv_out", swish(gn(W, d + "norm_out", x)))


# ---- the image processor (Hugging Face ChameleonImageProcessor's steps) ---------------------

def preprocess(path, size):
    img = Image.open(path)
    if img.mode != "RGB":
        rgba = np.array(img.convert("RGBA"))
        if (rgba[:, :, 3] < 255).any():
            a = rgba[:, :, 3:4] / 255.0
            img = Image.fromarray(((1 - a) * 255 + a * rgba[:, :, :3]).astype("uint8"), "RGB")
        else:
            img = img.convert("RGB")
    w, h = img.size
    short, long = min(w, h), max(w, h)
    if short != size:
        new_long = int(size * long / short)
        img = img.resize((new_long, size) if w > h else (size, new_long), resample=1)
    a = np.array(img)
    top, left = (a.shape[0] - size) // 2, (a.shape[1] - size) // 2
    a = a[top:top + size, left:left + size]
    x = (a.astype(np.float64) * 0.0078).astype(np.float32) - np.float32(1.0)
    return torch.from_numpy(x.astype(np.float64)).permute(2, 0, 1)[None]


def main():
    cmd = sys.argv[1]
    if cmd == "make":
        args = sys.argv[2:]
        dtype = args[args.index("--dtype") + 1] if "--dtype" in args else "BF16"
        shards = int(args[args.index("--shards") + 1]) if "--shards" in args else 2
        make(args[0], int(args[1]), dtype, shards)
    elif cmd == "ids":
        with open(os.path.join(sys.argv[2], "config.json")) as f:
            vocab = json.load(f)["vocabulary_map"]
        letters = {chr(ord("A") + i): str(i) for i in range(10)}
        img2bpe = {int("".join(letters.get(c, c) for c in name[len("IMGIMG"):-1])): vid
                   for name, vid in vocab.items() if name.startswith("IMGIMG")}
        print(",".join(str(img2bpe[int(c)]) for c in sys.argv[3].split(",")))
    elif cmd == "pillow":
        with open(sys.argv[2]) as f:
            for c in json.load(f):
                img = Image.open(c["src"]).convert("RGB")
                # filter null: Pillow's default, as the official code's .resize((256, 256)) uses it
                (img.resize((c["width"], c["height"])) if c["filter"] is None else
                 img.resize((c["width"], c["height"]), resample=c["filter"])).save(c["dst"])
    elif cmd == "run":
        folder, size, cases = sys.argv[2], int(sys.argv[3]), sys.argv[4]
        vq, W = load(folder)
        e = W[P + "quantize.embedding.weight"]
        grid = size // 2 ** (len(vq["channel_multiplier"]) - 1)
        with open(cases) as f:
            cases = json.load(f)
        for c in cases:
            z = encode_latent(vq, W, preprocess(c["image"], size))
            flat = z[0].permute(1, 2, 0).reshape(-1, z.shape[1])
            dist = (flat ** 2).sum(1, keepdim=True) + (e ** 2).sum(1) - 2 * flat @ e.T
            best = dist.topk(2, dim=1, largest=False)
            with open(c["encoded"], "w") as f:
                json.dump({"indices": best.indices[:, 0].tolist(),
                           "gaps": (best.values[:, 1] - best.values[:, 0]).tolist()}, f)
            y = decode_pixels(vq, W, c["codes"], grid)[0].permute(1, 2, 0).to(torch.float32)
            y.numpy().tofile(c["pixels"])
            img = ((y * 1.0 + 1.0) / 0.0078).clamp(0, 255).to(torch.uint8).numpy()
            Image.fromarray(img, "RGB").save(c["decoded"])
    else:
        sys.exit("unknown command " + cmd)


if __name__ == "__main__":
    main()
