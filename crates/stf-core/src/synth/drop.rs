//! The built-in demo animation: a liquid ball falling into a shallow pool, with the crater,
//! a ring wave, a Worthington jet and a droplet that detaches from it.
//!
//! Each frame is a signed-distance-like field polygonised on its own by naive surface nets
//! (`fast-surface-nets`), so frames share no vertices and the topology changes (the ball and
//! the droplet are separate components for some frames). Units are metres, z is up and the
//! rate is 30 frames per second, like the real `drop` scene in `shared/data`.

use fast_surface_nets::ndshape::{RuntimeShape, Shape};
use fast_surface_nets::{surface_nets, SurfaceNetsBuffer};
use glam::Vec3;

use crate::mesh::measures::signed_volume;
use crate::mesh::TriMesh;

/// Parameters of the demo animation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoDrop {
    /// Number of frames [`demo_drop_sequence`] makes.
    pub frames: usize,
    /// Grid cell of the polygonisation, metres (clamped to 2 mm–0.5 m).
    pub cell: f32,
    /// Frames per second: frame t shows time t / fps seconds after the start.
    pub fps: f32,
}

impl Default for DemoDrop {
    fn default() -> Self {
        Self {
            frames: 48,
            cell: 0.0125,
            fps: 30.0,
        }
    }
}

const HALF: f32 = 0.5; // tank half width
const DEPTH: f32 = 0.1; // pool depth
const BALL_R: f32 = 0.075;
const BALL_Z0: f32 = 0.55;
const BALL_V0: f32 = -1.0;
const G: f32 = 9.81;
const DROPLET_R: f32 = 0.028;

fn smin(a: f32, b: f32, k: f32) -> f32 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// Time of impact of the ball on the still surface.
fn impact_time() -> f32 {
    // z0 + v0 t − g t²/2 − r = depth
    let c = BALL_Z0 - BALL_R - DEPTH;
    (BALL_V0 + (BALL_V0 * BALL_V0 + 2.0 * G * c).sqrt()) / G
}

struct State {
    ball: Option<Vec3>,
    droplet: Option<Vec3>,
    tau: f32,
}

fn state(t: f32) -> State {
    let ti = impact_time();
    let tau = t - ti;
    let ball_z = BALL_Z0 + BALL_V0 * t - 0.5 * G * t * t;
    let ball = (tau < 0.08).then(|| Vec3::new(0.0, 0.0, ball_z));
    // The droplet pinches off the top of the jet at τ = 0.33 s and flies ballistically.
    let release = 0.33;
    let droplet = if tau >= release {
        let s = tau - release;
        let z = DEPTH + 0.13 + 0.55 * s - 0.5 * G * s * s;
        (z > DEPTH - 0.01).then(|| Vec3::new(0.02 * s, 0.0, z))
    } else {
        None
    };
    State { ball, droplet, tau }
}

/// Height of the pool surface at horizontal distance `r` from the impact point.
fn height(r: f32, tau: f32) -> f32 {
    if tau <= 0.0 {
        return DEPTH;
    }
    let crater =
        0.045 * (-tau / 0.09).exp() * (1.0 - (-tau / 0.02).exp()) * (-(r * r) / 0.006).exp();
    let front = 0.55 * tau;
    let ring = 0.018 * (-tau / 0.8).exp() * (-((r - front) / 0.045).powi(2)).exp();
    let jet = if (0.12..0.5).contains(&tau) {
        0.14 * (std::f32::consts::PI * (tau - 0.12) / 0.38).sin() * (-(r * r) / 0.0012).exp()
    } else {
        0.0
    };
    DEPTH - crater + ring + jet
}

fn field(p: Vec3, s: &State) -> f32 {
    let r = (p.x * p.x + p.y * p.y).sqrt();
    let pool = (p.z - height(r, s.tau))
        .max(-p.z)
        .max(p.x.abs() - HALF)
        .max(p.y.abs() - HALF);
    let mut f = pool;
    if let Some(c) = s.ball {
        f = smin(f, (p - c).length() - BALL_R, 0.015);
    }
    if let Some(c) = s.droplet {
        f = smin(f, (p - c).length() - DROPLET_R, 0.004);
    }
    f
}

/// Frame `t` of the demo animation.
pub fn demo_drop_frame(params: &DemoDrop, t: usize) -> TriMesh {
    let s = state(t as f32 / params.fps.max(1e-3));
    // Finer than 2 mm would need grids of billions of cells.
    let h = params.cell.clamp(0.002, 0.5);
    let lo = Vec3::new(-HALF - 2.0 * h, -HALF - 2.0 * h, -2.0 * h);
    let hi = Vec3::new(HALF + 2.0 * h, HALF + 2.0 * h, BALL_Z0 + BALL_R + 2.0 * h);
    let dims = ((hi - lo) / h).ceil().as_uvec3() + 1;
    let shape = RuntimeShape::<u32, 3>::new([dims.x, dims.y, dims.z]);
    let mut sdf = vec![1f32; shape.usize()];
    for (i, v) in sdf.iter_mut().enumerate() {
        let [x, y, z] = shape.delinearize(i as u32);
        let p = lo + Vec3::new(x as f32, y as f32, z as f32) * h;
        *v = field(p, &s) / h;
    }
    let mut buf = SurfaceNetsBuffer::default();
    surface_nets(
        &sdf,
        &shape,
        [0; 3],
        [dims.x - 1, dims.y - 1, dims.z - 1],
        &mut buf,
    );
    let positions = buf
        .positions
        .iter()
        .map(|q| lo + Vec3::from(*q) * h)
        .collect();
    let triangles = buf
        .indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let mut mesh = TriMesh {
        positions,
        triangles,
    };
    if signed_volume(&mesh) < 0.0 {
        mesh.flip_winding();
    }
    mesh
}

/// Every frame of the demo animation (frames are independent: made in parallel).
pub fn demo_drop_sequence(params: &DemoDrop) -> Vec<TriMesh> {
    use rayon::prelude::*;
    (0..params.frames)
        .into_par_iter()
        .map(|t| demo_drop_frame(params, t))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::VertexAdjacency;

    fn components(m: &TriMesh) -> usize {
        let adj = VertexAdjacency::from_mesh(m);
        let all = crate::detect::Region::full(m.vertex_count());
        crate::segment::components(&adj, &all).len()
    }

    #[test]
    fn ball_is_separate_before_impact_and_droplet_later() {
        let p = DemoDrop {
            cell: 0.02,
            ..DemoDrop::default()
        };
        assert!(impact_time() * p.fps > 4.0);
        let f0 = demo_drop_frame(&p, 0);
        assert_eq!(components(&f0), 2, "pool + ball");
        assert!(signed_volume(&f0) > 0.0);
        // Somewhere after the jet the droplet flies on its own.
        let ti = impact_time();
        let t_fly = ((ti + 0.40) * p.fps).round() as usize;
        assert_eq!(components(&demo_drop_frame(&p, t_fly)), 2, "pool + droplet");
        let last = demo_drop_frame(&p, p.frames - 1);
        assert_eq!(components(&last), 1);
    }

    #[test]
    fn frames_are_deterministic() {
        let p = DemoDrop {
            cell: 0.03,
            frames: 4,
            ..DemoDrop::default()
        };
        assert_eq!(demo_drop_frame(&p, 3), demo_drop_frame(&p, 3));
    }
}
