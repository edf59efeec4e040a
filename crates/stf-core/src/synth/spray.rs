//! Sprays with exactly known identities: the test bed of the tracker (ARCHITECTURE.md D5).
//!
//! A flat pool (a 3 m square at z = 0) and droplets: icospheres of radius 4–40 mm in
//! ballistic flight under g = 9.81 m/s² at 30 fps, each frame polygonised afresh (a random
//! rotation and subdivision level per droplet and frame), so consecutive frames share no
//! vertices. Droplets never touch (a candidate that would come within 3 mm of another at
//! any frame is rejected) and leave when they reach the pool. Every droplet has an id, so
//! a tracker's output can be scored exactly (`aggregate::metrics`).
//!
//! Scenes ([`SprayKind`]): sparse droplets; dense bursts from 3 cm discs; a big droplet
//! with small ones passing 5–40 mm from its surface; jets at 3.5–4 m/s emitting two or
//! three droplets per frame 4–7 cm apart (less than the 11–13 cm they move per frame);
//! droplets leaving and landing around splash sites; and all of them at once.

use glam::{DVec3, Quat, Vec3};

use super::{grid_plane, icosphere, SplitMix64};
use crate::error::{Error, Result};
use crate::extract::FrameSource;
use crate::mesh::{Repairs, TriMesh};

/// Gravity of every spray in its own z-up frame, m/s².
pub const SPRAY_GRAVITY: DVec3 = DVec3::new(0.0, 0.0, -9.81);

/// How a spray is sampled and oriented.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SprayOptions {
    /// Frames per second (30 by default).
    pub fps: f64,
    /// Rotation from the spray's z-up frame to the output's (identity by default; a
    /// quarter turn about x gives a y-up cache).
    pub orientation: glam::DQuat,
}

impl Default for SprayOptions {
    fn default() -> Self {
        Self {
            fps: 30.0,
            orientation: glam::DQuat::IDENTITY,
        }
    }
}
/// Side of the square pool, metres.
const POOL: f64 = 3.0;
/// Least gap between two droplets' surfaces, metres.
const GAP: f64 = 0.003;

/// Which spray.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SprayKind {
    /// Up to 14 droplets (radius 4–40 mm) launched anywhere over the pool.
    Sparse,
    /// Three bursts of up to 14 droplets (radius 4–20 mm) each, leaving a disc of radius
    /// 3 cm over three frames.
    Bursts,
    /// A droplet of radius 40 mm with up to 10 small ones (4–10 mm) passing 5–40 mm from
    /// its surface.
    BigSmallPass,
    /// Three jets at 3.5–4 m/s emitting droplets 4–7 cm apart.
    Jets,
    /// Up to 40 droplets leaving and landing around four splash sites.
    SpawnLand,
    /// Every other kind at once, each in a quarter of the pool, plus a few sparse droplets.
    Mixed,
}

impl SprayKind {
    /// Every kind, in declaration order.
    pub const ALL: [SprayKind; 6] = [
        SprayKind::Sparse,
        SprayKind::Bursts,
        SprayKind::BigSmallPass,
        SprayKind::Jets,
        SprayKind::SpawnLand,
        SprayKind::Mixed,
    ];

    /// A short human-readable name, e.g. `"fast jets"` (for reports; not parsed).
    pub fn name(self) -> &'static str {
        match self {
            SprayKind::Sparse => "sparse",
            SprayKind::Bursts => "dense bursts",
            SprayKind::BigSmallPass => "big/small pass",
            SprayKind::Jets => "fast jets",
            SprayKind::SpawnLand => "spawn/land",
            SprayKind::Mixed => "mixed",
        }
    }
}

/// One droplet: its radius and its state at its first frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Droplet {
    /// Its identity: its index in [`SprayScene::droplets`].
    pub id: usize,
    /// Radius, metres.
    pub radius: f64,
    /// First frame it is in.
    pub birth: usize,
    /// Centre at time `t0` (seconds), and velocity then (m/s), in the z-up frame.
    pub t0: f64,
    /// Centre at `t0`, metres.
    pub p0: DVec3,
    /// Velocity at `t0`, m/s.
    pub v0: DVec3,
    /// First frame it is no longer in (it reached the pool or the sequence ended).
    pub end: usize,
    fps: f64,
}

