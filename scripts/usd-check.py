#!/usr/bin/env python3
"""Reads a USD file with Pixar's own library (PyPI `usd-core`) and prints, as JSON, what
stf's tests compare: the stage's metadata and, for every time sample of every Mesh prim,
its point, face and normal counts and its extent.

    python3 scripts/usd-check.py out.usda

Exit 3 when `pxr` cannot be imported (the tests then skip, or fail where
STF_REQUIRE_USD is set).
"""
import json
import sys

try:
    from pxr import Usd, UsdGeom
except ImportError as e:  # usd-core is absent
    print(f"usd-check: cannot import pxr ({e}); pip install usd-core", file=sys.stderr)
    sys.exit(3)


def main(path):
    stage = Usd.Stage.Open(path)
    if stage is None:
        print(f"usd-check: {path}: usd-core cannot open it", file=sys.stderr)
        return 1
    out = {
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage),
        "time_codes_per_second": stage.GetTimeCodesPerSecond(),
        "start": stage.GetStartTimeCode(),
        "end": stage.GetEndTimeCode(),
        "meshes": [],
    }
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        times = mesh.GetPointsAttr().GetTimeSamples()
        samples = []
        for t in times:
            points = mesh.GetPointsAttr().Get(t)
            counts = mesh.GetFaceVertexCountsAttr().Get(t)
            indices = mesh.GetFaceVertexIndicesAttr().Get(t)
            normals = mesh.GetNormalsAttr().Get(t)
            velocities = mesh.GetVelocitiesAttr().Get(t)
            extent = mesh.GetExtentAttr().Get(t)
            samples.append({
                "time": t,
                "points": len(points),
                "faces": len(counts),
                "triangles_only": all(c == 3 for c in counts),
                "indices": len(indices),
                "max_index": max(indices) if len(indices) else -1,
                "normals": len(normals) if normals is not None else 0,
                "velocities": len(velocities) if velocities is not None else 0,
                "extent": [list(extent[0]), list(extent[1])] if extent else None,
            })
        out["meshes"].append({
            "path": str(prim.GetPath()),
            "normals_interpolation": mesh.GetNormalsInterpolation(),
            "subdivision_scheme": str(mesh.GetSubdivisionSchemeAttr().Get()),
            "samples": samples,
        })
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
