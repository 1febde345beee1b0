#!/usr/bin/env python3
"""Time to equal error beside Mitsuba 3, on a Lambertian scene lit by two sphere lights.

usage: python3 benches/compare/mitsuba_compare.py [--dof] [--target 0.01]   (from the repository root)

Needs a Python with `pip install mitsuba numpy` and, for Mitsuba's vectorised CPU variant
`llvm_ad_rgb`, `apt-get install libllvm19` with DRJIT_LIBLLVM_PATH set to the libLLVM-19.so
it installs (`dpkg -L libllvm19`); LLVM 15 fails to compile its kernels. Not part of
`cargo test`.

The same scene goes to both renderers with the same radiometry: Mitsuba's `diffuse` BSDFs of
the same reflectance, `sphere` shapes with `area` emitters of radiance intensity / (pi r^2)
(penumbra's sphere lights), a `perspective` sensor with the same vertical field of view
(and, with --dof, a `thinlens` one with the same aperture radius and focus distance), the
`direct` integrator and the `stratified` sampler (penumbra: jittered). Each renderer is
measured against its own 4096-sample reference (penumbra's in one whole pattern, as
Mitsuba's is), penumbra three times: rendering every pixel
in every pass, with `--adaptive`, where the counts are passes, and with `--no-estimate`,
one pattern over all passes, at sample counts from 4 to 576, three seeds
each, 256 x 192, both cores; the time to reach the target relative RMSE (RMSE over the
reference's RMS luminance) is read off the fitted error-against-time line. The difference
of the two references shows that the scenes agree. Mitsuba's times are of renders after a
first one, whose kernel compilation is not counted.
"""
import argparse
import json
import math
import os
import subprocess
import tempfile
import time

import numpy as np

W, H = 256, 192
EYE, LOOK, FOV = (0.0, 2.0, 6.0), (0.0, 0.6, 0.0), 40.0
APERTURE, FOCUS = 0.12, 6.0
MATERIALS = {"floor": (0.8, 0.8, 0.8), "clay": (0.85, 0.55, 0.35), "teal": (0.25, 0.6, 0.6)}
SPHERES = [((-1.2, 0.6, 0.0), 0.6, "clay"), ((0.9, 0.5, 0.6), 0.5, "teal"), ((0.3, 1.5, -1.2), 0.4, "clay")]
LIGHTS = [((-2.5, 4.0, 1.0), 0.8, 40.0), ((2.5, 3.0, -1.5), 0.4, 15.0)]
FLOOR = [(-8, 0, -8), (8, 0, -8), (8, 0, 8), (-8, 0, 8)]


def penumbra_scene(path, dof, samples, seed):
    v = lambda p: "[%r, %r, %r]" % tuple(float(x) for x in p)
    out = [f"[render]\nwidth = {W}\nheight = {H}\nsamples = {samples}\nsampler = \"jittered\"\n"
           f"max_depth = 1\nseed = {seed}\n",
           f"[camera]\neye = {v(EYE)}\nlook_at = {v(LOOK)}\nfov = {FOV}\n"]
    if dof:
        out.append(f"aperture = {APERTURE}\nfocus_distance = {FOCUS}\n")
    for name, c in MATERIALS.items():
        out.append(f"[materials.{name}]\ncolor = {v(c)}\n")
    for c, r, i in LIGHTS:
        out.append(f"[[lights]]\ncenter = {v(c)}\nradius = {r}\nintensity = {i}\n")
    for c, r, m in SPHERES:
        out.append(f"[[spheres]]\ncenter = {v(c)}\nradius = {r}\nmaterial = \"{m}\"\n")
    a, b, c, d = FLOOR
    for tri in ((a, d, c), (a, c, b)):
        out.append(f"[[triangles]]\nvertices = [{', '.join(v(p) for p in tri)}]\nmaterial = \"floor\"\n")
    open(path, "w").write("\n".join(out))


