//! A procedural ocean to paste onto: Tessendorf's FFT ocean ("Simulating Ocean Water",
//! SIGGRAPH course notes 2001).
//!
//! The height field is `h(x, t) = Σ_k h̃(k, t) e^{i k·x}` over the wave vectors of an
//! `n × n` periodic patch of side `size`, with `h̃(k, t) = h̃0(k) e^{iω t} +
//! conj(h̃0(−k)) e^{−iω t}`, deep-water dispersion `ω = √(g |k|)`, and `h̃0` Gaussian with the
//! Phillips spectrum `P(k) ∝ e^{−1/(kL)²} / k⁴ · |k̂·ŵ|²`, `L = V²/g`. Choppy waves move
//! each vertex horizontally by `−λ Σ i k/|k| h̃ e^{i k·x}`. Heights are scaled so that their
//! RMS over the patch at t = 0 equals `rms_height` (easier to choose than Phillips' A).
//! Deterministic: a fixed-seed SplitMix64 draws the spectrum, and the FFT is in f64.

use glam::{Vec2, Vec3};

use super::{grid_plane, SplitMix64};
use crate::mesh::TriMesh;

/// Parameters of the FFT ocean (module docs), a target to paste onto. Parameters out of
/// range (`n` not a power of two in 4..=1024, `size` not positive, `wind` about zero,
/// `rms_height` negative, `fps` not positive, or any not finite) give a flat grid at z = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ocean {
    /// Grid points per side (a power of two).
    pub n: usize,
    /// Side of the square patch, metres; its corner is at `origin`.
    pub size: f32,
    /// The patch's corner (least x and y) at the mean water level, metres.
    pub origin: Vec3,
    /// Wind velocity, m/s (sets the dominant wavelength `V²/g` and direction).
    pub wind: Vec2,
    /// RMS height of the surface, metres.
    pub rms_height: f32,
    /// Horizontal (choppy) displacement factor λ; 0 gives a pure height field.
    pub choppiness: f32,
    /// Number of frames [`Ocean::sequence`] makes.
    pub frames: usize,
    /// Frames per second: frame t shows time t / fps seconds (must be positive).
    pub fps: f32,
    /// Seed of the SplitMix64 that draws the spectrum.
    pub seed: u64,
}

impl Default for Ocean {
    /// A 2 m patch of gentle swell at the `boat` tank's water level, 128² vertices.
    fn default() -> Self {
        Self {
            n: 128,
            size: 2.0,
            origin: Vec3::new(0.0, 0.0, 0.08),
            wind: Vec2::new(1.5, 0.5),
            rms_height: 0.004,
            choppiness: 0.5,
            frames: 60,
            fps: 30.0,
            seed: 7,
        }
    }
}

type C = (f64, f64);

fn mul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

/// In-place radix-2 FFT of a power-of-two length; `inverse` uses e^{+i}, unnormalised.
pub fn fft(data: &mut [C], inverse: bool) {
    let n = data.len();
    if n < 2 || !n.is_power_of_two() {
        return;
    }
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            data.swap(i, j);
        }
    }
    let sign = if inverse { 1.0 } else { -1.0 };
    let mut len = 2;
    while len <= n {
        let ang = sign * 2.0 * std::f64::consts::PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let w = ((ang * k as f64).cos(), (ang * k as f64).sin());
                let a = data[start + k];
                let b = mul(data[start + k + len / 2], w);
                data[start + k] = (a.0 + b.0, a.1 + b.1);
                data[start + k + len / 2] = (a.0 - b.0, a.1 - b.1);
            }
        }
        len <<= 1;
    }
}

/// Inverse 2-D FFT of an `n × n` row-major array.
fn ifft2(data: &mut [C], n: usize) {
    for row in data.chunks_mut(n) {
        fft(row, true);
    }
    let mut col = vec![(0.0, 0.0); n];
    for i in 0..n {
        for j in 0..n {
            col[j] = data[j * n + i];
        }
        fft(&mut col, true);
        for j in 0..n {
            data[j * n + i] = col[j];
        }
    }
}

impl Ocean {
    fn validate(&self) -> bool {
        self.n.is_power_of_two()
            && (4..=1024).contains(&self.n)
            && self.size.is_finite()
            && self.size > 0.0
            && self.wind.is_finite()
            && self.wind.length() > 1e-3
            && self.rms_height.is_finite()
            && self.rms_height >= 0.0
            && self.choppiness.is_finite()
            && self.fps > 0.0
    }

    /// Wave number of index m (FFT order).
    fn k_of(&self, m: usize) -> f64 {
        let n = self.n as i64;
        let m = m as i64;
        let s = if m < n / 2 { m } else { m - n };
        2.0 * std::f64::consts::PI * s as f64 / self.size as f64
    }

