#!/usr/bin/env python3
"""numpy implementation of the per-frame chain that bench/bench_frame.cpp times.

Same synthetic scene (paper profile, formats.md §3.5: 256 samples x 3 TX slots x 32 loops x 4 RX),
same steps, vectorised where numpy naturally is: decode int16 bytes -> Hann range FFT ->
complex background subtraction -> Hann Doppler FFT + fftshift -> RD map (sum over 12 virtual
channels) -> 2-D CA-CFAR (summed-area table, Gamma(12) threshold factor, cyclic Doppler) with
3x3 peak grouping and FFT angles of the detections -> target selection (0.2-5 m, +-60 deg,
zero Doppler preferred) -> sub-bin range by golden section on the exact DTFT -> noise from
target-free cells -> Capon and Bartlett DoA on per-loop snapshots (forward-backward, loading
0.01, 0.5 deg grid + golden section) -> zero-padded 64-point FFT RA map at zero Doppler.
Everything that depends only on the config (windows, CFAR factors, steering grid) is set up
once, as the C++ frame_processor does in create().

Usage: /usr/bin/python3 bench/numpy_chain.py [--frames 200] [--json]
"""
import argparse
import json
import math
import time

import numpy as np

C = 299_792_458.0


def paper_config():
    """Derived quantities of the paper profile with the device quantisation of radar_config.cpp."""
    two26 = 2.0 ** 26
    scale = 2.7  # 60 GHz parts
    start_hz = math.trunc(60.0 * two26 / scale) * scale / two26 * 1e9
    slope_den = scale * 1e3 * 900.0
    slope = math.trunc(66.0 * two26 / slope_den) * slope_den / two26 * 1e12
    idle_s, adc_start_s, ramp_end_s = 7e-6, 6e-6, 60e-6
    fs, n, loops, slots, rx = 10e6, 256, 32, 3, 4
    window_s = n / fs
    centre = start_hz + slope * adc_start_s + slope * window_s / 2
    tc = idle_s + ramp_end_s
    d = 2.418e-3
    tx_x = [0, 4, 2]  # slot order TX0, TX2, TX1 (chirpCfg masks 1, 4, 2)
    x_m = np.array([(tx_x[k] + r) * d for k in range(slots) for r in range(rx)])
    return dict(
        n=n, l=loops, slots=slots, rx=rx, v=slots * rx, fs=fs, slope=slope,
        chirp_period=tc, loop_period=slots * tc, wavelength=C / centre,
        range_bin=C / (2 * slope * window_s), max_range_usable=0.8 * C * fs / (2 * slope),
        x_m=x_m, slot=np.repeat(np.arange(slots), rx), az=np.arange(8),
    )


# Scene, mirrored from bench_frame.cpp: (range_m, velocity_mps, angle_deg, amplitude ADC counts).
CLUTTER = [(0.62, 0.0, 0.0, 200.0), (4.40, 0.0, 35.0, 60.0)]
OBJECTS = [(1.2345, 0.0, 8.0, 40.0), (2.71, 0.0, -25.0, 25.0), (3.55, 1.52, 15.0, 20.0)]
NOISE_VAR = 100.0
BACKGROUND_FRAMES = 4


def synthesize(cfg, frames, points, seed):
    n, l, v = cfg["n"], cfg["l"], cfg["v"]
    rng = np.random.default_rng(seed)
    s = math.sqrt(NOISE_VAR / 2)
    cube = rng.normal(0, s, (frames, l, v, n)) + 1j * rng.normal(0, s, (frames, l, v, n))
    nn = np.arange(n)
    t = np.arange(l)[:, None] * cfg["loop_period"] + cfg["slot"][None, :] * cfg["chirp_period"]  # (l, v)
    for rng_m, vel, ang, amp in points:
        b = rng_m / cfg["range_bin"]
        ph = (2 * np.pi * b * nn[None, None, :] / n + (4 * np.pi * vel * t / cfg["wavelength"])[:, :, None]
              - (2 * np.pi * cfg["x_m"] * math.sin(math.radians(ang)) / cfg["wavelength"])[None, :, None])
        cube += amp * np.exp(1j * ph)[None]
    return cube


