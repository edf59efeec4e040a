#!/usr/bin/env python3
"""The comparison peer of `stf extract` (README "Benchmarks"): what a careful script with
libigl and SciPy does per frame of a mesh sequence, the steps of the paper's detection and
segmentation (§4.1–4.2) without aggregation:

  read, cotangent Laplacian and Voronoi mass matrix, the mean-curvature normal and its
  signed length along the vertex normal, 10 diffusion steps (λ = 1, positive cotangent
  weights normalised per row), the threshold γ = 12, connected components of the region.

  python3 -m pip install libigl scipy
  python3 bench/peer_extract.py SEQ_DIR [--frames N]

Prints the frames, vertices, selected vertices, components and the wall time (reading
included), one line in all; stf's side is `stf --backend cpu extract SEQ_DIR` timed the
same way (`bench/compare.sh` runs both).
"""
import argparse
import os
import sys
import time

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


def analyse(path, gamma=12.0, steps=10):
    v, f = igl.read_triangle_mesh(path)
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    L = igl.cotmatrix(v, f)  # symmetric, off-diagonal = cot weights / 2, rows sum to 0
    M = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI)
    area = M.diagonal()
    area = np.where(area > 0, area, 1.0)
    hn = -(L @ v) / area[:, None] / 2.0  # mean-curvature normal H n
    n = igl.per_vertex_normals(v, f)
    curv = np.einsum("ij,ij->i", hn, n)
    # Diffusion: each step replaces a value by the average of its neighbours weighted by
    # the positive cotangent weights.
    W = L.tocsr().copy()
    W.setdiag(0)
    W.data = np.maximum(W.data, 0.0)
    W.eliminate_zeros()
    rows = np.asarray(W.sum(axis=1)).ravel()
    rows = np.where(rows > 0, rows, 1.0)
    A = sp.diags(1.0 / rows) @ W
    for _ in range(steps):
        curv = A @ curv
    region = curv > gamma
    sel = np.flatnonzero(region)
    if sel.size == 0:
        return v.shape[0], 0, 0
    G = W[sel][:, sel]
    k, _ = connected_components(G, directed=False)
    return v.shape[0], sel.size, k


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("seq")
    ap.add_argument("--frames", type=int, default=None)
    a = ap.parse_args()
    files = sorted(
        os.path.join(a.seq, x)
        for x in os.listdir(a.seq)
        if x.lower().endswith((".ply", ".obj", ".off"))
    )
    if a.frames:
        files = files[: a.frames]
    if not files:
        sys.exit(f"{a.seq}: no frames")
    t0 = time.perf_counter()
    verts = sel = comps = 0
    for p in files:
        nv, ns, k = analyse(p)
        verts += nv
        sel += ns
        comps += k
    dt = time.perf_counter() - t0
    print(
        f"peer: {len(files)} frames, {verts} vertices, {sel} selected, {comps} components, "
        f"{dt:.2f} s"
    )


if __name__ == "__main__":
    main()
