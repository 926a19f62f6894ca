#!/usr/bin/env python3
"""A straightforward numpy implementation of `llmaterial analyze` end to end, for bench/analyze_e2e.sh.

Reads the capture file (and the background) whole with np.fromfile, as a numpy user would, decodes
int16 raw 2-lane DCA1000 bytes (formats.md §2; I/Q order from adcbufCfg SampleSwap), builds the
complex background model (mean windowed chirp of the empty scene), and runs numpy_chain.py's
per-frame chain on every frame: Hann range FFT, background subtraction, Hann Doppler FFT, RD map,
2-D CA-CFAR with peak grouping and detection angles, target selection, sub-bin range by golden
section on the exact DTFT, noise from target-free cells, Capon and Bartlett angles. Then the vote
across frames (the cell most frames agree on, ±1 bin) and means/stds over the frames that picked
it. No RA map per frame (analyze makes none unless --maps, and then for one frame), no EM step
(microseconds in C++). Paper profile only (numpy_chain.paper_config); other configs are refused.

Usage: /usr/bin/python3 bench/numpy_analyze.py --cfg radar.cfg [--background bg.bin] capture.bin
"""
import argparse
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy_chain as nc  # noqa: E402


def cfg_fields(path):
    fields = {}
    for line in open(path):
        parts = line.split()
        if parts and not parts[0].startswith("%"):
            fields[parts[0]] = parts[1:]
    return fields


def decode_q_first(buf, cfg):
    """numpy_chain.decode with the two components of each group swapped (SampleSwap 1: Q first)."""
    a = np.frombuffer(buf, dtype="<i2").reshape(cfg["l"], cfg["v"], cfg["n"] // 2, 4)
    q = a[..., 0:2].reshape(cfg["l"], cfg["v"], cfg["n"])
    i = a[..., 2:4].reshape(cfg["l"], cfg["v"], cfg["n"])
    return (i + 1j * q).astype(np.complex64)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("capture")
    ap.add_argument("--cfg", required=True)
    ap.add_argument("--background")
    args = ap.parse_args()
    fields = cfg_fields(args.cfg)
    if fields.get("profileCfg", [None] * 10)[9] != "256" or fields.get("frameCfg", [None] * 3)[:3] != ["0", "2", "32"]:
        sys.exit("numpy_analyze.py: only the paper profile (256 samples, 3 TX slots, 32 loops) is implemented")
    if fields["adcbufCfg"][2] == "1":
        nc.decode = decode_q_first
    cfg = nc.paper_config()
    frame_bytes = cfg["l"] * cfg["v"] * cfg["n"] * 4

    raw = np.fromfile(args.capture, dtype=np.uint8)
    frames = len(raw) // frame_bytes
    if args.background:
        bg = np.fromfile(args.background, dtype=np.uint8)
        bg_cube = np.stack([nc.decode(bg[f * frame_bytes:(f + 1) * frame_bytes], cfg)
                            for f in range(len(bg) // frame_bytes)])
    else:
        bg_cube = np.zeros((1, cfg["l"], cfg["v"], cfg["n"]), np.complex64)
    chain = nc.Chain(cfg, bg_cube)

    picks = []
    for f in range(frames):
        try:
            picks.append(chain.frame(raw[f * frame_bytes:(f + 1) * frame_bytes], ra_map=False))
        except RuntimeError:
            pass  # no target in this frame
    if not picks:
        sys.exit("no target")
    l = cfg["l"]

    def near(a, b):
        dd = abs(a[1] - b[1])
        return abs(a[0] - b[0]) <= 1 and min(dd, l - dd) <= 1

    votes = [(sum(near(p["cell"], q["cell"]) for q in picks), p["peak_power"], i) for i, p in enumerate(picks)]
    best = picks[max(votes)[2]]["cell"]
    agree = [p for p in picks if p["cell"] == best]

    def stat(key):
        v = np.array([p[key] for p in agree])
        return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0

    out = dict(frames=frames, cell=list(best), frames_at_cell=len(agree))
    for key in ("range_m", "velocity_mps", "angle_capon_deg", "angle_bartlett_deg", "snr_db"):
        out[key], out[key + "_std"] = stat(key)
    snr_lin = np.mean([p["peak_power"] / p["noise"] for p in agree])
    out["snr_db_of_mean"] = 10 * math.log10(snr_lin)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