def encode(cube, cfg):
    """Raw 2-lane DCA1000 layout, I first: per RX block, groups I(n) I(n+1) Q(n) Q(n+1) (formats.md §2)."""
    f, l, v, n = cube.shape
    i = np.clip(np.rint(cube.real), -32768, 32767).astype("<i2").reshape(f, l, v, n // 2, 2)
    q = np.clip(np.rint(cube.imag), -32768, 32767).astype("<i2").reshape(f, l, v, n // 2, 2)
    return np.concatenate([i, q], axis=-1).tobytes()


def decode(buf, cfg):
    a = np.frombuffer(buf, dtype="<i2").reshape(cfg["l"], cfg["v"], cfg["n"] // 2, 4)
    i = a[..., 0:2].reshape(cfg["l"], cfg["v"], cfg["n"])
    q = a[..., 2:4].reshape(cfg["l"], cfg["v"], cfg["n"])
    return (i + 1j * q).astype(np.complex64)


def ca_pfa(alpha, m, k):
    t = alpha / m
    mk = m * k
    return sum(math.exp(math.lgamma(mk + i) - math.lgamma(mk) - math.lgamma(i + 1) + i * math.log(t)
                        - (mk + i) * math.log1p(t)) for i in range(k))


def ca_factor(pfa, m, k):
    lo, hi = math.log(1e-8), math.log(1e9)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if ca_pfa(math.exp(mid), m, k) > pfa:
            lo = mid
        else:
            hi = mid
    return math.exp(0.5 * (lo + hi))


def golden_max(f, a, b, tol):
    g = 0.6180339887498949
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    while b - a > tol:
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return (c, fc) if fc >= fd else (d, fd)


def gamma_median(k):
    """Median of Gamma(k, 1) for integer k, by bisection on its CDF (no scipy)."""
    lo, hi = 0.0, k + 10.0 * math.sqrt(k) + 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        term, acc = 1.0, 1.0
        for i in range(1, k):
            term *= mid / i
            acc += term
        if 1.0 - math.exp(-mid) * acc < 0.5:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class Chain:
    GR, GC, TR, TC = 2, 1, 4, 3  # CFAR guard/training (range, Doppler)
    PFA = 1e-5
    M_FFT = 64
    LOADING = 0.01

    def __init__(self, cfg, background_cube):
        self.cfg = c = cfg
        n, l, v = c["n"], c["l"], c["v"]
        self.zd = l // 2
        self.wr = np.hanning(n + 1)[:-1].astype(np.float32)  # periodic Hann, as window.hpp
        self.wd = np.hanning(l + 1)[:-1].astype(np.float32)
        # Doppler window with the fftshift folded in, for the DTFT refinement (what fftshift does).
        self.dmod = (self.wd * np.exp(2j * np.pi * self.zd * np.arange(l) / l)).astype(np.complex64)
        self.bg_time = (background_cube * self.wr).mean(axis=(0, 1)).astype(np.complex64)  # (v, n)
        self.bg_spec = np.fft.fft(self.bg_time, axis=-1).astype(np.complex64)
        # CFAR geometry: rows truncated, Doppler cyclic.
        r = np.arange(n)
        self.r0 = np.maximum(0, r - self.GR - self.TR)
        self.r1 = np.minimum(n - 1, r + self.GR + self.TR)
        self.g0 = np.maximum(0, r - self.GR)
        self.g1 = np.minimum(n - 1, r + self.GR)
        hw = self.GC + self.TC
        self.hw = hw
        m_row = (self.r1 - self.r0 + 1) * (2 * hw + 1) - (self.g1 - self.g0 + 1) * (2 * self.GC + 1)
        table = {m: ca_factor(self.PFA, int(m), v) for m in np.unique(m_row)}
        self.alpha_over_m = np.array([table[m] / m for m in m_row])[:, None]
        self.pc = np.arange(l) + hw
        # Noise cells: bins 2 .. 80 % IF, away from zero Doppler +-1.
        k_hi = min(n - 1, int(math.floor(c["max_range_usable"] / c["range_bin"] + 1e-9)))
        dz = np.abs(np.arange(l) - self.zd)
        dz = np.minimum(dz, l - dz)
        self.base_mask = np.zeros((n, l), bool)
        self.base_mask[:2, :] = True
        self.base_mask[k_hi + 1:, :] = True
        self.base_mask[:, dz <= 1] = True
        self.median_to_mean = v / gamma_median(v)
        # Azimuth array and FFT angle grid.
        self.x = c["x_m"][c["az"]]
        dx = self.x[1] - self.x[0]
        self.az_index = np.rint((self.x - self.x[0]) / dx).astype(int)
        mm = np.arange(self.M_FFT) - self.M_FFT // 2
        u = mm * c["wavelength"] / (self.M_FFT * dx)
        keep = np.abs(u) <= 1
        self.ra_bins = np.mod(mm[keep], self.M_FFT)
        self.ra_u = u[keep]
        self.angles = np.degrees(np.arcsin(self.ra_u))
        self.grid = np.arange(-90.0, 90.0 + 1e-9, 0.5)
        self.a_grid = self.steer(self.grid)  # (grid, 8)
        self.nn = np.arange(n)

    def steer(self, angles_deg):
        return np.exp(-2j * np.pi * np.outer(np.sin(np.radians(np.atleast_1d(angles_deg))), self.x) / self.cfg["wavelength"])

    def slot_comp(self, m_bins):
        c = self.cfg
        fd = m_bins / (c["l"] * c["loop_period"])
        return np.exp(-2j * np.pi * fd * c["slot"] * c["chirp_period"])

    def frame(self, buf, ra_map=True):
        c = self.cfg
        n, l, v, zd = c["n"], c["l"], c["v"], self.zd
        x = decode(buf, c)
        peak_adc = max(np.abs(x.real).max(), np.abs(x.imag).max())
        windowed = x * self.wr
        rng_spec = np.fft.fft(windowed, axis=-1) - self.bg_spec               # (l, v, n)
        dop = np.fft.fftshift(np.fft.fft(rng_spec * self.wd[:, None, None], axis=0), axes=0)  # (l, v, n)
        rd = (np.abs(dop) ** 2).sum(axis=1).T.astype(np.float32)             # (n, l)

        # CA-CFAR on a summed-area table of the cyclically padded map.
        p = np.pad(rd.astype(np.float64), ((0, 0), (self.hw, self.hw)), mode="wrap")
        s = np.zeros((n + 1, p.shape[1] + 1))
        s[1:, 1:] = p.cumsum(0).cumsum(1)

        def box(ra, rb, ca, cb):
            return s[rb[:, None] + 1, cb[None, :] + 1] - s[ra[:, None], cb[None, :] + 1] - s[rb[:, None] + 1, ca[None, :]] + s[ra[:, None], ca[None, :]]

        pc = self.pc
        train = box(self.r0, self.r1, pc - self.hw, pc + self.hw) - box(self.g0, self.g1, pc - self.GC, pc + self.GC)
        hit = rd > self.alpha_over_m * np.maximum(train, 0)
        raw_r, raw_c = np.nonzero(hit)
        # 3x3 peak grouping (cyclic Doppler; on ties the first cell in raster order wins).
        padded = np.pad(rd, ((1, 1), (0, 0)), constant_values=-np.inf)
        peak = hit.copy()
        cols = np.arange(l)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                nb = np.roll(padded[1 + dr:n + 1 + dr], -dc, axis=1)
                if dr == 0:  # same row: "earlier" depends on where the cyclic neighbour lands
                    earlier_cols = np.mod(cols + dc, l) < cols
                    peak &= (nb < rd) | ((nb == rd) & ~earlier_cols[None, :])
                else:
                    peak &= (nb < rd) if dr < 0 else (nb <= rd)
        det_r, det_c = np.nonzero(peak)

        # FFT angle of every detection (TDM-compensated at its Doppler).
        az = c["az"]
        xs = dop[det_c[:, None], az[None, :], det_r[:, None]]                  # (ndet, 8)
        fd_bins = det_c - zd
        comp = np.exp(-2j * np.pi * (fd_bins[:, None] / (l * c["loop_period"])) * c["slot"][az][None, :] * c["chirp_period"])
        pad = np.zeros((len(det_r), self.M_FFT), np.complex64)
        pad[:, self.az_index] = xs * comp
        spec = np.abs(np.fft.ifft(pad, axis=1)[:, self.ra_bins]) ** 2
        best = spec.argmax(axis=1)
        u = self.ra_u[best].copy()
        for i, b in enumerate(best):  # parabolic interpolation in dB
            if 0 < b < len(self.ra_u) - 1:
                a0, b0, c0 = 10 * np.log10(spec[i, b - 1:b + 2] + 1e-30)
                den = a0 - 2 * b0 + c0
                if den < 0:
                    u[i] += np.clip(0.5 * (a0 - c0) / den, -0.5, 0.5) * (self.ra_u[1] - self.ra_u[0])
        det_angle = np.degrees(np.arcsin(np.clip(u, -1, 1)))
        det_range = det_r * c["range_bin"]
        det_power = rd[det_r, det_c]

        # Selection: strongest in 0.2-5 m and +-60 deg, zero Doppler preferred.
        ok = (det_range >= 0.2) & (det_range <= 5.0) & (det_angle >= -60) & (det_angle <= 60)
        static = ok & (det_c == zd)
        cand = static if static.any() else ok
        if not cand.any():
            raise RuntimeError("no target")
        i = np.flatnonzero(cand)[det_power[cand].argmax()]
        k, d = int(det_r[i]), int(det_c[i])

        # Re-peak within +-1 range bin (a static target stays at zero Doppler).
        k0 = k
        for kk in range(max(0, k0 - 1), min(n, k0 + 2)):
            if rd[kk, d] > rd[k, d]:
                k = kk
        m_bins = 0.0
        if d != zd:
            a0, b0, c0 = 10 * np.log10(rd[k, [(d - 1) % l, d, (d + 1) % l]] + 1e-30)
            den = a0 - 2 * b0 + c0
            m_bins = (d - zd) + (float(np.clip(0.5 * (a0 - c0) / den, -0.5, 0.5)) if den < 0 else 0.0)
        velocity = m_bins * c["wavelength"] / (2 * l * c["loop_period"])

        # Sub-bin range: golden section on the exact DTFT power of the Doppler-filtered chirps.
        cl = self.dmod * np.exp(-2j * np.pi * d * np.arange(l) / l)
        z = np.tensordot(cl, windowed, axes=(0, 0)) - cl.sum() * self.bg_time   # (v, n)

        def power(kf):
            return float((np.abs(z @ np.exp(-2j * np.pi * kf * self.nn / n)) ** 2).sum())

        kf, peak_power = golden_max(power, k - 1.0, k + 1.0, 1e-4)
        range_m = kf * c["range_bin"]

        # Noise: median (scaled to the Gamma(V) mean) of cells away from zero Doppler, every
        # above-threshold cell and the target, as frame_processor.cpp.
        mask = self.base_mask.copy()
        for rr, cc in list(zip(raw_r, raw_c)) + [(k, d)]:
            mask[max(0, rr - self.GR):rr + self.GR + 1, np.arange(cc - self.GC, cc + self.GC + 1) % l] = True
        noise = float(np.median(rd[~mask])) * self.median_to_mean
        snr_db = 10 * math.log10(peak_power / noise)

        # DoA: per-loop snapshots at the fractional range bin, TDM-compensated, FB covariance.
        kern = np.exp(-2j * np.pi * kf * self.nn / n).astype(np.complex64)
        y = windowed[:, az, :] @ kern - self.bg_time[az] @ kern                  # (l, 8)
        y = y * self.slot_comp(m_bins)[az]
        r = y.T @ y.conj() / l
        r = 0.5 * (r + r[::-1, ::-1].conj())
        ne = len(az)
        rinv = np.linalg.inv(r + self.LOADING * np.trace(r).real / ne * np.eye(ne))

        def capon(a):
            return 1.0 / np.einsum("ai,ij,aj->a", a.conj(), rinv, a).real

        def bartlett(a):
            return np.einsum("ai,ij,aj->a", a.conj(), r, a).real / ne ** 2

        out = {}
        for name, f in (("capon", capon), ("bartlett", bartlett)):
            g = self.grid[int(np.argmax(f(self.a_grid)))]
            lo, hi = max(-90.0, g - 0.5), min(90.0, g + 0.5)
            out[name], _ = golden_max(lambda t: float(f(self.steer(t))[0]), lo, hi, 1e-4)

        # RA map at zero Doppler: zero-padded azimuth FFT per range bin (analyze makes it once per
        # capture, not per frame: numpy_analyze.py passes ra_map=False).
        ra = None
        if ra_map:
            ra_in = np.zeros((n, self.M_FFT), np.complex64)
            ra_in[:, self.az_index] = dop[zd][az, :].T
            ra = np.abs(np.fft.ifft(ra_in, axis=1)[:, self.ra_bins] * self.M_FFT) ** 2 / ne ** 2

        return dict(range_m=range_m, velocity_mps=velocity, angle_capon_deg=out["capon"],
                    angle_bartlett_deg=out["bartlett"], snr_db=snr_db, noise_cells=int((~mask).sum()),
                    detections=int(len(det_r)), peak_adc=float(peak_adc), ra_shape=None if ra is None else ra.shape,
                    cell=(k, d), peak_power=peak_power, noise=noise)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="timed iterations")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    args = ap.parse_args()
    cfg = paper_config()
    scene = synthesize(cfg, 1, OBJECTS + CLUTTER, 1)
    empty = synthesize(cfg, BACKGROUND_FRAMES, CLUTTER, 2)
    buf = encode(scene, cfg)
    bg = np.frombuffer(encode(empty, cfg), dtype="<i2")  # the background also goes through int16
    bg_cube = np.stack([decode(bg[f * len(buf) // 2:(f + 1) * len(buf) // 2].tobytes(), cfg)
                        for f in range(BACKGROUND_FRAMES)])
    chain = Chain(cfg, bg_cube)
    for _ in range(5):
        res = chain.frame(buf)
    times, cpu = [], []
    for _ in range(args.frames):
        t0, c0 = time.perf_counter(), time.thread_time()
        res = chain.frame(buf)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)  # this thread's CPU time: robust to time-slicing
    ms = np.array(times) * 1e3
    cpu_ms = np.array(cpu) * 1e3
    if args.json:
        print(json.dumps(dict(mean_ms=float(ms.mean()), median_ms=float(np.median(ms)), cpu_median_ms=float(np.median(cpu_ms)),
                              frames=args.frames, numpy=np.__version__, **{k: v for k, v in res.items() if k != "ra_shape"})))
    else:
        print(f"numpy target: range {res['range_m']:.4f} m, velocity {res['velocity_mps']:.3f} m/s, angle capon "
              f"{res['angle_capon_deg']:.3f} deg bartlett {res['angle_bartlett_deg']:.3f} deg, snr {res['snr_db']:.2f} dB, "
              f"noise cells {res['noise_cells']}, detections {res['detections']}")
        print(f"numpy chain: mean {ms.mean():.3f} ms/frame, median {np.median(ms):.3f} ms/frame (CPU time median "
              f"{np.median(cpu_ms):.3f}) over {args.frames} frames (numpy {np.__version__})")


if __name__ == "__main__":
    main()
