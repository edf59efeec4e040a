//! Per-vertex float attributes of a frame (a PLY's `velocity_x/y/z`, any other float
//! property), carried through edits by vertex identity (ARCHITECTURE.md D17).
//!
//! Edits change positions and connectivity but keep no vertex map, so attributes follow
//! positions: an output vertex at exactly an input vertex's position (bit for bit: the
//! edit did not touch it) takes that vertex's values unchanged; any other vertex (moved by
//! a stamp, relaxed by a cut, made by refinement) takes its nearest input vertex's.
//! Vertices of pasted mesh parts get their own velocity ([`PastedPart`]).

use std::collections::HashMap;
use std::ops::Range;

use glam::Vec3;

use super::{Aabb, TriMesh};

/// Named per-vertex float columns, each with one value per vertex.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VertexAttributes {
    /// Column names, as the file names them (`velocity_x`, `temperature`, ...).
    pub names: Vec<String>,
    /// One column per name, one value per vertex.
    pub columns: Vec<Vec<f32>>,
}

/// The velocity columns' names stf recognises, in x, y, z order: Blender's and Houdini's
/// PLY spellings.
const VELOCITY_NAMES: [[&str; 3]; 3] = [
    ["velocity_x", "velocity_y", "velocity_z"],
    ["vx", "vy", "vz"],
    ["v_x", "v_y", "v_z"],
];

impl VertexAttributes {
    /// No columns.
    pub fn is_empty(&self) -> bool {
        self.columns.is_empty()
    }

    /// The column named `name`.
    pub fn column(&self, name: &str) -> Option<&[f32]> {
        let k = self.names.iter().position(|n| n == name)?;
        self.columns.get(k).map(Vec::as_slice)
    }

    /// The indices of the x, y and z velocity columns (`velocity_x/y/z`, `vx/vy/vz` or
    /// `v_x/v_y/v_z`), when all three are there.
    pub fn velocity_columns(&self) -> Option<[usize; 3]> {
        if self.names.len() != self.columns.len() {
            return None;
        }
        VELOCITY_NAMES.iter().find_map(|names| {
            let at = |n: &str| self.names.iter().position(|m| m == n);
            Some([at(names[0])?, at(names[1])?, at(names[2])?])
        })
    }

    /// Per-vertex velocities, when the velocity columns are there.
    pub fn velocities(&self) -> Option<Vec<Vec3>> {
        let [x, y, z] = self.velocity_columns()?;
        let (x, y, z) = (&self.columns[x], &self.columns[y], &self.columns[z]);
        Some(
            (0..x.len().min(y.len()).min(z.len()))
                .map(|i| Vec3::new(x[i], y[i], z[i]))
                .collect(),
        )
    }

    /// Appends `v` as the columns `velocity_x/y/z`.
    pub fn push_velocities(&mut self, v: &[Vec3]) {
        for (a, name) in VELOCITY_NAMES[0].iter().enumerate() {
            self.names.push(name.to_string());
            self.columns
                .push(v.iter().map(|x| x.to_array()[a]).collect());
        }
    }

    /// Turns the velocity columns with `f` (a change of axes).
    pub fn map_velocities(&mut self, f: impl Fn(Vec3) -> Vec3) {
        let Some([x, y, z]) = self.velocity_columns() else {
            return;
        };
        let n = self.columns[x].len();
        for i in 0..n {
            let v = f(Vec3::new(
                self.columns[x][i],
                self.columns[y][i],
                self.columns[z][i],
            ));
            self.columns[x][i] = v.x;
            self.columns[y][i] = v.y;
            self.columns[z][i] = v.z;
        }
    }

    /// Whether every column has `n` values.
    pub fn fits(&self, n: usize) -> bool {
        self.names.len() == self.columns.len() && self.columns.iter().all(|c| c.len() == n)
    }
}

/// Vertices a paste appended (a mesh part of a clip) and their motion per target frame,
/// in the target's length units: the part's centroid motion between its clip frames,
/// placed and slowed as the paste is.
#[derive(Debug, Clone, PartialEq)]
pub struct PastedPart {
    /// The part's vertices in the pasted frame.
    pub vertices: Range<usize>,
    /// Displacement per target frame.
    pub velocity: Vec3,
}

