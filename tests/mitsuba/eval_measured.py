"""Evaluates RGL .bsdf files with Mitsuba 3 (`measured` BSDF, scalar_rgb) and Mitsuba XML
materials, at direction pairs given by the caller: the independent reader of the formats test
(tests/it/formats.rs).

stdin: {"bsdf": [paths], "xml": [paths], "pairs": [[wix, wiy, wiz, wox, woy, woz], ...]}
stdout: {"<path>": [[r, g, b], ...]} — f·cos(theta_o) as Mitsuba's BSDF::eval returns it
(si.wi = the light direction ωi, wo = the camera direction ωo: reciprocity makes either
assignment the same BRDF).
Exit 3 with the install hint when mitsuba is missing.
"""
import json
import sys

try:
    import mitsuba as mi
except ImportError:
    sys.stderr.write("mitsuba is not installed: python3 -m pip install mitsuba==3.9.1\n")
    sys.exit(3)

mi.set_variant("scalar_rgb")
job = json.load(sys.stdin)
ctx = mi.BSDFContext()
out = {"mitsuba_version": mi.__version__}


def evaluate(bsdf):
    values = []
    for p in job["pairs"]:
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(p[0], p[1], p[2])
        v = bsdf.eval(ctx, si, mi.Vector3f(p[3], p[4], p[5]))
        values.append([float(v[0]), float(v[1]), float(v[2])])
    return values


for path in job.get("bsdf", []):
    out[path] = evaluate(mi.load_dict({"type": "measured", "filename": path}))
for path in job.get("xml", []):
    out[path] = evaluate(mi.load_file(path))
json.dump(out, sys.stdout)
