//! Software previews: shaded renderings of frames and contact sheets of them, for the
//! README figures, `stf demo` and tests (no GPU needed).
//!
//! A pinhole camera looks at a target; triangles are projected and rasterised with the
//! clip rasteriser ([`crate::clip::raster`], nearest sample wins), smooth-shaded with two
//! directional lights fixed to the camera and two-sided lighting, over a vertical
//! background gradient. Depth is interpolated linearly in screen space (not perspective
//! correct), which is invisible at preview sizes. Deterministic: the same meshes give the
//! same pixels.

use glam::{Mat3, Vec2, Vec3};

use crate::clip::raster::{rasterize, Grid, ProjectedMesh};
use crate::mesh::{measures, Aabb, TriMesh, VertexTriangles};

/// An RGB8 image, row-major from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Three bytes (R, G, B, gamma 2.2) per pixel, `3 × width × height` in all.
    pub rgb: Vec<u8>,
}

impl Image {
    /// A `width × height` image of one colour.
    pub fn filled(width: usize, height: usize, colour: [u8; 3]) -> Self {
        Self {
            width,
            height,
            rgb: colour.repeat(width * height),
        }
    }

    /// The colour of column `x`, row `y` (from the top); panics outside the image.
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let k = 3 * (y * self.width + x);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }

    fn blit(&mut self, src: &Image, x0: usize, y0: usize) {
        for y in 0..src.height.min(self.height.saturating_sub(y0)) {
            let w = src.width.min(self.width.saturating_sub(x0));
            let d = 3 * ((y0 + y) * self.width + x0);
            let s = 3 * y * src.width;
            self.rgb[d..d + 3 * w].copy_from_slice(&src.rgb[s..s + 3 * w]);
        }
    }
}

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// The camera's position.
    pub eye: Vec3,
    /// The point it looks at, drawn at the image centre.
    pub target: Vec3,
    /// The direction that appears upward in the image (need not be unit).
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
}

impl View {
    /// A camera at `azimuth_deg` around z and `elevation_deg` above the horizon that sees
    /// all of `bbox`.
    pub fn framing(bbox: Aabb, azimuth_deg: f32, elevation_deg: f32) -> Self {
        let (lo, hi) = if bbox.min.is_finite() && bbox.max.is_finite() {
            (bbox.min, bbox.max)
        } else {
            (Vec3::ZERO, Vec3::ONE)
        };
        let centre = 0.5 * (lo + hi);
        let radius = (0.5 * (hi - lo).length()).max(1e-6);
        let fov_deg = 30.0f32;
        let distance = radius / (0.5 * fov_deg.to_radians()).sin() * 1.05;
        let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        let dir = Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        Self {
            eye: centre + distance * dir,
            target: centre,
            up: Vec3::Z,
            fov_deg,
        }
    }

    /// Camera axes (right, up, back) as the columns of a rotation.
    fn basis(&self) -> Mat3 {
        let back = (self.eye - self.target).normalize_or(Vec3::Z);
        let right = self.up.cross(back).normalize_or(Vec3::X);
        Mat3::from_cols(right, back.cross(right), back)
    }
}

/// One mesh to draw and its base colour (linear RGB in [0, 1]).
pub struct Layer<'a> {
    /// The mesh, in world coordinates.
    pub mesh: &'a TriMesh,
    /// Base colour, linear RGB in [0, 1].
    pub colour: Vec3,
}