/// The attributes of `output`'s vertices, from `input`'s (see the module doc); pasted
/// parts' velocity columns are `velocity × fps` (per second, as Blender's and USD's
/// velocities are), their other columns their nearest input vertex's. Empty when `attrs`
/// is empty or does not fit `input`.
pub fn transfer(
    input: &TriMesh,
    attrs: &VertexAttributes,
    output: &TriMesh,
    parts: &[PastedPart],
    fps: f32,
) -> VertexAttributes {
    if attrs.is_empty() || !attrs.fits(input.positions.len()) || input.positions.is_empty() {
        return VertexAttributes::default();
    }
    let exact: HashMap<[u32; 3], usize> = input
        .positions
        .iter()
        .enumerate()
        .rev() // the first of equal positions wins
        .map(|(i, p)| (p.to_array().map(f32::to_bits), i))
        .collect();
    let grid = PointGrid::new(&input.positions);
    let mut source: Vec<usize> = vec![0; output.positions.len()];
    let mut done = vec![false; output.positions.len()];
    // A pasted part may be far from every input vertex: one search, from its centroid.
    for part in parts {
        let range = part.vertices.start.min(source.len())..part.vertices.end.min(source.len());
        if range.is_empty() {
            continue;
        }
        let c = output.positions[range.clone()].iter().sum::<Vec3>() / range.len() as f32;
        let i = grid.nearest(&input.positions, c);
        for k in range {
            source[k] = i;
            done[k] = true;
        }
    }
    for (k, p) in output.positions.iter().enumerate() {
        if !done[k] {
            source[k] = match exact.get(&p.to_array().map(f32::to_bits)) {
                Some(&i) => i,
                None => grid.nearest(&input.positions, *p),
            };
        }
    }
    let mut out = VertexAttributes {
        names: attrs.names.clone(),
        columns: attrs
            .columns
            .iter()
            .map(|c| source.iter().map(|&i| c[i]).collect())
            .collect(),
    };
    if let Some(cols) = out.velocity_columns() {
        for part in parts {
            let v = part.velocity * fps;
            for i in part.vertices.clone().filter(|&i| i < source.len()) {
                for (c, x) in cols.iter().zip(v.to_array()) {
                    out.columns[*c][i] = x;
                }
            }
        }
    }
    out
}

/// Adds to the velocities of `now`'s vertices that an edit moved the motion of their
/// displacement: `later` is the same target frame pasted one frame later (or, with a
/// negative `fps`, one frame earlier: a backward difference), whose first
/// `kept` vertices (the target's, after cuts) are the same vertices as `now`'s; a vertex
/// refinement added takes the motion of its nearest such vertex. Vertices at an input
/// position (untouched) and of pasted parts (which have their own) are left alone.
pub fn add_displacement_motion(
    attrs: &mut VertexAttributes,
    input: &TriMesh,
    now: &TriMesh,
    later: &TriMesh,
    kept: usize,
    parts: &[PastedPart],
    fps: f32,
) {
    let Some(cols) = attrs.velocity_columns() else {
        return;
    };
    let kept = kept.min(now.positions.len()).min(later.positions.len());
    if kept == 0 || !attrs.fits(now.positions.len()) {
        return;
    }
    let at_input: std::collections::HashSet<[u32; 3]> = input
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    let step: Vec<Vec3> = (0..kept)
        .map(|i| later.positions[i] - now.positions[i])
        .collect();
    let grid = PointGrid::new(&now.positions[..kept]);
    for (k, p) in now.positions.iter().enumerate() {
        if at_input.contains(&p.to_array().map(f32::to_bits))
            || parts.iter().any(|part| part.vertices.contains(&k))
        {
            continue;
        }
        let i = if k < kept {
            k
        } else {
            grid.nearest(&now.positions[..kept], *p)
        };
        let d = step[i] * fps;
        for (c, x) in cols.iter().zip(d.to_array()) {
            attrs.columns[*c][k] += x;
        }
    }
}