impl Droplet {
    /// Centre at frame `t` in the spray's z-up frame (ballistic from its launch state).
    pub fn centre(&self, t: usize) -> DVec3 {
        let dt = t as f64 / self.fps - self.t0;
        self.p0 + self.v0 * dt + 0.5 * SPRAY_GRAVITY * dt * dt
    }

    /// Whether it is in frame `t`: `birth ≤ t < end`.
    pub fn alive(&self, t: usize) -> bool {
        (self.birth..self.end).contains(&t)
    }
}

/// A generated spray: its frames and every droplet's identity.
#[derive(Debug, Clone)]
pub struct SprayScene {
    /// Which spray.
    pub kind: SprayKind,
    /// Number of frames.
    pub frames: usize,
    /// The seed it was generated with.
    pub seed: u64,
    /// Frame rate and orientation.
    pub options: SprayOptions,
    /// Every droplet, indexed by id.
    pub droplets: Vec<Droplet>,
    pool: TriMesh,
}

/// Builds a scene by proposing droplets and keeping those that touch nothing.
struct Builder {
    frames: usize,
    fps: f64,
    droplets: Vec<Droplet>,
}

impl Builder {
    /// Adds a droplet launched at time `t0` (seconds) from `p0` with velocity `v0`, if it
    /// lives at least three frames above the pool and keeps clear of every other droplet.
    /// Returns whether it was kept.
    fn propose(&mut self, radius: f64, t0: f64, p0: DVec3, v0: DVec3) -> bool {
        let birth = (t0 * self.fps).ceil().max(0.0) as usize;
        let mut d = Droplet {
            id: self.droplets.len(),
            radius,
            birth,
            t0,
            p0,
            v0,
            end: birth,
            fps: self.fps,
        };
        let inside =
            |c: DVec3| (0.05..POOL - 0.05).contains(&c.x) && (0.05..POOL - 0.05).contains(&c.y);
        let mut t = birth;
        while t < self.frames {
            let c = d.centre(t);
            if c.z - radius <= GAP || !inside(c) {
                break;
            }
            t += 1;
        }
        d.end = t;
        if d.end < d.birth + 3 {
            return false;
        }
        for o in &self.droplets {
            let (a, b) = (d.birth.max(o.birth), d.end.min(o.end));
            if (a..b).any(|t| (d.centre(t) - o.centre(t)).length() < d.radius + o.radius + GAP) {
                return false;
            }
        }
        self.droplets.push(d);
        true
    }
}

fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.next_f32() as f64
}

/// A unit direction at `elevation` above the horizontal, azimuth `azimuth` (radians).
fn direction(azimuth: f64, elevation: f64) -> DVec3 {
    DVec3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    )
}

/// A velocity of random azimuth, elevation in `elevation` (radians) and speed in `speed`.
fn random_velocity(rng: &mut SplitMix64, elevation: (f64, f64), speed: (f64, f64)) -> DVec3 {
    let azimuth = uniform(rng, 0.0, std::f64::consts::TAU);
    let e = uniform(rng, elevation.0, elevation.1);
    direction(azimuth, e) * uniform(rng, speed.0, speed.1)
}

fn sparse(b: &mut Builder, rng: &mut SplitMix64, region: (DVec3, f64), count: usize) {
    let (lo, size) = region;
    let mut kept = 0;
    for _ in 0..count * 40 {
        if kept == count {
            break;
        }
        let r = uniform(rng, 0.004, 0.04);
        let p = lo
            + DVec3::new(
                uniform(rng, 0.1, size - 0.1),
                uniform(rng, 0.1, size - 0.1),
                r + 0.01,
            );
        let v = random_velocity(rng, (0.8, 1.4), (1.0, 4.0));
        let t0 = uniform(rng, 0.0, 0.6 * b.frames as f64 / b.fps);
        kept += b.propose(r, t0, p, v) as usize;
    }
}

