//! Scans of a whole frame's arrays behind its checks: that its indices are in range, its
//! coordinates finite and its faces of three distinct vertices, and that rows name
//! vertices in range (ARCHITECTURE.md D30).
//!
//! Each is a fold without an early exit, which LLVM makes vectors; the first offending
//! element is looked for only when the fold says there is one. x86-64's baseline (SSE2)
//! has no unsigned maximum of 32-bit lanes, which it then builds of four instructions;
//! where the processor has AVX2 (detected at run time) the same folds run compiled for it,
//! one `vpmaxud` to eight values. Both give the same answer, every fold being exact.

use glam::Vec3;

/// The largest of `xs`, 0 for none.
pub(crate) fn largest(xs: &[u32]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        return unsafe { largest_avx2(xs) };
    }
    largest_as_built(xs)
}

/// The largest `|x|` of the coordinates of `xs` as bits (which order like `|x|`, with the
/// infinities and NaNs above every finite value), 0 for none.
pub(crate) fn largest_magnitude_bits(xs: &[Vec3]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        return unsafe { largest_magnitude_bits_avx2(xs) };
    }
    largest_magnitude_bits_as_built(xs)
}

/// [`largest_magnitude_bits`] of plain values (a stamp's maps, a velocity column).
pub(crate) fn largest_magnitude_bits_f32(xs: &[f32]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        return unsafe { largest_magnitude_bits_f32_avx2(xs) };
    }
    largest_magnitude_bits_f32_as_built(xs)
}

/// Whether a triangle of `triangles` repeats a vertex.
pub(crate) fn any_repeated_vertex(triangles: &[[u32; 3]]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        return unsafe { any_repeated_vertex_avx2(triangles) };
    }
    any_repeated_vertex_as_built(triangles)
}

#[inline(always)]
fn any_repeated_vertex_as_built(triangles: &[[u32; 3]]) -> bool {
    triangles.iter().fold(false, |any, t| {
        any | (t[0] == t[1]) | (t[1] == t[2]) | (t[0] == t[2])
    })
}

/// # Safety
/// The processor has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn any_repeated_vertex_avx2(triangles: &[[u32; 3]]) -> bool {
    any_repeated_vertex_as_built(triangles)
}

#[inline(always)]
fn largest_as_built(xs: &[u32]) -> u32 {
    xs.iter().fold(0, |m, &x| m.max(x))
}

#[inline(always)]
fn largest_magnitude_bits_as_built(xs: &[Vec3]) -> u32 {
    xs.iter()
        .flat_map(|p| p.to_array())
        .fold(0, |m, x| m.max(x.to_bits() & 0x7fff_ffff))
}

#[inline(always)]
fn largest_magnitude_bits_f32_as_built(xs: &[f32]) -> u32 {
    xs.iter().fold(0, |m, x| m.max(x.to_bits() & 0x7fff_ffff))
}

/// # Safety
/// The processor has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn largest_avx2(xs: &[u32]) -> u32 {
    largest_as_built(xs)
}

/// # Safety
/// The processor has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn largest_magnitude_bits_avx2(xs: &[Vec3]) -> u32 {
    largest_magnitude_bits_as_built(xs)
}

/// # Safety
/// The processor has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn largest_magnitude_bits_f32_avx2(xs: &[f32]) -> u32 {
    largest_magnitude_bits_f32_as_built(xs)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both compilations find what a loop finds (the maximum, a repeated vertex), for every
    /// length up to a few vectors (the tails) and the element found at every place.
    #[test]
    fn each_scan_finds_what_a_loop_finds_wherever_it_is() {
        #[cfg(target_arch = "x86_64")]
        if !std::is_x86_feature_detected!("avx2") {
            eprintln!("the scans compiled for AVX2 are not checked: this processor has no AVX2");
        }
        let mut rng = crate::synth::SplitMix64(5);
        for len in 0..70 {
            for at in 0..len.max(1) {
                let mut xs: Vec<u32> = (0..len).map(|_| (rng.next_u64() % 1000) as u32).collect();
                if len > 0 {
                    xs[at] = 0x8000_0000 + len as u32;
                }
                let expect = xs.iter().copied().max().unwrap_or(0);
                assert_eq!(largest(&xs), expect, "{len}, at {at}");
                assert_eq!(largest_as_built(&xs), expect, "{len}, at {at}");
                // Coordinates of either sign, the largest magnitude in any of x, y, z.
                let f = |k: usize| f32::from_bits(xs.get(k).map_or(0, |&x| x ^ 0x8000_0000));
                let ps: Vec<Vec3> = (0..len.div_ceil(3))
                    .map(|i| Vec3::new(f(3 * i), f(3 * i + 1), f(3 * i + 2)))
                    .collect();
                let expect = ps
                    .iter()
                    .flat_map(|p| p.to_array())
                    .map(|x| x.abs().to_bits())
                    .max()
                    .unwrap_or(0);
                assert_eq!(largest_magnitude_bits(&ps), expect, "{len}, at {at}");
                let flat: Vec<f32> = ps.iter().flat_map(|p| p.to_array()).collect();
                assert_eq!(largest_magnitude_bits_f32(&flat), expect, "{len}, at {at}");
                assert_eq!(largest_magnitude_bits_as_built(&ps), expect);
            }
        }
        for len in 0..40 {
            for at in 0..len.max(1) {
                for repeat in 0..4 {
                    let mut ts: Vec<[u32; 3]> = (0..len as u32)
                        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
                        .collect();
                    if len > 0 && repeat < 3 {
                        let t = &mut ts[at];
                        t[repeat] = t[(repeat + 1) % 3];
                    }
                    let expect = ts
                        .iter()
                        .any(|t| t[0] == t[1] || t[1] == t[2] || t[0] == t[2]);
                    assert_eq!(expect, len > 0 && repeat < 3);
                    assert_eq!(any_repeated_vertex(&ts), expect, "{len}, at {at}, {repeat}");
                    assert_eq!(any_repeated_vertex_as_built(&ts), expect);
                }
            }
        }
        let special = [
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for x in special {
            let ps = [Vec3::new(1.0, x, -2.0)];
            let expect = x.abs().to_bits().max(2f32.to_bits());
            assert_eq!(largest_magnitude_bits(&ps), expect, "{x}");
        }
    }
}
