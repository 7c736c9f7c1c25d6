"""Rerun's side of the recording tests, with the Python rerun-sdk (the venv's, the same release as
the Rust crate that wrote the file):

  summary FILE            every entity path with the rows logged there, its archetypes and, on
                          the `sim` timeline, the first and last time
  frames FILE OUT.png     the recording's camera frames as a contact sheet: for each camera
                          entity, six frames spread over the episode (raw RGB or encoded)

Prints one JSON object; exits non-zero on any failure."""
import io
import json
import sys

import numpy as np
import pyarrow as pa
import rerun as rr
from PIL import Image


def chunks(path):
    return list(rr.experimental.RrdReader(path).store().stream())


def sim_times(batch):
    if "sim" not in batch.schema.names:
        return []
    return [t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9 for t in batch.column("sim").to_pylist() if t is not None]


cmd, path = sys.argv[1], sys.argv[2]
if cmd == "summary":
    out = {}
    for ch in chunks(path):
        e = out.setdefault(ch.entity_path, {"rows": 0, "columns": set(), "sim": []})
        e["rows"] += ch.num_rows
        batch = ch.to_record_batch()
        e["columns"].update(n for n in batch.schema.names if ":" in n)
        e["sim"].extend(sim_times(batch))
    for e in out.values():
        e["columns"] = sorted(e["columns"])
        e["sim"] = [min(e["sim"]), max(e["sim"])] if e["sim"] else None
    print(json.dumps({"entities": out}))
elif cmd == "frames":
    cams = {}
    for ch in chunks(path):
        if "/camera/" not in ch.entity_path:
            continue
        batch = ch.to_record_batch()
        names = batch.schema.names
        times = sim_times(batch)
        for i in range(batch.num_rows):
            if "Image:buffer" in names:
                buf = batch.column("Image:buffer")[i].as_py()
                fmt = batch.column("Image:format")[i].as_py()
                fmt = fmt[0] if isinstance(fmt, list) else fmt
                w, h = fmt["width"], fmt["height"]
                img = Image.fromarray(np.frombuffer(bytes(buf[0] if isinstance(buf[0], (bytes, list)) else buf), np.uint8).reshape(h, w, 3))
            else:
                blob = batch.column("EncodedImage:blob")[i].as_py()
                img = Image.open(io.BytesIO(bytes(blob[0] if isinstance(blob[0], (bytes, list)) else blob))).convert("RGB")
            cams.setdefault(ch.entity_path, []).append((times[i] if i < len(times) else 0.0, img))
    rows = []
    for entity in sorted(cams):
        frames = sorted(cams[entity], key=lambda f: f[0])
        pick = [frames[round(k * (len(frames) - 1) / 5)] for k in range(6)]
        rows.append((entity, pick))
    size = 192
    sheet = Image.new("RGB", (6 * size, len(rows) * size), "white")
    for r, (_, pick) in enumerate(rows):
        for c, (_, img) in enumerate(pick):
            sheet.paste(img.resize((size, size), Image.NEAREST), (c * size, r * size))
    sheet.save(sys.argv[3])
    print(json.dumps({e: {"frames": len(cams[e]), "times": [round(t, 2) for t, _ in p]} for e, p in rows}))
else:
    sys.exit(f"unknown command {cmd}")
