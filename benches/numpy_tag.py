#!/usr/bin/env python3
"""The CalTag tag pipeline in straightforward numpy, timed side by side with `caltag bench radar`
on the same simulated frames.

What a competent researcher would write from the paper, vectorised, not deliberately slow:
range FFT (np.fft.rfft) of every chirp, Doppler FFT (np.fft.fft, zero-padded to the config's
size) over the tag's range bins only, peak search in the tag region with the lower harmonic
beside it, the slow-time DFT at the tag's Doppler, range MUSIC on the full-rate fast-time
sequence (spatially smoothed, forward-backward averaged, subarray of 128, np.linalg.eigh, model
order from the eigenvalues, pseudo-spectrum on a grid then a finer grid), least-squares amplitudes per chirp group and
antenna, and angle MUSIC across the 8 antennas (eigh, grid, finer grid).

Usage:
    python3 benches/numpy_tag.py --caltag target/release/caltag [--frames 5] [--runs 5]

Needs numpy. Prints one line per frame and a JSON summary: the median numpy time, the median
`caltag bench radar` whole time on the same frame, their ratio, and both detections against
the simulator's ground truth (the two must agree, or the comparison would be meaningless).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

C = 299_792_458.0


def window(kind, n):
    x = 2.0 * np.pi * (np.arange(n) + 0.5) / max(n, 2)
    if kind == "rectangular":
        return np.ones(n)
    if kind == "hann":
        return 0.5 - 0.5 * np.cos(x)
    if kind == "blackman":
        return 0.42 - 0.5 * np.cos(x) + 0.08 * np.cos(2 * x)
    raise ValueError(kind)


def music_noise(R, dim):
    w, v = np.linalg.eigh(R)
    return v[:, : R.shape[0] - dim]  # eigh sorts ascending


def music_noise_auto(R, min_dim):
    """Noise subspace with the order counted from the eigenvalues: the full-rate sequence
    holds the residual of every static scatterer besides the tag's tones."""
    w, v = np.linalg.eigh(R)
    dim = max(min_dim, int(np.sum(w > 10.0 * np.median(w))))
    return v[:, : R.shape[0] - min(dim, R.shape[0] // 2)]


def pseudo(En, omegas):
    n = np.arange(En.shape[0])
    A = np.exp(1j * np.outer(n, omegas))
    return 1.0 / np.sum(np.abs(En.conj().T @ A) ** 2, axis=0)


def peak_on_grid(En, lo, hi, step):
    grid = np.arange(lo, hi + step / 2, step)
    p = pseudo(En, grid)
    i = int(np.argmax(p))
    fine = np.linspace(grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)], 201)
    return fine[int(np.argmax(pseudo(En, fine)))]