/// Renders the layers through `view` into a `width × height` image.
pub fn render(layers: &[Layer], view: &View, width: usize, height: usize) -> Image {
    let (width, height) = (width.clamp(1, 8192), height.clamp(1, 8192));
    let basis = view.basis();
    let to_cam = basis.transpose();
    let f = 1.0 / (0.5 * view.fov_deg.to_radians()).tan();
    let aspect = width as f32 / height as f32;
    let mut points = Vec::new();
    let mut depth = Vec::new();
    let mut attrs: Vec<[f32; 6]> = Vec::new();
    let mut triangles = Vec::new();
    for layer in layers {
        let m = layer.mesh;
        let base = points.len() as u32;
        let vt = VertexTriangles::build(m);
        let normals = measures::vertex_normals(m, &vt);
        let mut ok = Vec::with_capacity(m.vertex_count());
        for (p, n) in m.positions.iter().zip(&normals) {
            let c = to_cam * (*p - view.eye);
            let in_front = c.z < -1e-4 && c.is_finite();
            ok.push(in_front);
            // Screen: x right in [−aspect, aspect], y up in [−1, 1].
            let s = if in_front {
                Vec2::new(f * c.x / -c.z, f * c.y / -c.z)
            } else {
                Vec2::ZERO
            };
            points.push(s);
            depth.push(c.z); // nearer is greater
            let nc = to_cam * *n;
            attrs.push([
                nc.x,
                nc.y,
                nc.z,
                layer.colour.x,
                layer.colour.y,
                layer.colour.z,
            ]);
        }
        for t in &m.triangles {
            if t.iter().all(|&v| ok[v as usize]) {
                triangles.push(t.map(|v| v + base));
            }
        }
    }
    // The grid's y runs upward; image rows run downward, flipped when writing pixels.
    let grid = Grid {
        min: Vec2::new(-aspect, -1.0),
        max: Vec2::new(aspect, 1.0),
        nx: width,
        ny: height,
    };
    let mesh = ProjectedMesh {
        points: &points,
        depth: &depth,
        attributes: &attrs,
        triangles: &triangles,
    };
    let (texels, covered) = rasterize(&grid, &mesh);
    let key = Vec3::new(-0.4, 0.6, 1.0).normalize();
    let fill = Vec3::new(0.7, -0.2, 0.5).normalize();
    let mut img = Image::filled(width, height, [0, 0, 0]);
    for j in 0..height {
        let row = height - 1 - j;
        for i in 0..width {
            let k = j * width + i;
            let c = if covered[k] {
                let a = texels[k];
                let mut n = Vec3::new(a[0], a[1], a[2]).normalize_or(Vec3::Z);
                if n.z < 0.0 {
                    n = -n; // two-sided
                }
                let albedo = Vec3::new(a[3], a[4], a[5]);
                let light = 0.18 + 0.7 * n.dot(key).max(0.0) + 0.25 * n.dot(fill).max(0.0);
                let spec = n.dot((key + Vec3::Z).normalize()).max(0.0).powi(40) * 0.35;
                albedo * light + Vec3::splat(spec)
            } else {
                let s = j as f32 / height as f32;
                Vec3::new(0.93, 0.94, 0.96).lerp(Vec3::new(0.75, 0.79, 0.85), 1.0 - s)
            };
            let px = 3 * (row * width + i);
            let g = c.clamp(Vec3::ZERO, Vec3::ONE).powf(1.0 / 2.2) * 255.0;
            img.rgb[px] = g.x.round() as u8;
            img.rgb[px + 1] = g.y.round() as u8;
            img.rgb[px + 2] = g.z.round() as u8;
        }
    }
    img
}

/// Tiles images (all of the first one's size) in rows of `columns`, `gap` pixels apart.
pub fn contact_sheet(tiles: &[Image], columns: usize) -> Image {
    let gap = 4;
    let Some(first) = tiles.first() else {
        return Image::filled(1, 1, [255, 255, 255]);
    };
    let columns = columns.clamp(1, tiles.len());
    let rows = tiles.len().div_ceil(columns);
    let (w, h) = (first.width, first.height);
    let mut sheet = Image::filled(
        columns * w + (columns + 1) * gap,
        rows * h + (rows + 1) * gap,
        [255, 255, 255],
    );
    for (k, t) in tiles.iter().enumerate() {
        let (c, r) = (k % columns, k / columns);
        sheet.blit(t, gap + c * (w + gap), gap + r * (h + gap));
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;

    #[test]
    fn a_sphere_renders_as_a_centred_disc() {
        let ball = icosphere(1.0, 3);
        let view = View::framing(ball.bounding_box(), 30.0, 20.0);
        let img = render(
            &[Layer {
                mesh: &ball,
                colour: Vec3::new(0.2, 0.4, 0.9),
            }],
            &view,
            64,
            64,
        );
        let bg = img.pixel(0, 0);
        let centre = img.pixel(32, 32);
        assert_ne!(bg, centre);
        assert!(centre[2] > centre[0], "blue ball: {centre:?}");
        // Symmetric silhouette: the covered pixels' centroid is the image centre.
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for y in 0..64 {
            for x in 0..64 {
                let p = img.pixel(x, y);
                let b = img.pixel(0, y);
                if p != b {
                    sx += x as f32 + 0.5;
                    sy += y as f32 + 0.5;
                    n += 1.0;
                }
            }
        }
        assert!((sx / n - 32.0).abs() < 1.0 && (sy / n - 32.0).abs() < 1.0);
        // A sphere of radius r seen from d covers a disc of angular radius asin(r/d).
        let d = (view.eye - view.target).length();
        let r_px = (1.0f32 / d).asin().tan() / (0.5 * view.fov_deg.to_radians()).tan() * 32.0;
        let expect = std::f32::consts::PI * r_px * r_px;
        assert!(
            (n - expect).abs() < 0.05 * expect,
            "{n} pixels, expected {expect}"
        );
        assert_eq!(
            img,
            render(
                &[Layer {
                    mesh: &ball,
                    colour: Vec3::new(0.2, 0.4, 0.9)
                }],
                &view,
                64,
                64
            )
        );
    }

    #[test]
    fn contact_sheet_places_tiles() {
        let a = Image::filled(3, 2, [10, 20, 30]);
        let s = contact_sheet(&[a.clone(), a.clone(), a], 2);
        assert_eq!((s.width, s.height), (2 * 3 + 3 * 4, 2 * 2 + 3 * 4));
        assert_eq!(s.pixel(4, 4), [10, 20, 30]);
        assert_eq!(s.pixel(0, 0), [255, 255, 255]);
        assert_eq!(s.pixel(4 + 3 + 4, 4 + 2 + 4), [255, 255, 255]); // no fourth tile
    }
}
