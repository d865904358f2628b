"""A BERT forward pass in numpy, written from the BERT paper and Hugging Face's modeling_bert,
as the reference for sous's all-MiniLM-L6-v2 through candle. The safetensors file is read
directly (8-byte header length, JSON header, raw little-endian tensors).

stdin: {"dir": MODEL_DIR, "inputs": [[token ids], ...]}
stdout: [{"states": [[...] per piece], "sentence": [...]} per input]; sentence is the mean of
the pieces' last-layer states, L2-normalised (sentence-transformers' mean pooling and
Normalize for one unpadded sentence).
"""
import json
import math
import os
import struct
import sys

import numpy as np


def load_safetensors(path):
    with open(path, "rb") as f:
        (n,) = struct.unpack("<Q", f.read(8))
        header = json.loads(f.read(n))
        body = f.read()
    dtypes = {"F32": np.float32, "F16": np.float16, "I64": np.int64}
    out = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        start, end = meta["data_offsets"]
        dt = dtypes.get(meta["dtype"])
        if dt is None:
            sys.exit(f"minilm.py: tensor {name}: dtype {meta['dtype']} not read here")
        out[name] = np.frombuffer(body[start:end], dtype=dt).reshape(meta["shape"]).astype(np.float64)
    return out


def layer_norm(x, g, b, eps):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + eps) * g + b


def gelu(x):
    erf = np.vectorize(math.erf)
    return 0.5 * x * (1.0 + erf(x / math.sqrt(2.0)))


def main():
    request = json.load(sys.stdin)
    d = request["dir"]
    cfg = json.load(open(os.path.join(d, "config.json")))
    w = load_safetensors(os.path.join(d, "model.safetensors"))
    p = "bert." if "bert.embeddings.word_embeddings.weight" in w else ""
    eps = cfg["layer_norm_eps"]
    heads = cfg["num_attention_heads"]
    out = []
    for ids in request["inputs"]:
        ids = np.asarray(ids)
        n = len(ids)
        x = (
            w[p + "embeddings.word_embeddings.weight"][ids]
            + w[p + "embeddings.position_embeddings.weight"][:n]
            + w[p + "embeddings.token_type_embeddings.weight"][0]
        )
        x = layer_norm(x, w[p + "embeddings.LayerNorm.weight"], w[p + "embeddings.LayerNorm.bias"], eps)
        for i in range(cfg["num_hidden_layers"]):
            q = f"{p}encoder.layer.{i}."
            lin = lambda name, v: v @ w[q + name + ".weight"].T + w[q + name + ".bias"]
            dh = x.shape[1] // heads
            split = lambda t: t.reshape(n, heads, dh).transpose(1, 0, 2)
            qs, ks, vs = (split(lin(f"attention.self.{k}", x)) for k in ("query", "key", "value"))
            scores = qs @ ks.transpose(0, 2, 1) / math.sqrt(dh)
            scores = np.exp(scores - scores.max(-1, keepdims=True))
            att = (scores / scores.sum(-1, keepdims=True)) @ vs
            att = att.transpose(1, 0, 2).reshape(n, -1)
            x = layer_norm(
                lin("attention.output.dense", att) + x,
                w[q + "attention.output.LayerNorm.weight"],
                w[q + "attention.output.LayerNorm.bias"],
                eps,
            )
            h = gelu(lin("intermediate.dense", x))
            x = layer_norm(
                lin("output.dense", h) + x,
                w[q + "output.LayerNorm.weight"],
                w[q + "output.LayerNorm.bias"],
                eps,
            )
        mean = x.mean(0)
        out.append({"states": x.tolist(), "sentence": (mean / max(np.linalg.norm(mean), 1e-12)).tolist()})
    json.dump(out, sys.stdout)


main()