fn bursts(b: &mut Builder, rng: &mut SplitMix64, region: (DVec3, f64), count: usize) {
    let (lo, size) = region;
    for _ in 0..3 {
        let centre = lo
            + DVec3::new(
                uniform(rng, 0.3, size - 0.3),
                uniform(rng, 0.3, size - 0.3),
                0.0,
            );
        let t_burst = uniform(rng, 0.0, 0.4 * b.frames as f64 / b.fps);
        let mut kept = 0;
        for _ in 0..count * 60 {
            if kept == count {
                break;
            }
            let r = uniform(rng, 0.004, 0.02);
            let a = uniform(rng, 0.0, std::f64::consts::TAU);
            let q = uniform(rng, 0.0, 0.03);
            let p = centre + DVec3::new(q * a.cos(), q * a.sin(), r + 0.02);
            let v = random_velocity(rng, (0.7, 1.5), (0.5, 4.0));
            // Droplets leave the disc over three frames.
            let t0 = t_burst + uniform(rng, 0.0, 3.0) / b.fps;
            kept += b.propose(r, t0, p, v) as usize;
        }
    }
}

fn big_small_pass(b: &mut Builder, rng: &mut SplitMix64, region: (DVec3, f64), count: usize) {
    let (lo, size) = region;
    let big_r = 0.04;
    let start = lo + DVec3::new(0.3 * size, 0.5 * size, big_r + 0.01);
    let v_big = direction(0.0, 1.25) * 3.0;
    if !b.propose(big_r, 0.0, start, v_big) {
        return;
    }
    let Some(big) = b.droplets.last().cloned() else {
        return;
    };
    let mut kept = 0;
    for _ in 0..count * 60 {
        if kept == count {
            break;
        }
        let r = uniform(rng, 0.004, 0.01);
        let t_pass = uniform(rng, big.birth as f64 + 4.0, big.end as f64 - 2.0).floor() as usize;
        let gap = uniform(rng, 0.005, 0.04);
        let u = direction(
            uniform(rng, 0.0, std::f64::consts::TAU),
            uniform(rng, -0.6, 0.6),
        );
        let pass = big.centre(t_pass) + u * (big_r + r + gap);
        // Velocity at the pass: across u, 1.5–3.5 m/s.
        let w = u.cross(DVec3::Z).normalize_or(DVec3::X);
        let along = if rng.next_u64() & 1 == 0 { w } else { -w };
        let v_pass = (along + DVec3::new(0.0, 0.0, uniform(rng, -0.3, 0.3))).normalize()
            * uniform(rng, 1.5, 3.5);
        // Back to a launch 4–8 frames earlier: p(t) = p_pass − v_pass·τ + ½ g τ².
        let tau = uniform(rng, 4.0, 8.0) / b.fps;
        let t_pass_s = t_pass as f64 / b.fps;
        let p0 = pass - v_pass * tau + 0.5 * SPRAY_GRAVITY * tau * tau;
        let v0 = v_pass - SPRAY_GRAVITY * tau;
        kept += b.propose(r, t_pass_s - tau, p0, v0) as usize;
    }
}

fn jets(b: &mut Builder, rng: &mut SplitMix64, region: (DVec3, f64)) {
    let (lo, size) = region;
    for k in 0..3 {
        let nozzle = lo
            + DVec3::new(
                uniform(rng, 0.2, 0.4) * size,
                (0.2 + 0.3 * k as f64) * size,
                0.05,
            );
        let axis = direction(uniform(rng, -0.4, 0.4), uniform(rng, 0.9, 1.2));
        let speed = uniform(rng, 3.5, 4.0);
        let until = 0.6 * b.frames as f64 / b.fps;
        // Emission times along the stream: 4–7 cm apart at the jet's speed.
        let mut t = uniform(rng, 0.0, 0.1);
        while t < until {
            let r = uniform(rng, 0.004, 0.012);
            let jitter = DVec3::new(
                uniform(rng, -0.03, 0.03),
                uniform(rng, -0.03, 0.03),
                uniform(rng, -0.03, 0.03),
            );
            let v = (axis + jitter).normalize() * speed * uniform(rng, 0.98, 1.02);
            b.propose(r, t, nozzle + DVec3::new(0.0, 0.0, r), v);
            t += uniform(rng, 0.04, 0.07) / speed;
        }
    }
}