def mitsuba_scene(mi, dof):
    T = mi.ScalarTransform4f
    sensor = {"type": "thinlens" if dof else "perspective", "fov": FOV, "fov_axis": "y",
              "to_world": T().look_at(origin=EYE, target=LOOK, up=(0, 1, 0)),
              "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"}},
              "sampler": {"type": "stratified", "sample_count": 16}}
    if dof:
        sensor.update({"aperture_radius": APERTURE, "focus_distance": FOCUS})
    scene = {"type": "scene", "integrator": {"type": "direct"}, "sensor": sensor}
    bsdf = lambda c: {"type": "diffuse", "reflectance": {"type": "rgb", "value": c}}
    for i, (c, r, m) in enumerate(SPHERES):
        scene[f"sphere{i}"] = {"type": "sphere", "center": c, "radius": r, "bsdf": bsdf(MATERIALS[m])}
    for i, (c, r, power) in enumerate(LIGHTS):
        radiance = power / (math.pi * r * r)
        scene[f"light{i}"] = {"type": "sphere", "center": c, "radius": r,
                              "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [radiance] * 3}}}
    a, b, c, d = FLOOR
    scene["floor"] = {"type": "rectangle", "bsdf": bsdf(MATERIALS["floor"]),
                      "to_world": T().scale((8, 1, 8)) @ T().rotate((1, 0, 0), -90)}
    return mi.load_dict(scene)


def luminance(img):
    return img[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def rel_rmse(img, ref):
    scale = math.sqrt(float(np.mean(luminance(ref) ** 2)))
    return math.sqrt(float(np.mean(luminance(img - ref) ** 2))) / scale


PENUMBRA_FLAGS = {"penumbra": [], "adaptive": ["--adaptive"], "whole": ["--no-estimate"]}


def run_penumbra(work, dof, samples, seed, curve="penumbra"):
    toml, pfm, stats = (os.path.join(work, f) for f in ("s.toml", "s.pfm", "s.json"))
    penumbra_scene(toml, dof, samples, seed)
    flags = PENUMBRA_FLAGS[curve]
    subprocess.run(["target/release/penumbra", "render", toml, "-o", pfm, "--stats-json", stats] + flags,
                   check=True, capture_output=True)
    return read_pfm(pfm), json.load(open(stats))["seconds"]


def read_pfm(path):
    with open(path, "rb") as f:
        assert f.readline().strip() == b"PF"
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4").reshape(h, w, 3)
    return np.flipud(data).astype(np.float64)


def run_mitsuba(mi, dr, scene, samples, seed):
    start = time.perf_counter()
    img = mi.render(scene, spp=samples, seed=seed)
    dr.eval(img)
    dr.sync_thread()
    return np.array(img, dtype=np.float64), time.perf_counter() - start


def time_to(points, target):
    """Seconds at which the log-log fit of (seconds, error) crosses `target`."""
    t, e = np.log([p[0] for p in points]), np.log([p[1] for p in points])
    slope, icpt = np.polyfit(t, e, 1)
    return math.exp((math.log(target) - icpt) / slope), slope


def main(work):
    """Runs the comparison with its scratch files in `work`."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--dof", action="store_true")
    ap.add_argument("--target", type=float, default=0.01)
    args = ap.parse_args()
    import mitsuba as mi
    import drjit as dr
    mi.set_variant("llvm_ad_rgb")
    subprocess.run(["cargo", "build", "--release", "--bin", "penumbra"], check=True, capture_output=True)
    scene = mitsuba_scene(mi, args.dof)
    run_mitsuba(mi, dr, scene, 16, 0)  # compiles the kernels
    ref_m, _ = run_mitsuba(mi, dr, scene, 4096, 1000)
    # One whole pattern, as Mitsuba's stratified sampler makes its reference: the halves'
    # reference has more error of its own, which the fit would charge to every curve.
    ref_p, _ = run_penumbra(work, args.dof, 4096, 1000, "whole")
    curves = {name: [] for name in list(PENUMBRA_FLAGS) + ["mitsuba"]}
    # Squares: Mitsuba's stratified sampler rounds a count up to one.
    for samples in (4, 9, 16, 36, 64, 144, 256, 576):
        for seed in (1, 2, 3):
            for name in PENUMBRA_FLAGS:
                img, secs = run_penumbra(work, args.dof, samples, seed, name)
                curves[name].append((secs, rel_rmse(img, ref_p), samples))
            img, secs = run_mitsuba(mi, dr, scene, samples, seed)
            curves["mitsuba"].append((secs, rel_rmse(img, ref_m), samples))
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    print(f"{cpu}; {W} x {H}, {'depth of field' if args.dof else 'pinhole'}; "
          f"references differ by {100 * rel_rmse(ref_p, ref_m):.2f}% relative RMSE")
    times = {}
    for name, pts in curves.items():
        times[name], slope = time_to(pts, args.target)
        at576 = [p for p in pts if p[2] == 576]
        print(f"{name:9} time to {100 * args.target:.1f}%: {times[name]:.3f} s (slope {slope:.2f}); "
              f"at 576 spp {np.mean([p[0] for p in at576]):.3f} s, {100 * np.mean([p[1] for p in at576]):.3f}%")
    for name in PENUMBRA_FLAGS:
        print(f"ratio (Mitsuba's time / {name}'s): {times['mitsuba'] / times[name]:.2f}x")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory(prefix="penumbra-mitsuba-") as scratch:
        main(scratch)
