"""Baseline for brdf/benches/eval.rs: the lecture's Cook–Torrance (red-plastic preset: classic
normalization, exact dielectric Fresnel, Lambert diffuse) vectorized in numpy over the same 1M
direction pairs, which the Rust bench writes to $GONIO_BENCH_DIR (default: the temp dir).

    python3 -m pip install numpy
    cargo bench -p gonio-brdf --features bench --bench eval        # writes wi.f64, wo.f64, f.f64
    OMP_NUM_THREADS=1 python3 brdf/benches/numpy_ct.py [DIR]

Prints numpy's evaluations per second (best of several runs, one core: elementwise numpy
ops are single-threaded) and the largest relative difference to the Rust values.
"""
import os
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np  # noqa: E402

KD = np.array([0.50, 0.05, 0.04])
KS = np.array([0.5, 0.5, 0.5])
M = 0.2
IOR = 1.5
HORIZON_COS = 1e-12


def cook_torrance(wi, wo):
    ci = wi[:, 2]
    co = wo[:, 2]
    s = wi + wo
    length = np.sqrt(np.einsum("ij,ij->i", s, s))
    nh = s[:, 2] / length
    c = 0.5 * length
    # Fresnel (n > 1, so no total internal reflection)
    g = np.sqrt(IOR * IOR + c * c - 1.0)
    a = g - c
    b = g + c
    u = c * b - 1.0
    v = c * a + 1.0
    F = 0.5 * (a * a) / (b * b) * (1.0 + (u * u) / (v * v))
    # Beckmann, raw
    c2 = nh * nh
    D = np.exp((c2 - 1.0) / (c2 * M * M)) / (M * M * c2 * c2)
    # V-cavity geometry
    k = 2.0 * nh / c
    G = np.minimum(1.0, np.minimum(k * co, k * ci))
    spec = F * D * G / (np.pi * ci * co)
    f = KD[None, :] / np.pi + KS[None, :] * spec[:, None]
    f[~((ci > HORIZON_COS) & (co > HORIZON_COS))] = 0.0
    return f


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("GONIO_BENCH_DIR", tempfile.gettempdir())
    wi = np.fromfile(os.path.join(d, "wi.f64"), dtype="<f8").reshape(-1, 3)
    wo = np.fromfile(os.path.join(d, "wo.f64"), dtype="<f8").reshape(-1, 3)
    ref = np.fromfile(os.path.join(d, "f.f64"), dtype="<f8").reshape(-1, 3)
    n = len(wi)
    times, cpu = [], []
    for _ in range(7):
        t0, c0 = time.perf_counter(), time.process_time()
        f = cook_torrance(wi, wo)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    best = min(times)
    rel = np.max(np.abs(f - ref) / np.maximum(np.abs(ref), 1e-300))
    print(f"numpy {np.__version__}: {n} pairs, best {best * 1e3:.1f} ms, "
          f"median {sorted(times)[len(times) // 2] * 1e3:.1f} ms -> {n / best:.3e} evals/s "
          f"(best CPU time {min(cpu) * 1e3:.1f} ms -> {n / min(cpu):.3e} evals/s)")
    print(f"max relative difference to the Rust values: {rel:.2e}")


if __name__ == "__main__":
    main()