    /// h̃0 over the patch, scaled to the RMS height.
    fn spectrum(&self) -> Vec<C> {
        let n = self.n;
        let g = 9.81f64;
        let v = self.wind.as_dvec2();
        let l = v.length_squared() / g;
        let w = v.normalize();
        let mut rng = SplitMix64(self.seed);
        let mut gauss = || {
            // Box–Muller; 1 − u keeps the logarithm finite.
            let u1 = 1.0 - (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            let r = (-2.0 * u1.ln()).sqrt();
            let a = 2.0 * std::f64::consts::PI * u2;
            (r * a.cos(), r * a.sin())
        };
        let mut h0 = vec![(0.0, 0.0); n * n];
        for j in 0..n {
            for i in 0..n {
                let k = glam::DVec2::new(self.k_of(i), self.k_of(j));
                let kk = k.length();
                let xi = gauss();
                if kk < 1e-9 {
                    continue;
                }
                let align = (k / kk).dot(w);
                // Damp waves against the wind and the shortest ones (Tessendorf's l).
                let small = (l * 1e-3).powi(2);
                let p = (-1.0 / (kk * l).powi(2)).exp() / kk.powi(4)
                    * align.powi(2)
                    * (-kk * kk * small).exp();
                let s = (p / 2.0).sqrt();
                h0[j * n + i] = (xi.0 * s, xi.1 * s);
            }
        }
        // Scale to the RMS height: Σ|h̃(k,0)|² is the mean square height (Parseval).
        let ms: f64 = (0..n * n)
            .map(|idx| {
                let (i, j) = (idx % n, idx / n);
                let m = ((n - j) % n) * n + (n - i) % n;
                let a = h0[idx];
                let b = h0[m];
                let h = (a.0 + b.0, a.1 - b.1);
                h.0 * h.0 + h.1 * h.1
            })
            .sum();
        let scale = if ms > 0.0 {
            self.rms_height as f64 / ms.sqrt()
        } else {
            0.0
        };
        for c in &mut h0 {
            *c = (c.0 * scale, c.1 * scale);
        }
        h0
    }

    /// Frame `t` of the ocean: an `n × n` grid sheet over the patch.
    pub fn frame(&self, t: usize) -> TriMesh {
        let mut mesh = grid_plane(self.n, self.n, self.size, 0.0, 0);
        if !self.validate() {
            return mesh;
        }
        let n = self.n;
        let h0 = self.spectrum();
        let time = t as f64 / self.fps as f64;
        let mut h = vec![(0.0, 0.0); n * n];
        let mut dx = vec![(0.0, 0.0); n * n];
        let mut dy = vec![(0.0, 0.0); n * n];
        for j in 0..n {
            for i in 0..n {
                let idx = j * n + i;
                let m = ((n - j) % n) * n + (n - i) % n;
                let (kx, ky) = (self.k_of(i), self.k_of(j));
                let kk = (kx * kx + ky * ky).sqrt();
                let om = (9.81 * kk).sqrt() * time;
                let e = (om.cos(), om.sin());
                let a = mul(h0[idx], e);
                let b = mul((h0[m].0, -h0[m].1), (e.0, -e.1));
                let ht = (a.0 + b.0, a.1 + b.1);
                h[idx] = ht;
                if kk > 1e-9 {
                    // −i k/|k| h̃
                    dx[idx] = (ht.1 * kx / kk, -ht.0 * kx / kk);
                    dy[idx] = (ht.1 * ky / kk, -ht.0 * ky / kk);
                }
            }
        }
        ifft2(&mut h, n);
        ifft2(&mut dx, n);
        ifft2(&mut dy, n);
        // Grid vertex (i, j) sits at x_i = i·size/(n−1); the field is sampled at i·size/n,
        // which differs by under one cell and keeps the FFT's own grid.
        let lambda = self.choppiness as f64;
        for (idx, p) in mesh.positions.iter_mut().enumerate() {
            *p = Vec3::new(
                p.x + (-lambda * dx[idx].0) as f32,
                p.y + (-lambda * dy[idx].0) as f32,
                h[idx].0 as f32,
            ) + self.origin;
        }
        mesh
    }

    /// Frames 0 to `frames − 1`.
    pub fn sequence(&self) -> Vec<TriMesh> {
        (0..self.frames).map(|t| self.frame(t)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_equals_the_direct_sum() {
        let mut rng = SplitMix64(3);
        let x: Vec<C> = (0..16)
            .map(|_| (rng.next_f32() as f64 - 0.5, rng.next_f32() as f64 - 0.5))
            .collect();
        for inverse in [false, true] {
            let mut y = x.clone();
            fft(&mut y, inverse);
            let s = if inverse { 1.0 } else { -1.0 };
            for (k, yk) in y.iter().enumerate() {
                let mut d = (0.0, 0.0);
                for (j, xj) in x.iter().enumerate() {
                    let a = s * 2.0 * std::f64::consts::PI * (j * k) as f64 / 16.0;
                    let p = mul(*xj, (a.cos(), a.sin()));
                    d = (d.0 + p.0, d.1 + p.1);
                }
                assert!((yk.0 - d.0).abs() < 1e-12 && (yk.1 - d.1).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn heights_are_real_have_the_asked_rms_and_move() {
        let o = Ocean {
            n: 32,
            choppiness: 0.0,
            ..Ocean::default()
        };
        let f0 = o.frame(0);
        let z: Vec<f32> = f0.positions.iter().map(|p| p.z - o.origin.z).collect();
        let rms = (z.iter().map(|z| z * z).sum::<f32>() / z.len() as f32).sqrt();
        assert!(
            (rms - o.rms_height).abs() < 1e-3 * o.rms_height,
            "rms {rms}"
        );
        let mean = z.iter().sum::<f32>() / z.len() as f32;
        assert!(mean.abs() < 1e-6, "mean {mean}");
        let f5 = o.frame(5);
        assert!(f0.positions != f5.positions);
        assert_eq!(f0, o.frame(0), "deterministic");
        assert_eq!(f0.triangles, f5.triangles);
        // Choppiness moves vertices sideways only.
        let c = Ocean {
            choppiness: 1.0,
            ..o
        }
        .frame(0);
        for (a, b) in c.positions.iter().zip(&f0.positions) {
            assert!((a.z - b.z).abs() < 1e-6);
        }
        assert!(c
            .positions
            .iter()
            .zip(&f0.positions)
            .any(|(a, b)| a.x != b.x));
    }
}