/// Velocities for a frame that has none, from its neighbours in time: each vertex's
/// motion to the closest point of the next frame's surface and from the previous one's,
/// averaged where both are there, per second at `fps`. Without vertex correspondence this
/// is the surface's motion along its normal, what motion blur of a liquid surface shows
/// (sliding along itself is invisible); a vertex with no surface within `reach` in a
/// neighbour gets that side's contribution left out (zero when neither is near).
pub fn surface_velocities(
    prev: Option<&TriMesh>,
    this: &TriMesh,
    next: Option<&TriMesh>,
    fps: f32,
    reach: f32,
) -> Vec<Vec3> {
    let prev = prev.map(|m| TriangleGrid::new(m, reach));
    let next = next.map(|m| TriangleGrid::new(m, reach));
    this.positions
        .iter()
        .map(|&p| {
            let ahead = next.as_ref().and_then(|g| g.closest(p)).map(|q| q - p);
            let behind = prev.as_ref().and_then(|g| g.closest(p)).map(|q| p - q);
            let step = match (behind, ahead) {
                (Some(a), Some(b)) => 0.5 * (a + b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => Vec3::ZERO,
            };
            step * fps
        })
        .collect()
}

/// Triangles binned by their boxes in a uniform grid, for closest-point queries within a
/// reach.
struct TriangleGrid<'a> {
    mesh: &'a TriMesh,
    min: Vec3,
    cell: f32,
    reach: f32,
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl<'a> TriangleGrid<'a> {
    fn new(mesh: &'a TriMesh, reach: f32) -> Self {
        let bbox = mesh.bounding_box();
        let n = mesh.triangles.len().max(1) as f32;
        let size = (bbox.max - bbox.min).max_element().max(1e-12);
        // About one triangle per cell over a surface, and never more cells than reach asks.
        let cell = (size / n.sqrt()).max(reach / 4.0).max(size * 1e-6);
        let mut grid = Self {
            mesh,
            min: bbox.min,
            cell,
            reach,
            cells: HashMap::new(),
        };
        for t in 0..mesh.triangles.len() {
            let c = mesh.corners(t);
            let lo = grid.key(c[0].min(c[1]).min(c[2]));
            let hi = grid.key(c[0].max(c[1]).max(c[2]));
            for x in lo[0]..=hi[0] {
                for y in lo[1]..=hi[1] {
                    for z in lo[2]..=hi[2] {
                        grid.cells.entry([x, y, z]).or_default().push(t as u32);
                    }
                }
            }
        }
        grid
    }

    fn key(&self, p: Vec3) -> [i64; 3] {
        ((p - self.min) / self.cell)
            .floor()
            .to_array()
            .map(|k| k as i64)
    }

    /// The closest point of the surface to `p`, if one is within the reach.
    fn closest(&self, p: Vec3) -> Option<Vec3> {
        let c = self.key(p);
        let mut best: Option<(f32, Vec3)> = None;
        let rings = (self.reach / self.cell).ceil() as i64 + 1;
        for r in 0..=rings {
            for x in c[0] - r..=c[0] + r {
                for y in c[1] - r..=c[1] + r {
                    for z in c[2] - r..=c[2] + r {
                        if [x - c[0], y - c[1], z - c[2]].iter().all(|d| d.abs() != r) {
                            continue;
                        }
                        for &t in self.cells.get(&[x, y, z]).map_or(&[][..], |v| v) {
                            let q = super::measures::closest_point_on_triangle(
                                p,
                                self.mesh.corners(t as usize),
                            );
                            let d = q.distance_squared(p);
                            if best.is_none_or(|(b, _)| d < b) {
                                best = Some((d, q));
                            }
                        }
                    }
                }
            }
            // A triangle not met yet lies more than r cells away.
            if best.is_some_and(|(d, _)| d.sqrt() <= r as f32 * self.cell) {
                break;
            }
        }
        best.filter(|(d, _)| d.sqrt() <= self.reach).map(|(_, q)| q)
    }
}

/// A uniform grid over points for nearest-point queries.
struct PointGrid {
    min: Vec3,
    cell: f32,
    dims: [i64; 3],
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl PointGrid {
    fn new(points: &[Vec3]) -> Self {
        let bbox = Aabb::from_points(points);
        let size = (bbox.max - bbox.min).max(Vec3::splat(1e-12));
        // About two points per cell of a surface's worth of cells.
        let cell = (size.x.max(size.y).max(size.z) / (points.len() as f32).sqrt().max(1.0))
            .max(size.max_element() * 1e-6)
            .max(f32::MIN_POSITIVE);
        let dims = (size / cell).ceil().to_array().map(|d| d as i64 + 1);
        let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut grid = Self {
            min: bbox.min,
            cell,
            dims,
            cells: HashMap::new(),
        };
        for (i, &p) in points.iter().enumerate() {
            cells.entry(grid.key(p)).or_default().push(i as u32);
        }
        grid.cells = cells;
        grid
    }

    fn key(&self, p: Vec3) -> [i64; 3] {
        let k = ((p - self.min) / self.cell).floor().to_array();
        [0, 1, 2].map(|a| (k[a] as i64).clamp(0, self.dims[a] - 1))
    }

    /// The index of the point nearest `p` (the lowest index among equally near ones).
    fn nearest(&self, points: &[Vec3], p: Vec3) -> usize {
        let c = self.key(p);
        let mut best = (f32::INFINITY, usize::MAX);
        let max_ring = self.dims.iter().copied().max().unwrap_or(1);
        let span = |a: usize, r: i64| (c[a] - r).max(0)..=(c[a] + r).min(self.dims[a] - 1);
        for r in 0..=max_ring {
            for x in span(0, r) {
                for y in span(1, r) {
                    for z in span(2, r) {
                        let on_shell = [x - c[0], y - c[1], z - c[2]].iter().any(|d| d.abs() == r);
                        if !on_shell {
                            continue;
                        }
                        for &i in self.cells.get(&[x, y, z]).map_or(&[][..], |v| v) {
                            let d = points[i as usize].distance_squared(p);
                            if d < best.0 || (d == best.0 && (i as usize) < best.1) {
                                best = (d, i as usize);
                            }
                        }
                    }
                }
            }
            // Every point outside ring r is at least r cells away.
            if best.1 != usize::MAX && best.0.sqrt() <= r as f32 * self.cell {
                break;
            }
        }
        best.1.min(points.len() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;

    fn with_velocity(m: &TriMesh) -> VertexAttributes {
        VertexAttributes {
            names: ["velocity_x", "velocity_y", "velocity_z", "temperature"]
                .map(String::from)
                .to_vec(),
            columns: vec![
                m.positions.iter().map(|p| p.x * 2.0).collect(),
                m.positions.iter().map(|p| -p.y).collect(),
                m.positions.iter().map(|p| p.z + 1.0).collect(),
                (0..m.positions.len()).map(|i| i as f32).collect(),
            ],
        }
    }

    #[test]
    fn untouched_vertices_keep_their_values_bit_for_bit_and_moved_ones_the_nearest() {
        let input = icosphere(1.0, 2);
        let attrs = with_velocity(&input);
        // Reordered, one vertex moved a little, one appended far away.
        let mut output = TriMesh {
            positions: input.positions.iter().rev().copied().collect(),
            triangles: Vec::new(),
        };
        output.positions[0] += Vec3::splat(1e-4);
        output.positions.push(Vec3::new(0.0, 0.0, 5.0));
        let n = output.positions.len();
        let parts = [PastedPart {
            vertices: n - 1..n,
            velocity: Vec3::new(0.0, 0.0, -0.5),
        }];
        let out = transfer(&input, &attrs, &output, &parts, 24.0);
        assert!(out.fits(n));
        let last = input.positions.len() - 1;
        for k in 1..input.positions.len() {
            let i = last - k;
            for c in 0..4 {
                assert_eq!(out.columns[c][k].to_bits(), attrs.columns[c][i].to_bits());
            }
        }
        // The moved vertex: its own input vertex is still the nearest.
        assert_eq!(out.columns[3][0], last as f32);
        // The pasted part: its own velocity per second; other columns from the nearest.
        let v = out.velocities().unwrap()[n - 1];
        assert_eq!(v, Vec3::new(0.0, 0.0, -12.0));
        let top = (0..input.positions.len())
            .max_by(|&a, &b| input.positions[a].z.total_cmp(&input.positions[b].z))
            .unwrap();
        assert_eq!(out.columns[3][n - 1], top as f32);
    }

    #[test]
    fn the_grid_finds_what_brute_force_finds() {
        let input = icosphere(0.7, 3);
        let grid = PointGrid::new(&input.positions);
        for k in 0..200 {
            let t = k as f32 * 0.37;
            let q = Vec3::new(t.sin() * 1.3, (t * 1.7).cos() * 0.9, (t * 0.3).sin() * 2.0);
            let brute = (0..input.positions.len())
                .min_by(|&a, &b| {
                    input.positions[a]
                        .distance_squared(q)
                        .total_cmp(&input.positions[b].distance_squared(q))
                        .then(a.cmp(&b))
                })
                .unwrap();
            assert_eq!(grid.nearest(&input.positions, q), brute, "query {q}");
        }
    }

    #[test]
    fn a_growing_sphere_moves_outward_at_its_rate() {
        // Radius 1.0, 1.1, 1.2 at 10 frames per second: 1 unit per second outward.
        let m = |r: f32| icosphere(r, 3);
        let (a, b, c) = (m(1.0), m(1.1), m(1.2));
        let v = surface_velocities(Some(&a), &b, Some(&c), 10.0, 0.5);
        for (p, v) in b.positions.iter().zip(&v) {
            let radial = v.dot(p.normalize());
            // Facets sit inside the sphere by up to ~1 %: the rate within 5 %.
            assert!((radial - 1.0).abs() < 0.05, "{p}: {v}");
            assert!((*v - radial * p.normalize()).length() < 0.05, "{p}: {v}");
        }
        // One side only, and nothing within reach.
        let fwd = surface_velocities(None, &b, Some(&c), 10.0, 0.5);
        assert!(fwd.iter().all(|v| (v.length() - 1.0).abs() < 0.1));
        let far = surface_velocities(None, &a, Some(&m(3.0)), 10.0, 0.5);
        assert!(far.iter().all(|v| *v == Vec3::ZERO));
    }

    #[test]
    fn the_triangle_grid_finds_what_brute_force_finds() {
        let m = icosphere(0.8, 2);
        let grid = TriangleGrid::new(&m, 0.6);
        for k in 0..200 {
            let t = k as f32 * 0.41;
            let q = Vec3::new(t.sin(), (t * 1.3).cos(), (t * 0.7).sin()) * (0.5 + 0.01 * k as f32);
            let (_, brute, d) = crate::edit::footprint::closest_point(&m, q).unwrap();
            match grid.closest(q) {
                Some(p) => assert!((p.distance(q) - d).abs() < 1e-6, "{q}: {p} vs {brute}"),
                None => assert!(d > 0.6, "{q}: {d} is within reach"),
            }
        }
    }

    #[test]
    fn displacement_motion_is_added_where_the_edit_moved_vertices_only() {
        // A strip of 4 vertices: the input, then vertex 1 raised by 0.1 now and 0.3 a
        // frame later, and a refined vertex 4 next to vertex 1.
        let input = TriMesh {
            positions: (0..4).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect(),
            triangles: Vec::new(),
        };
        let mut now = input.clone();
        now.positions[1].z = 0.1;
        now.positions.push(Vec3::new(1.2, 0.0, 0.05));
        let mut later = input.clone();
        later.positions[1].z = 0.3;
        let mut attrs = VertexAttributes {
            names: ["vx", "vy", "vz"].map(String::from).to_vec(),
            columns: vec![vec![1.0; 5], vec![0.0; 5], vec![0.0; 5]],
        };
        add_displacement_motion(&mut attrs, &input, &now, &later, 4, &[], 10.0);
        let v = attrs.velocities().unwrap();
        assert_eq!(v[0], Vec3::new(1.0, 0.0, 0.0), "untouched");
        assert!(
            (v[1] - Vec3::new(1.0, 0.0, 2.0)).length() < 1e-5,
            "{}",
            v[1]
        );
        assert!(
            (v[4] - Vec3::new(1.0, 0.0, 2.0)).length() < 1e-5,
            "refined: {}",
            v[4]
        );
    }

    #[test]
    fn velocity_names_and_mismatched_columns() {
        let m = icosphere(1.0, 0);
        let mut a = with_velocity(&m);
        assert_eq!(a.velocity_columns(), Some([0, 1, 2]));
        a.names[0] = "vx".into();
        assert_eq!(a.velocity_columns(), None);
        a.columns[0].pop();
        assert!(transfer(&m, &a, &m, &[], 24.0).is_empty());
    }
}
