#!/usr/bin/env python3
"""Imports every frame of an stf output with Blender's own importers (PyPI `bpy`, Python
3.11, default importer options) and compares what Blender shows with what stf reads.

    python3 scripts/blender-check.py --stf target/debug/stf OUTPUT

OUTPUT is what stf reads as a sequence: a folder of .ply/.obj/.glb frames, a pattern
such as out/splash.####.obj, or one .usda file. For every frame: vertex and
face counts equal stf's (`stf info --json`), the world-space bounding box equals stf's
z-up box to 1e-4 (the frame opens upright), and every face but slivers (under 1e-10 square units) is
smooth-shaded with the file's normals (except frames byte-identical to --input's, which
are the input's own files). Prints one JSON object (per-frame rows and a summary); exit 1 on any
mismatch, 3 when bpy cannot be imported (the tests then skip, or fail where
STF_REQUIRE_BLENDER is set).
"""
import argparse
import json
import os
import subprocess
import sys

try:
    import bpy
except ImportError as e:
    print(f"blender-check: cannot import bpy ({e}); pip install bpy (Python 3.11)",
          file=sys.stderr)
    sys.exit(3)

TOLERANCE = 1e-4
# Faces smaller than this (square units) are slivers, not checked for shading.
SLIVER = 1e-10


def import_file(path):
    """Imports one file into an empty scene; returns its mesh objects."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".ply":
        bpy.ops.wm.ply_import(filepath=path)
    elif ext == ".obj":
        bpy.ops.wm.obj_import(filepath=path)
    elif ext in (".glb", ".gltf"):
        bpy.ops.import_scene.gltf(filepath=path)
    elif ext in (".usd", ".usda", ".usdc"):
        bpy.ops.wm.usd_import(filepath=path)
    else:
        raise ValueError(f"{path}: not a format this script imports")
    return [o for o in bpy.context.scene.objects if o.type == "MESH"]


def shaded_smooth(mesh, p):
    """Whether face p shades as a smooth surface: marked smooth, a sliver (no normal to
    shade with), or flat with the file's corner normals all equal to its own normal
    (glTF has no smooth flag: Blender's importer marks such faces flat, which looks the
    same)."""
    if p.use_smooth or p.area < SLIVER:
        return True
    n = p.normal
    return all(mesh.corner_normals[k].vector.dot(n) > 0.9999 for k in p.loop_indices)


def measure(objects):
    """Counts, world box and shading of the scene's meshes as evaluated now."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    vertices = faces = 0
    smooth = True
    normals = True
    lo = [float("inf")] * 3
    hi = [float("-inf")] * 3
    for o in objects:
        ev = o.evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        vertices += len(mesh.vertices)
        faces += len(mesh.polygons)
        smooth = smooth and all(shaded_smooth(mesh, p) for p in mesh.polygons)
        # Custom normals: the file's own, not ones Blender made up.
        normals = normals and mesh.has_custom_normals
        m = ev.matrix_world
        for v in mesh.vertices:
            w = m @ v.co
            for i in range(3):
                lo[i] = min(lo[i], w[i])
                hi[i] = max(hi[i], w[i])
        ev.to_mesh_clear()
    return {"vertices": vertices, "faces": faces, "smooth": smooth,
            "file_normals": normals, "bbox_min": lo, "bbox_max": hi}


def compare(row, ours):
    problems = []
    shading = not row.get("copied", False)
    for k in ("vertices", "faces"):
        if row[k] != ours[k]:
            problems.append(f"{k}: Blender {row[k]}, stf {ours[k]}")
    for k in ("bbox_min", "bbox_max"):
        d = max(abs(a - b) for a, b in zip(row[k], ours[k]))
        if d > TOLERANCE:
            problems.append(f"{k}: Blender {row[k]}, stf {ours[k]} (off by {d:.3g})")
    if shading and not row["smooth"]:
        problems.append("flat-shaded faces")
    if shading and not row["file_normals"]:
        problems.append("no normals from the file")
    return problems


class Quiet:
    """Blender's importers print to the process's stdout; it is kept for the JSON."""

    def __enter__(self):
        sys.stdout.flush()
        self.saved = os.dup(1)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self.saved, 1)
        os.close(self.saved)


def same_bytes(a, b):
    try:
        with open(a, "rb") as fa, open(b, "rb") as fb:
            return fa.read() == fb.read()
    except OSError:
        return False


def blender_frames(output, info, input_dir):
    """(Blender's measure, stf's row) for every frame stf lists."""
    rows = []
    if os.path.splitext(output)[1].lower() not in (".usd", ".usda", ".usdc"):
        for frame in info["per_frame"]:
            row = measure(import_file(frame["file"]))
            name = os.path.basename(frame["file"])
            # A frame stf left alone is the input's file: shaded as the input is.
            copied = input_dir is not None and same_bytes(frame["file"],
                                                          os.path.join(input_dir, name))
            row.update(frame=frame["frame"], file=name, copied=copied)
            rows.append((row, frame))
    else:
        objects = import_file(output)
        for frame in info["per_frame"]:
            bpy.context.scene.frame_set(int(frame["frame"]))
            row = measure(objects)
            row.update(frame=frame["frame"], file=os.path.basename(output))
            rows.append((row, frame))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--stf", required=True, help="the stf binary")
    ap.add_argument("--input", help="the input folder: frames equal to its files are copies, "
                    "and their shading is the input's")
    ap.add_argument("output", help="a folder of frames, a pattern or one .usda file")
    a = ap.parse_args()
    info = json.loads(subprocess.run([a.stf, "info", a.output, "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    with Quiet():
        rows = blender_frames(a.output, info, a.input)
    failures = []
    for row, ours in rows:
        row["problems"] = compare(row, ours)
        if row["problems"]:
            failures.append(f"{row['file']} frame {row['frame']}: " + "; ".join(row["problems"]))
    print(json.dumps({
        "blender": bpy.app.version_string,
        "frames": len(rows),
        "copied": sum(1 for r, _ in rows if r.get("copied")),
        "failures": failures,
        "rows": [r for r, _ in rows],
    }))
    for f in failures:
        print(f"blender-check: {f}", file=sys.stderr)
    return 1 if failures or not rows else 0


if __name__ == "__main__":
    sys.exit(main())
