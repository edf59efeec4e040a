//! Built-in geometry: reference shapes for tests and the demo animation.
//!
//! Everything here is deterministic (a fixed-seed SplitMix64 drives the jitter), so tests
//! and the demo give the same bytes on every machine.

mod drop;
mod ocean;
pub mod spray;

use std::collections::HashMap;

use glam::Vec3;

use crate::mesh::TriMesh;

pub use drop::{demo_drop_frame, demo_drop_sequence, DemoDrop};
pub use ocean::{fft, Ocean};
pub use spray::{SprayKind, SprayScene};

/// SplitMix64: a tiny deterministic generator for jitter.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next value, uniform over all of `u64`.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Icosphere of the given radius: an icosahedron subdivided `levels` times, vertices
/// projected on the sphere. Outward winding.
pub fn icosphere(radius: f32, levels: u32) -> TriMesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut positions: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|&p| Vec3::from(p).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut m = |a: u32, b: u32, positions: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                positions.push((positions[a as usize] + positions[b as usize]).normalize());
                positions.len() as u32 - 1
            })
        };
        for &[a, b, c] in &triangles {
            let ab = m(a, b, &mut positions);
            let bc = m(b, c, &mut positions);
            let ca = m(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    for p in &mut positions {
        *p *= radius;
    }
    TriMesh {
        positions,
        triangles,
    }
}

/// A flat `nx × ny` grid of squares of side `size / (n − 1)` in the z = 0 plane, each
/// interior vertex jittered in-plane by up to `jitter` cell sizes, each square split along
/// a random diagonal. An open surface with an irregular triangulation.
pub fn grid_plane(nx: usize, ny: usize, size: f32, jitter: f32, seed: u64) -> TriMesh {
    let (nx, ny) = (nx.max(2), ny.max(2));
    let mut rng = SplitMix64(seed);
    let h = size / (nx.max(2) - 1) as f32;
    let boundary = grid_boundary(nx, ny);
    let mut positions = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let mut p = Vec3::new(i as f32 * h, j as f32 * h, 0.0);
            if !boundary[j * nx + i] {
                p.x += (rng.next_f32() - 0.5) * jitter * h;
                p.y += (rng.next_f32() - 0.5) * jitter * h;
            }
            positions.push(p);
        }
    }
    let mut triangles = Vec::with_capacity(2 * (nx - 1) * (ny - 1));
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let a = (j * nx + i) as u32;
            let b = a + 1;
            let c = a + nx as u32 + 1;
            let d = a + nx as u32;
            if jitter > 0.0 && rng.next_u64() & 1 == 1 {
                triangles.extend_from_slice(&[[a, b, d], [b, c, d]]);
            } else {
                triangles.extend_from_slice(&[[a, b, c], [a, c, d]]);
            }
        }
    }
    TriMesh {
        positions,
        triangles,
    }
}

/// Which vertices of [`grid_plane`] lie on its border.
pub fn grid_boundary(nx: usize, ny: usize) -> Vec<bool> {
    (0..nx * ny)
        .map(|k| {
            let (i, j) = (k % nx, k / nx);
            i == 0 || j == 0 || i == nx - 1 || j == ny - 1
        })
        .collect()
}
