"""Baseline for benches/fit.rs: the same Cook–Torrance fit of the same 2,000 samples with
scipy.optimize.least_squares — what a user would otherwise reach for.

    python3 -m pip install numpy scipy
    cargo bench --features bench --bench fit                 # writes fit_samples.csv and fit_rust.json
    OMP_NUM_THREADS=1 python3 benches/fit_scipy.py [DIR]

Same model (lecture Cook–Torrance, classic normalization, exact Fresnel, Lambert diffuse,
grey ks), same residual (log-type where f > 3σ, Gaussian elsewhere; see src/fit/problem.rs),
same six (m, n) starts and kd/ks start rule; bounds handled by least_squares itself ('trf',
kd in [0, 1], ks in [0, 100], m in [1e-3, 1], n in [1, 3]), 2-point finite-difference
Jacobian (its default). Prints the time of all starts (best of 3) and each parameter against
the Rust fit, in relative terms and in units of the Rust standard error.
"""
import csv
import json
import os
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

STARTS = [(0.05, 1.4), (0.15, 1.4), (0.4, 1.4), (0.05, 2.0), (0.15, 2.0), (0.4, 2.0)]
NAMES = ["kd_r", "kd_g", "kd_b", "ks", "roughness", "ior"]


def sph(theta_deg, phi_deg):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=1)


def load(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    wi = sph(col("theta_i_meas_deg"), col("phi_i_meas_deg"))
    wo = sph(col("theta_o_meas_deg"), col("phi_o_meas_deg"))
    f = np.stack([col("brdf_r"), col("brdf_g"), col("brdf_b")], axis=1)
    s = np.stack([col("std_r"), col("std_g"), col("std_b")], axis=1)
    return wi, wo, f, s


def cook_torrance(p, wi, wo):
    kd, ks, m, n = p[:3], p[3], p[4], p[5]
    ci, co = wi[:, 2], wo[:, 2]
    sv = wi + wo
    length = np.sqrt(np.einsum("ij,ij->i", sv, sv))
    nh = sv[:, 2] / length
    c = np.minimum(0.5 * length, 1.0)
    g = np.sqrt(np.maximum(n * n + c * c - 1.0, 0.0))
    F = 0.5 * (g - c) ** 2 / (g + c) ** 2 * (1 + (c * (g + c) - 1) ** 2 / (c * (g - c) + 1) ** 2)
    c2 = nh * nh
    D = np.exp((c2 - 1.0) / (c2 * m * m)) / (m * m * c2 * c2)
    G = np.minimum(1.0, np.minimum(2 * nh * co / c, 2 * nh * ci / c))
    spec = F * D * G / (np.pi * ci * co)
    return kd[None, :] / np.pi + ks * spec[:, None]


def residuals(p, wi, wo, f, s):
    fm = cook_torrance(p, wi, wo)
    lin = (fm - f) / s
    a, y = fm + s, f + s
    with np.errstate(invalid="ignore", divide="ignore"):
        log = np.log(a / y) * np.sqrt(a * y) / s
    return np.where(f > 3 * s, log, lin).ravel()


def starts(wi, wo, f):
    kd = np.clip(np.pi * np.quantile(f, 0.25, axis=0, method="nearest"), 1e-3, 0.99)
    excess = f.mean(axis=1) - kd.sum() / (3 * np.pi)
    k = int(np.argmax(excess))
    out = []
    for m0, n0 in STARTS:
        unit = cook_torrance(np.array([0, 0, 0, 1.0, m0, n0]), wi[k:k + 1], wo[k:k + 1])[0, 0]
        ks = np.clip(excess[k] / unit, 1e-3, 50.0) if excess[k] > 0 and unit > 0 else 1e-2
        out.append(np.array([*kd, ks, m0, n0]))
    return out


def fit(wi, wo, f, s):
    lo = [0, 0, 0, 0, 1e-3, 1.0]
    hi = [1, 1, 1, 100, 1.0, 3.0]
    best = None
    for x0 in starts(wi, wo, f):
        r = least_squares(residuals, x0, bounds=(lo, hi), args=(wi, wo, f, s))
        if best is None or r.cost < best.cost:
            best = r
    return best


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("GONIO_BENCH_DIR", tempfile.gettempdir())
    wi, wo, f, s = load(os.path.join(d, "fit_samples.csv"))
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        best = fit(wi, wo, f, s)
        times.append(time.perf_counter() - t0)
    with open(os.path.join(d, "fit_rust.json")) as fh:
        rust = json.load(fh)["fit"]
    print(f"scipy {__import__('scipy').__version__}: {len(f)} samples, 6 starts, best of 3: "
          f"{min(times) * 1e3:.0f} ms; chi2 {2 * best.cost:.3f} (Rust {rust['chi2']:.3f}), "
          f"status {best.status}, {best.nfev} evaluations in the best start")
    for name, v in zip(NAMES, best.x):
        r = rust["params"][name]
        print(f"  {name:<10} scipy {v:.8f}  rust {r['value']:.8f}  "
              f"rel diff {abs(v - r['value']) / r['value']:.1e}  "
              f"= {abs(v - r['value']) / r['std']:.3f} rust sigma")


if __name__ == "__main__":
    main()