fn spawn_land(b: &mut Builder, rng: &mut SplitMix64, region: (DVec3, f64), count: usize) {
    let (lo, size) = region;
    let sites: Vec<DVec3> = (0..4)
        .map(|_| {
            lo + DVec3::new(
                uniform(rng, 0.25, size - 0.25),
                uniform(rng, 0.25, size - 0.25),
                0.0,
            )
        })
        .collect();
    let mut kept = 0;
    for _ in 0..count * 40 {
        if kept == count {
            break;
        }
        let site = sites[(rng.next_u64() % sites.len() as u64) as usize];
        let r = uniform(rng, 0.004, 0.025);
        let a = uniform(rng, 0.0, std::f64::consts::TAU);
        let q = uniform(rng, 0.0, 0.1);
        let p = site + DVec3::new(q * a.cos(), q * a.sin(), r + GAP + 0.002);
        let v = random_velocity(rng, (0.9, 1.4), (0.5, 2.0));
        let t0 = uniform(rng, 0.0, 0.85 * b.frames as f64 / b.fps);
        kept += b.propose(r, t0, p, v) as usize;
    }
}

impl SprayScene {
    /// The spray of `kind` over `frames` frames at 30 fps, z up; the same seed gives the
    /// same scene.
    pub fn generate(kind: SprayKind, frames: usize, seed: u64) -> Self {
        Self::generate_with(kind, frames, seed, SprayOptions::default())
    }

    /// [`SprayScene::generate`] sampled at `options.fps` and turned by
    /// `options.orientation`: the same motions in seconds and metres.
    pub fn generate_with(kind: SprayKind, frames: usize, seed: u64, options: SprayOptions) -> Self {
        let mut rng = SplitMix64(seed ^ (kind as u64 + 1).wrapping_mul(0x9E37_79B9));
        let mut b = Builder {
            frames,
            fps: options.fps,
            droplets: Vec::new(),
        };
        let whole = (DVec3::ZERO, POOL);
        let quarter = |i: usize| {
            (
                DVec3::new(
                    (i % 2) as f64 * 0.5 * POOL,
                    (i / 2) as f64 * 0.5 * POOL,
                    0.0,
                ),
                0.5 * POOL,
            )
        };
        match kind {
            SprayKind::Sparse => sparse(&mut b, &mut rng, whole, 14),
            SprayKind::Bursts => bursts(&mut b, &mut rng, whole, 14),
            SprayKind::BigSmallPass => big_small_pass(&mut b, &mut rng, whole, 10),
            SprayKind::Jets => jets(&mut b, &mut rng, whole),
            SprayKind::SpawnLand => spawn_land(&mut b, &mut rng, whole, 40),
            SprayKind::Mixed => {
                bursts(&mut b, &mut rng, quarter(0), 8);
                big_small_pass(&mut b, &mut rng, quarter(1), 6);
                jets(&mut b, &mut rng, quarter(2));
                spawn_land(&mut b, &mut rng, quarter(3), 16);
                sparse(&mut b, &mut rng, whole, 6);
            }
        }
        let mut pool = grid_plane(31, 31, POOL as f32, 0.0, 0);
        for p in &mut pool.positions {
            *p = options.orientation.as_quat() * *p;
        }
        SprayScene {
            kind,
            frames,
            seed,
            options,
            droplets: b.droplets,
            pool,
        }
    }

    /// The gravity of the frames, in length units per frame² (what the tracker estimates).
    pub fn gravity_per_frame(&self) -> DVec3 {
        self.options.orientation * SPRAY_GRAVITY / (self.options.fps * self.options.fps)
    }

