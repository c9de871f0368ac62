"""Evaluates RGL .bsdf files with Mitsuba 3 (`measured` BSDF: RGB files in scalar_rgb, spectral
files in scalar_spectral) and Mitsuba XML materials, at direction pairs given by the caller: the
independent reader of the formats test (tests/it/formats.rs).

stdin: {"bsdf": [paths], "xml": [paths], "spectral": [paths],
        "pairs": [[wix, wiy, wiz, wox, woy, woz], ...],
        "wavelengths": [[l0, l1, l2, l3], ...]}   (nm, one row per pair; spectral files only)
stdout: {"<path>": [[r, g, b], ...]} for RGB files and XML, {"<path>": [[s0, s1, s2, s3], ...]}
(the spectrum at that pair's four wavelengths) for spectral files — f·cos(theta_o) as
Mitsuba's BSDF::eval returns it (si.wi = the light direction ωi, wo = the camera direction ωo:
reciprocity makes either assignment the same BRDF).
Exit 3 with the install hint when mitsuba is missing.
"""
import json
import sys

try:
    import mitsuba as mi
except ImportError:
    sys.stderr.write("mitsuba is not installed: python3 -m pip install mitsuba==3.9.1\n")
    sys.exit(3)

job = json.load(sys.stdin)
out = {"mitsuba_version": mi.__version__}


def evaluate(bsdf, spectral=False):
    ctx = mi.BSDFContext()
    values = []
    for k, p in enumerate(job["pairs"]):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(p[0], p[1], p[2])
        if spectral:
            si.wavelengths = mi.UnpolarizedSpectrum(*job["wavelengths"][k])
        v = bsdf.eval(ctx, si, mi.Vector3f(p[3], p[4], p[5]))
        values.append([float(v[c]) for c in range(4 if spectral else 3)])
    return values


if job.get("bsdf") or job.get("xml"):
    mi.set_variant("scalar_rgb")
    for path in job.get("bsdf", []):
        out[path] = evaluate(mi.load_dict({"type": "measured", "filename": path}))
    for path in job.get("xml", []):
        out[path] = evaluate(mi.load_file(path))
if job.get("spectral"):
    mi.set_variant("scalar_spectral")
    for path in job["spectral"]:
        out[path] = evaluate(mi.load_dict({"type": "measured", "filename": path}), True)
json.dump(out, sys.stdout)
