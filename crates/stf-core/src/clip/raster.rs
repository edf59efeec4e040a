//! CPU reference rasteriser: triangles in a plane, per-vertex attributes interpolated
//! linearly at texel centres (the off-screen raster pipeline of §5.1, on the CPU).
//!
//! A texel is covered when its centre lies inside a triangle (barycentric coordinates
//! ≥ −1e-6, so shared edges leave no cracks). Where the projection folds, the sample with
//! the greatest depth wins, like a depth test looking down the normal; ties keep the first
//! triangle, so the result does not depend on anything but the input order.

use glam::Vec2;

/// A regular grid of `nx × ny` texels over `[min, max]`, row-major (x fastest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// The corner of texel (0, 0), at the least x and y.
    pub min: Vec2,
    /// The opposite corner, of texel (nx − 1, ny − 1).
    pub max: Vec2,
    /// Texels along x (columns).
    pub nx: usize,
    /// Texels along y (rows).
    pub ny: usize,
}

impl Grid {
    /// The extent of one texel along x and y; a grid with a zero or negative size
    /// rasterises nothing.
    pub fn texel_size(&self) -> Vec2 {
        (self.max - self.min) / Vec2::new(self.nx as f32, self.ny as f32)
    }

    /// Centre of texel (i, j).
    pub fn center(&self, i: usize, j: usize) -> Vec2 {
        self.min + (Vec2::new(i as f32, j as f32) + 0.5) * self.texel_size()
    }
}

/// Whether the raster draws triangle `t`: its indices are in range and it is not too thin
/// to measure (area at most ε times its longest edge from the first corner, squared).
/// Every rasteriser of stamps (the GPU one too) draws exactly these.
pub fn drawable(points: &[Vec2], t: &[u32; 3]) -> bool {
    let [a, b, c] = t.map(|v| v as usize);
    if a.max(b).max(c) >= points.len() {
        return false;
    }
    let (pa, pb, pc) = (points[a], points[b], points[c]);
    let area = (pb - pa).perp_dot(pc - pa);
    area.abs() > f32::EPSILON * (pb - pa).length_squared().max((pc - pa).length_squared())
}

/// Triangles projected into a plane with `K` attributes per vertex: what a rasteriser
/// draws (for a stamp, S' in the stamp frame, §5.1).
#[derive(Debug, Clone, Copy)]
pub struct ProjectedMesh<'a, const K: usize> {
    /// The vertices in the plane.
    pub points: &'a [Vec2],
    /// Height of each vertex above the plane; the greatest wins where the projection folds.
    pub depth: &'a [f32],
    /// The values interpolated at texel centres, one row per vertex.
    pub attributes: &'a [[f32; K]],
    /// Corner indices into `points`.
    pub triangles: &'a [[u32; 3]],
}

/// Rasterises `mesh` over `grid`. Returns the attributes per texel and the coverage mask.
pub fn rasterize<const K: usize>(
    grid: &Grid,
    mesh: &ProjectedMesh<'_, K>,
) -> (Vec<[f32; K]>, Vec<bool>) {
    let (points, depth, attributes) = (mesh.points, mesh.depth, mesh.attributes);
    let n = grid.nx * grid.ny;
    let mut out = vec![[0f32; K]; n];
    let mut covered = vec![false; n];
    let mut best = vec![f32::NEG_INFINITY; n];
    let ts = grid.texel_size();
    if !(ts.x > 0.0 && ts.y > 0.0) {
        return (out, covered);
    }
    for t in mesh.triangles {
        if !drawable(points, t) {
            continue;
        }
        let [a, b, c] = t.map(|v| v as usize);
        let (pa, pb, pc) = (points[a], points[b], points[c]);
        let area = (pb - pa).perp_dot(pc - pa);
        let lo = pa.min(pb).min(pc);
        let hi = pa.max(pb).max(pc);
        let i0 = (((lo.x - grid.min.x) / ts.x - 0.5).floor().max(0.0)) as usize;
        let j0 = (((lo.y - grid.min.y) / ts.y - 0.5).floor().max(0.0)) as usize;
        let i1 =
            ((((hi.x - grid.min.x) / ts.x - 0.5).ceil()) as usize).min(grid.nx.saturating_sub(1));
        let j1 =
            ((((hi.y - grid.min.y) / ts.y - 0.5).ceil()) as usize).min(grid.ny.saturating_sub(1));
        for j in j0..=j1 {
            for i in i0..=i1 {
                let p = grid.center(i, j);
                let wa = (pb - p).perp_dot(pc - p) / area;
                let wb = (pc - p).perp_dot(pa - p) / area;
                let wc = 1.0 - wa - wb;
                if wa < -1e-6 || wb < -1e-6 || wc < -1e-6 {
                    continue;
                }
                let d = wa * depth[a] + wb * depth[b] + wc * depth[c];
                let k = j * grid.nx + i;
                if covered[k] && d <= best[k] {
                    continue;
                }
                best[k] = d;
                covered[k] = true;
                for q in 0..K {
                    out[k][q] =
                        wa * attributes[a][q] + wb * attributes[b][q] + wc * attributes[c][q];
                }
            }
        }
    }
    (out, covered)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_attributes_are_reproduced_exactly() {
        // Two triangles covering the unit square; attribute = 2x + 3y + 1.
        let pts = [Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
        let f = |p: Vec2| [2.0 * p.x + 3.0 * p.y + 1.0];
        let attrs: Vec<[f32; 1]> = pts.iter().map(|&p| f(p)).collect();
        let grid = Grid {
            min: Vec2::ZERO,
            max: Vec2::ONE,
            nx: 8,
            ny: 8,
        };
        let mesh = ProjectedMesh {
            points: &pts,
            depth: &[0.0; 4],
            attributes: &attrs,
            triangles: &[[0, 1, 2], [0, 2, 3]],
        };
        let (out, cov) = rasterize(&grid, &mesh);
        assert!(cov.iter().all(|&c| c), "no cracks on the shared diagonal");
        for j in 0..8 {
            for i in 0..8 {
                let e = f(grid.center(i, j))[0];
                assert!((out[j * 8 + i][0] - e).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn depth_test_keeps_the_top_layer() {
        let pts = [Vec2::ZERO, Vec2::new(2.0, 0.0), Vec2::new(0.0, 2.0)];
        let grid = Grid {
            min: Vec2::ZERO,
            max: Vec2::ONE,
            nx: 2,
            ny: 2,
        };
        let attrs_low = [[1.0f32]; 3];
        let mesh = ProjectedMesh {
            points: &[pts[0], pts[1], pts[2], pts[0], pts[1], pts[2]],
            depth: &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
            attributes: &[
                attrs_low[0],
                attrs_low[1],
                attrs_low[2],
                [5.0],
                [5.0],
                [5.0],
            ],
            triangles: &[[0, 1, 2], [3, 4, 5]],
        };
        let (out, _) = rasterize(&grid, &mesh);
        assert!(out.iter().all(|a| a[0] == 5.0));
    }
}