    /// The droplets in frame `t`: (id, centre, radius), centres in the output frame.
    pub fn droplets_at(&self, t: usize) -> impl Iterator<Item = (usize, DVec3, f64)> + '_ {
        self.droplets
            .iter()
            .filter(move |d| d.alive(t))
            .map(move |d| (d.id, self.options.orientation * d.centre(t), d.radius))
    }

    /// Frame `t`: the pool and every droplet in it, each polygonised afresh.
    pub fn frame(&self, t: usize) -> TriMesh {
        let mut m = self.pool.clone();
        for (id, c, r) in self.droplets_at(t) {
            let mut rng =
                SplitMix64(self.seed ^ ((t as u64) << 32) ^ (id as u64).wrapping_mul(0x2545_F491));
            let level = 1 + (rng.next_u64() % 3) as u32;
            let axis = Vec3::new(
                rng.next_f32() - 0.5,
                rng.next_f32() - 0.5,
                rng.next_f32() - 0.5,
            )
            .normalize_or(Vec3::Z);
            let turn = Quat::from_axis_angle(axis, rng.next_f32() * std::f32::consts::TAU);
            let mut s = icosphere(r as f32, level);
            for p in &mut s.positions {
                *p = turn * *p + c.as_vec3();
            }
            m.append(&s);
        }
        m
    }

    /// The droplet a frame feature of frame `t` is (the one whose centre is within its
    /// radius of the feature's centroid), if any.
    pub fn identify(&self, t: usize, centroid: DVec3) -> Option<usize> {
        self.droplets_at(t)
            .map(|(id, c, r)| (id, (c - centroid).length(), r))
            .filter(|&(_, d, r)| d < 0.5 * r)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _, _)| id)
    }
}

impl FrameSource for SprayScene {
    fn frame_count(&self) -> usize {
        self.frames
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        if t >= self.frames {
            return Err(Error::invalid_parameter(format!("no frame {t}")));
        }
        Ok((self.frame(t), Repairs::default()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn droplets_never_touch_and_stay_above_the_pool() {
        for kind in SprayKind::ALL {
            let s = SprayScene::generate(kind, 40, 7);
            assert!(
                s.droplets.len() >= 8,
                "{}: {} droplets",
                kind.name(),
                s.droplets.len()
            );
            for t in 0..s.frames {
                let here: Vec<_> = s.droplets_at(t).collect();
                for (k, a) in here.iter().enumerate() {
                    assert!(a.1.z - a.2 > GAP * 0.99);
                    for b in &here[k + 1..] {
                        assert!((a.1 - b.1).length() >= a.2 + b.2 + GAP * 0.99);
                    }
                }
            }
        }
    }

    #[test]
    fn jets_move_further_per_frame_than_their_spacing() {
        let s = SprayScene::generate(SprayKind::Jets, 40, 3);
        let step: Vec<f64> = s
            .droplets
            .iter()
            .map(|d| (d.centre(d.birth + 1) - d.centre(d.birth)).length())
            .collect();
        assert!(step.iter().all(|&x| (0.09..0.15).contains(&x)), "{step:?}");
        // Some droplet of a jet is born nearer another's previous position than it moves.
        let close = s.droplets.iter().any(|d| {
            s.droplets.iter().any(|o| {
                o.id != d.id
                    && o.alive(d.birth)
                    && d.birth > 0
                    && o.alive(d.birth - 1)
                    && (d.centre(d.birth) - o.centre(d.birth - 1)).length() < 0.06
            })
        });
        assert!(close);
    }

    #[test]
    fn frames_share_no_vertices_and_identities_are_exact() {
        let s = SprayScene::generate(SprayKind::Sparse, 10, 1);
        let (a, b) = (s.frame(4), s.frame(5));
        assert_ne!(
            a.positions[a.positions.len() - 1],
            b.positions[b.positions.len() - 1]
        );
        for (id, c, _) in s.droplets_at(4) {
            assert_eq!(s.identify(4, c), Some(id));
        }
    }
}
