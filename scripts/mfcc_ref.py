#!/usr/bin/python3
"""Independent reference of sail's MFCC convention (docs/audio.md), numpy only.

Usage: mfcc_ref.py INPUT [--raw] > frames.csv
  INPUT  a mono 16-bit PCM WAV at 11025 Hz (read with the standard `wave`
         module), or with --raw a file of float32 little-endian samples at
         11025 Hz (what `sailctl features --dump-samples` writes).
Prints one CSV row of 13 coefficients per complete frame, like
`sailctl features --csv`.

Written from the convention's text, not from the C++ code: numpy's FFT, the
filter bank as a dense matrix evaluated in one expression, the DCT as a matrix.
Run it with Debian's /usr/bin/python3 (python3-numpy).
"""
import sys
import wave

import numpy as np

RATE = 11025
FRAME = 256
HOP = 200
NFILT = 26
NCEP = 13


def mel(f):
    return 2595.0 * np.log10(1.0 + np.asarray(f, dtype=np.float64) / 700.0)


def filterbank():
    b = np.arange(NFILT + 2) * mel(RATE / 2.0) / (NFILT + 1)      # b_0..b_27
    u = mel(np.arange(FRAME // 2 + 1) * RATE / FRAME)              # mel of bin k
    lo, pk, hi = b[:-2, None], b[1:-1, None], b[2:, None]         # filters m = 1..26
    rise = (u[None, :] - lo) / (pk - lo)
    fall = (hi - u[None, :]) / (hi - pk)
    return np.maximum(0.0, np.minimum(rise, fall))               # 26 x 129


def mfcc(x):
    x = np.asarray(x, dtype=np.float64)
    y = x - 0.97 * np.concatenate(([0.0], x[:-1]))
    n = np.arange(FRAME)
    w = 0.54 - 0.46 * np.cos(2.0 * np.pi * n / (FRAME - 1))
    fb = filterbank()
    i = np.arange(NCEP)[:, None]
    m = np.arange(1, NFILT + 1)[None, :]
    dct = np.sqrt(2.0 / NFILT) * np.cos(np.pi * i * (m - 0.5) / NFILT)   # 13 x 26
    count = 0 if len(y) < FRAME else (len(y) - FRAME) // HOP + 1
    rows = []
    for t in range(count):
        seg = y[t * HOP: t * HOP + FRAME] * w
        p = np.abs(np.fft.rfft(seg, FRAME)) ** 2                  # k = 0..128
        l = np.log(np.maximum(fb @ p, 1e-10))
        rows.append(dct @ l)
    return np.array(rows).reshape(count, NCEP)


def read_input(path, raw):
    if raw:
        return np.fromfile(path, dtype="<f4").astype(np.float64)
    with wave.open(path, "rb") as f:
        if f.getnchannels() != 1 or f.getsampwidth() != 2 or f.getframerate() != RATE:
            sys.exit("mfcc_ref.py: %s: need mono 16-bit PCM at %d Hz (or use --raw)" % (path, RATE))
        data = f.readframes(f.getnframes())
    return np.frombuffer(data, dtype="<i2").astype(np.float64) / 32768.0


def main(argv):
    args = [a for a in argv[1:] if not a.startswith("--")]
    if len(args) != 1:
        sys.exit(__doc__)
    for row in mfcc(read_input(args[0], "--raw" in argv)):
        print(",".join("%.9g" % v for v in row))


if __name__ == "__main__":
    main(sys.argv)