def detect(cube, cfg):
    p = cfg.get("processing", {})
    M, L, N = cube.shape
    fs = cfg["sample_rate_hz"]
    tr = cfg["chirp_interval_s"]
    nfft = p.get("range_fft_size", 1024)
    nd = p.get("doppler_fft_size", 1024)
    fm = cfg["tag"]["modulation_hz"]
    slope = cfg["bandwidth_hz"] / (N / fs)
    m_per_hz = C / (2 * slope)
    band = (cfg["tag"]["max_range_m"] + cfg["tag"]["range_margin_m"]) / m_per_hz
    drift = fm * p.get("max_oscillator_offset_ppm", 2000.0) * 1e-6
    df = fs / nfft
    t = {}

    t0 = time.perf_counter()
    x = cube.astype(np.float32)
    spec = np.fft.rfft(x * window("hann", N).astype(np.float32), n=nfft, axis=2)
    t["range_fft"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    k_lo = int(math.floor((fm - band - 2 * drift) / df)) - 2
    k_hi = int(math.ceil((fm + band) / df)) + 2
    region = spec[:, :, k_lo : k_hi + 1] * window("hann", L)[None, :, None]
    dop = np.fft.fft(region, n=nd, axis=1)
    power = np.sum(np.abs(dop) ** 2, axis=0)  # (nd, bins)
    zero = np.sum(np.abs(np.sum(spec * window("hann", L)[None, :, None], axis=1)) ** 2, axis=0)
    t["doppler_fft"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    fd = np.fft.fftfreq(nd, d=tr)
    expected = ((fm * tr + 0.5) % 1.0 - 0.5) / tr
    dmask = (fd * expected > 0) & (np.abs(fd) >= cfg["tag"]["min_doppler_hz"])
    u_lo = int(math.floor(fm / df)) - k_lo
    u_hi = int(math.ceil((fm + band) / df)) - k_lo
    sub = power[dmask][:, u_lo:u_hi]
    median = np.median(sub)
    jj, bb = np.unravel_index(np.argmax(sub), sub.shape)
    j = np.flatnonzero(dmask)[jj]
    b = u_lo + bb
    snr_db = 10 * np.log10(sub[jj, bb] / median)
    if snr_db < p.get("detection_threshold_db", 10.0):
        return None, t
    lp = np.log(power[[(j - 1) % nd, j, (j + 1) % nd], b])
    den = lp[0] - 2 * lp[1] + lp[2]
    delta = np.clip(0.5 * (lp[0] - lp[2]) / den, -0.5, 0.5) if den < 0 else 0.0
    doppler = fd[j] + delta / (nd * tr)
    upper_hz = (b + k_lo) * df
    centre = 2 * fm - upper_hz
    tol = 2 + int(math.ceil(2 * drift / df))
    cands = np.arange(round(centre / df) - tol, round(centre / df) + tol + 1) - k_lo
    cands = cands[(cands >= 0) & (cands < power.shape[1]) & (cands != b)]
    lower_col = cands[np.argmax(power[j, cands])]
    lower_ok = 10 * np.log10(power[j, b] / power[j, lower_col]) <= 12.0
    lower_hz = (lower_col + k_lo) * df if lower_ok else None
    t["search"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    groups = p.get("angle_snapshot_groups", 4)
    rot = np.exp(-2j * np.pi * doppler * np.arange(L) * tr)
    slow = np.einsum("mgln,gl->gmn", x.reshape(M, groups, L // groups, N).astype(np.float64),
                     rot.reshape(groups, L // groups))
    seq = slow.sum(axis=0)  # (M, N)
    sub_len = 128
    win = np.lib.stride_tricks.sliding_window_view(seq, sub_len, axis=1)  # (M, W, l)
    snaps = win.reshape(-1, sub_len)
    R = snaps.T @ snaps.conj() / snaps.shape[0]
    J = np.eye(sub_len)[::-1]
    R = 0.5 * (R + J @ R.conj() @ J)
    En = music_noise_auto(R, 2 if lower_hz is not None else 1)
    w_of = lambda f: 2 * np.pi * f / fs
    grid = w_of(p.get("music_range_grid_m", 0.02) / m_per_hz)
    wu = peak_on_grid(En, w_of(upper_hz - 1.5 * df), w_of(upper_hz + 1.5 * df), grid)
    up = wu * fs / (2 * np.pi)
    if lower_hz is not None:
        wl = peak_on_grid(En, w_of(lower_hz - 1.5 * df), w_of(lower_hz + 1.5 * df), grid)
        lo = wl * fs / (2 * np.pi)
        range_m = (up - lo) / 2 * m_per_hz
    else:
        range_m = (up - fm) * m_per_hz
    t["range_music"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    n = np.arange(N)
    omegas = [wu] + ([wl] if lower_hz is not None else [])
    V = np.exp(1j * np.outer(n, omegas))
    amps = np.linalg.lstsq(V, slow.reshape(-1, N).T, rcond=None)[0]  # (tones, G*M)
    snapshots = [amps[0].reshape(groups, M)]
    if lower_hz is not None:
        snapshots.append(amps[1].reshape(groups, M).conj())
    S = np.concatenate(snapshots, axis=0)
    Ra = S.T @ S.conj() / S.shape[0]
    Ja = np.eye(M)[::-1]
    Ra = 0.5 * (Ra + Ja @ Ra.conj() @ Ja)
    Ea = music_noise(Ra, 1)
    # The spacing in wavelengths of the sweep's centre frequency, where the chirp's mean phase is.
    d = cfg["antenna_spacing_wavelengths"] * (1 + cfg["bandwidth_hz"] / (2 * cfg["carrier_hz"]))
    thetas = np.arange(-np.pi / 2, np.pi / 2, p.get("music_angle_grid_rad", math.radians(0.25)))
    pa = pseudo(Ea, 2 * np.pi * d * np.sin(thetas))
    i = int(np.argmax(pa))
    fine = np.linspace(thetas[max(i - 1, 0)], thetas[min(i + 1, len(thetas) - 1)], 201)
    az = fine[int(np.argmax(pseudo(Ea, 2 * np.pi * d * np.sin(fine))))]
    t["angle_music"] = time.perf_counter() - t0
    return {"range_m": range_m, "azimuth_rad": az, "snr_db": snr_db, "clutter_max": zero.max()}, t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--caltag", required=True, help="path to the caltag binary (release build)")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--runs", type=int, default=5, help="numpy runs per frame (median)")
    ap.add_argument("--iterations", type=int, default=300, help="caltag runs per frame")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    rng = np.random.default_rng(6)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.frames):
            r = rng.uniform(2.0, 14.0)
            a = rng.uniform(-math.radians(50), math.radians(50))
            xy = f"{r * math.cos(a):.3f},{r * math.sin(a):.3f}"
            frame, cfgp, truthp = (os.path.join(tmp, f) for f in (f"f{i}.npy", "cfg.json", f"t{i}.json"))
            subprocess.run([args.caltag, "simulate", "radar", "--scene", "cluttered", "--at", xy,
                            "--seed", str(i), "-o", frame, "--config-out", cfgp,
                            "--truth-out", truthp], check=True, capture_output=True)
            cfg = json.load(open(cfgp))
            truth = json.load(open(truthp))
            cube = np.load(frame)
            times, det = [], None
            for _ in range(args.runs):
                t0 = time.perf_counter()
                det, stages = detect(cube, cfg)
                times.append(time.perf_counter() - t0)
            np_ms = float(np.median(times)) * 1e3
            out = subprocess.run([args.caltag, "bench", "radar", frame, "--config", cfgp,
                                  "--iterations", str(args.iterations)],
                                 check=True, capture_output=True, text=True).stdout
            ours = json.loads(out)["median_ms"]["whole"]
            found = subprocess.run([args.caltag, "detect", "radar", frame, "--config", cfgp],
                                   capture_output=True, text=True).stdout
            ours_det = json.loads(found) if found.strip() else {}
            rows.append({
                "truth_range_m": truth.get("range_m"),
                "truth_azimuth_deg": math.degrees(truth.get("azimuth_rad", float("nan"))),
                "numpy_range_m": det and det["range_m"],
                "numpy_azimuth_deg": det and math.degrees(det["azimuth_rad"]),
                "caltag_range_m": ours_det.get("range_m"),
                "caltag_azimuth_deg": ours_det.get("azimuth_rad") and math.degrees(ours_det["azimuth_rad"]),
                "numpy_ms": np_ms,
                "numpy_stages_ms": {k: v * 1e3 for k, v in stages.items()},
                "caltag_ms": ours,
                "ratio": np_ms / ours,
            })
            print(json.dumps(rows[-1]), file=sys.stderr)
    ratios = sorted(r["ratio"] for r in rows)
    print(json.dumps({
        "frames": len(rows),
        "numpy_median_ms": float(np.median([r["numpy_ms"] for r in rows])),
        "caltag_median_ms": float(np.median([r["caltag_ms"] for r in rows])),
        "ratio_median": ratios[len(ratios) // 2],
        "ratio_min": ratios[0],
        "numpy": np.__version__,
    }, indent=2))


if __name__ == "__main__":
    main()
