//! Feature clips (§5.1, "copy"): a space-time feature made independent of its source.
//!
//! Each frame of a [`FeatureClip`] is either a mesh representation (a closed component
//! becomes its own mesh) or a differential stamp (an open patch: see [`stamp`]). A clip
//! keeps no reference to the source meshes, so it can be saved as a `.stf` file and pasted
//! into another animation. Mixed clips (a drop that becomes a splash) are normal.

pub mod membrane;
pub mod raster;
pub mod stamp;

use serde::{Deserialize, Serialize};

use crate::error::{Element, Error, Result};
use crate::feature::{FeatureId, FrameFeature, SpaceTimeFeature};
use crate::format::{self, Text};
use crate::mesh::{Aabb, TriMesh};

pub use stamp::{Stamp, StampOptions};

/// How one frame of a clip is represented.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FrameRep {
    /// A closed component, copied as a mesh.
    Mesh(TriMesh),
    /// An open patch, as displacement and normal maps over a local frame.
    Stamp(Box<Stamp>),
}

/// Which of a clip's features a part is: an index into [`FeatureClip::features`] (not a
/// source [`FeatureId`]).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct ClipFeatureIndex(pub u32);

impl ClipFeatureIndex {
    /// The index into [`FeatureClip::features`].
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// One feature's representation in one clip frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipPart {
    /// Which of the clip's features this is; parts of the same feature in consecutive
    /// frames are the same thing over time.
    pub feature: ClipFeatureIndex,
    /// Its representation in this frame: a mesh or a stamp (§5.1).
    pub rep: FrameRep,
}

/// One frame of a clip: the parts of its features copied from one source frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipFrame {
    /// The source frame this was copied from.
    pub source_frame: usize,
    /// The clip's features present in this frame (none where a group has a gap).
    pub parts: Vec<ClipPart>,
}

impl ClipFrame {
    /// The part of clip feature `feature`, if present in this frame.
    pub fn part(&self, feature: ClipFeatureIndex) -> Option<&FrameRep> {
        self.parts
            .iter()
            .find(|p| p.feature == feature)
            .map(|p| &p.rep)
    }
}

/// A copied space-time feature, or a group of them copied together (the crown of a splash
/// with its droplets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureClip {
    /// Where it came from (for display only).
    pub source: Text,
    /// L(M) of the source sequence, the scale the clip was extracted at.
    pub source_characteristic_length: f64,
    /// The source feature ids, one per clip feature (for display only).
    pub features: Vec<FeatureId>,
    /// One entry per consecutive source frame.
    pub frames: Vec<ClipFrame>,
}

/// The container kind of a `.stf` clip file (see [`crate::format`]).
pub const CLIP_KIND: [u8; 4] = *b"CLIP";
/// Version 2 holds several parts per frame; version 1 files (one part) still decode.
pub const CLIP_VERSION: u32 = 2;

/// Version 1 of the body: one feature, one representation per frame.
#[derive(Deserialize)]
struct FeatureClipV1 {
    source: Text,
    source_characteristic_length: f64,
    frames: Vec<ClipFrameV1>,
}

#[derive(Deserialize)]
struct ClipFrameV1 {
    source_frame: usize,
    rep: FrameRepV1,
}

#[derive(Deserialize)]
enum FrameRepV1 {
    Mesh(TriMesh),
    Stamp(Box<stamp::StampV1>),
}

impl From<FrameRepV1> for FrameRep {
    fn from(r: FrameRepV1) -> Self {
        match r {
            FrameRepV1::Mesh(m) => FrameRep::Mesh(m),
            FrameRepV1::Stamp(s) => FrameRep::Stamp(Box::new(Stamp::from(*s))),
        }
    }
}

/// The part of `mesh` spanned by a frame feature: the triangles whose three vertices lie in
/// it, with vertices renumbered in ascending source order. Returns the sub-mesh and, for
/// each of its vertices, the source vertex index.
pub fn sub_mesh(mesh: &TriMesh, vertices: &[u32]) -> (TriMesh, Vec<u32>) {
    let mut local = vec![u32::MAX; mesh.vertex_count()];
    let mut kept = Vec::with_capacity(vertices.len());
    for &v in vertices {
        if (v as usize) < local.len() && local[v as usize] == u32::MAX {
            local[v as usize] = kept.len() as u32;
            kept.push(v);
        }
    }
    let triangles = mesh
        .triangles
        .iter()
        .filter_map(|t| {
            let m = t.map(|v| local[v as usize]);
            (m.iter().all(|&x| x != u32::MAX)).then_some(m)
        })
        .collect();
    let positions = kept.iter().map(|&v| mesh.positions[v as usize]).collect();
    (
        TriMesh {
            positions,
            triangles,
        },
        kept,
    )
}

impl FeatureClip {
    /// Copies a group of space-time features (§6 copy) as one clip spanning the union of
    /// their frame ranges (one feature is a group of one): each frame feature becomes a
    /// mesh when closed and a stamp otherwise (§5.1), the stamps rasterised by `kernels`.
    /// `frame_mesh(t)` yields source frame t; each is read once.
    ///
    /// ```
    /// use stf_core::clip::{FeatureClip, FrameRep, StampOptions};
    /// use stf_core::extract::FrameSource;
    /// use stf_core::synth::{demo_drop_sequence, DemoDrop};
    /// use stf_core::{extract, CpuKernels, ExtractParams, Run};
    ///
    /// let frames = demo_drop_sequence(&DemoDrop { frames: 10, cell: 0.025, ..DemoDrop::default() });
    /// let set = extract(&frames, "demo", &ExtractParams::default(), &Run::default())?;
    /// // The splash in the pool: open patches of the surface, so stamps.
    /// let splash = set.features.iter().find(|f| f.frames.iter().all(|ff| !ff.closed)).unwrap();
    /// let clip = FeatureClip::from_features(
    ///     &[splash],
    ///     "demo",
    ///     set.characteristic_length,
    ///     &StampOptions::default(),
    ///     &CpuKernels,
    ///     |t| frames.load(t).map(|(m, _)| m),
    /// )?;
    /// assert_eq!(clip.len(), splash.end() - splash.start() + 1);
    /// assert!(clip.parts().all(|(_, p)| matches!(p.rep, FrameRep::Stamp(_))));
    /// # Ok::<(), stf_core::Error>(())
    /// ```
    pub fn from_features(
        features: &[&SpaceTimeFeature],
        source: &str,
        characteristic_length: f64,
        options: &StampOptions,
        kernels: &dyn crate::kernels::Kernels,
        mut frame_mesh: impl FnMut(usize) -> Result<TriMesh>,
    ) -> Result<Self> {
        let nonempty = features.iter().filter(|f| !f.frames.is_empty());
        let start = nonempty.clone().map(|f| f.start()).min();
        let end = nonempty.map(|f| f.end()).max();
        let (Some(start), Some(end)) = (start, end) else {
            return Err(Error::new(crate::error::ErrorKind::Empty(
                "no feature frames to copy",
            )));
        };
        let mut frames = Vec::with_capacity(end - start + 1);
        for t in start..=end {
            let present: Vec<(u32, &FrameFeature)> = features
                .iter()
                .enumerate()
                .filter_map(|(i, f)| f.at(t).map(|ff| (i as u32, ff)))
                .collect();
            let mut parts = Vec::with_capacity(present.len());
            if !present.is_empty() {
                let mesh = frame_mesh(t)?;
                for (i, ff) in present {
                    parts.push(ClipPart {
                        feature: ClipFeatureIndex(i),
                        rep: frame_rep(kernels, &mesh, ff, characteristic_length, options)
                            .map_err(|e| e.with_frame(t as i64))?,
                    });
                }
            }
            frames.push(ClipFrame {
                source_frame: t,
                parts,
            });
        }
        Ok(Self {
            source: Text(source.to_string()),
            source_characteristic_length: characteristic_length,
            features: features.iter().map(|f| f.id).collect(),
            frames,
        })
    }

    /// The source frame of the clip's first frame, `t^s`; 0 for an empty clip.
    pub fn start(&self) -> usize {
        self.frames.first().map_or(0, |f| f.source_frame)
    }

    /// The clip's reference point: the centre of its first frame's parts (a mesh's
    /// bounding box, a stamp's origin). Placements move this point.
    pub fn anchor(&self) -> glam::Vec3 {
        let first = self.frames.iter().find(|f| !f.parts.is_empty());
        let b = first.map_or(Aabb::EMPTY, |f| {
            f.parts.iter().fold(Aabb::EMPTY, |b, p| {
                b.union(match &p.rep {
                    FrameRep::Mesh(m) => m.bounding_box(),
                    FrameRep::Stamp(s) => Aabb {
                        min: s.origin,
                        max: s.origin,
                    },
                })
            })
        });
        if b.min.is_finite() && b.max.is_finite() {
            0.5 * (b.min + b.max)
        } else {
            glam::Vec3::ZERO
        }
    }

    /// The clip's base on its source surface, for placing it on a target surface: its first
    /// stamp (in clip time), whose origin lands on the surface and whose normal turns to the
    /// surface's normal. `None` for a clip of meshes only (droplets have no surface).
    pub fn base(&self) -> Option<&Stamp> {
        self.parts().find_map(|(_, p)| match &p.rep {
            FrameRep::Stamp(s) => Some(s.as_ref()),
            FrameRep::Mesh(_) => None,
        })
    }

    /// The number of clip frames, `t^e − t^s + 1`.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// The clip's features, by index.
    pub fn feature_indices(&self) -> impl Iterator<Item = ClipFeatureIndex> {
        (0..self.features.len() as u32).map(ClipFeatureIndex)
    }

    /// Whether the clip has no frame (never true of a clip that validates).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Every part of every frame.
    pub fn parts(&self) -> impl Iterator<Item = (&ClipFrame, &ClipPart)> {
        self.frames
            .iter()
            .flat_map(|f| f.parts.iter().map(move |p| (f, p)))
    }

    /// Bounding box of everything the clip places (meshes, and stamps' displaced patches).
    pub fn bounding_box(&self) -> Aabb {
        self.parts().fold(Aabb::EMPTY, |b, (_, p)| {
            b.union(match &p.rep {
                FrameRep::Mesh(m) => m.bounding_box(),
                FrameRep::Stamp(s) => s.bounding_box(),
            })
        })
    }

    /// Encodes the clip as a `.stf` file (version [`CLIP_VERSION`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        format::encode(CLIP_KIND, CLIP_VERSION, self)
    }

    /// Reads a `.stf` file (a regular file of at most
    /// [`crate::io::file::MAX_CLIP_BYTES`]); errors name it.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        crate::io::file::read_decoded(path, "the clip file", Self::from_bytes)
    }

    /// Decodes and checks a `.stf` clip (version 2, or version 1 converted).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let c: FeatureClip = if format::version_of(bytes) == Some(1) {
            let v1: FeatureClipV1 = format::decode(bytes, CLIP_KIND, 1)?;
            FeatureClip {
                source: v1.source,
                source_characteristic_length: v1.source_characteristic_length,
                features: vec![FeatureId(0)],
                frames: v1
                    .frames
                    .into_iter()
                    .map(|f| ClipFrame {
                        source_frame: f.source_frame,
                        parts: vec![ClipPart {
                            feature: ClipFeatureIndex(0),
                            rep: f.rep.into(),
                        }],
                    })
                    .collect(),
            }
        } else {
            format::decode(bytes, CLIP_KIND, CLIP_VERSION)?
        };
        c.validate()?;
        Ok(c)
    }

    /// Checks what decoding cannot: consecutive frames, feature indices in range, at most
    /// one part per feature and frame, valid meshes and stamps.
    pub fn validate(&self) -> Result<()> {
        if self.frames.is_empty() {
            return Err(Error::corrupt("clip has no frames"));
        }
        if !self.characteristic_length_ok() {
            return Err(Error::corrupt(format!(
                "characteristic length {} is not a positive number",
                self.source_characteristic_length
            )));
        }
        let n = self.features.len();
        for (k, f) in self.frames.iter().enumerate() {
            if Some(f.source_frame) != self.start().checked_add(k) {
                return Err(Error::corrupt("clip frames are not consecutive")
                    .with_element(Element::Feature(k)));
            }
            for (j, p) in f.parts.iter().enumerate() {
                if p.feature.index() >= n || f.parts[..j].iter().any(|q| q.feature == p.feature) {
                    return Err(Error::corrupt(format!(
                        "clip frame {k}: part {j} names feature {} (the clip has {n}, each at most once per frame)",
                        p.feature.0
                    ))
                    .with_frame(f.source_frame as i64));
                }
                match &p.rep {
                    FrameRep::Mesh(m) => m.validate(),
                    FrameRep::Stamp(s) => s.validate(),
                }
                .map_err(|e| {
                    Error::corrupt(format!("clip frame {k}, part {j}: {}", e.kind))
                        .with_frame(f.source_frame as i64)
                })?;
            }
        }
        Ok(())
    }

    fn characteristic_length_ok(&self) -> bool {
        self.source_characteristic_length.is_finite() && self.source_characteristic_length > 0.0
    }
}

fn frame_rep(
    kernels: &dyn crate::kernels::Kernels,
    mesh: &TriMesh,
    ff: &FrameFeature,
    l: f64,
    options: &StampOptions,
) -> Result<FrameRep> {
    let (sub, _) = sub_mesh(mesh, &ff.vertices);
    if sub.triangles.is_empty() {
        return Err(Error::new(crate::error::ErrorKind::Empty(
            "the frame feature spans no whole triangle",
        )));
    }
    if ff.closed {
        Ok(FrameRep::Mesh(sub))
    } else {
        Ok(FrameRep::Stamp(Box::new(Stamp::build(
            &sub, l, options, kernels,
        )?)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::Region;
    use crate::laplacian::FrameGeometry;
    use crate::segment::frame_features;
    use crate::synth::{grid_plane, icosphere};
    use glam::Vec3;

    fn bump_plane() -> TriMesh {
        let mut m = grid_plane(41, 41, 2.0, 0.0, 0);
        for p in &mut m.positions {
            let r2 = (*p - Vec3::new(1.0, 1.0, 0.0)).length_squared();
            p.z = 0.2 * (-r2 / 0.05).exp();
        }
        m
    }

    #[test]
    fn closed_component_becomes_a_mesh_and_a_patch_a_stamp() {
        let mut m = icosphere(0.2, 2);
        for p in &mut m.positions {
            *p += Vec3::new(1.0, 1.0, 1.0);
        }
        let plane = bump_plane();
        let mut both = plane.clone();
        both.append(&m);
        let g = FrameGeometry::build(&both);
        let region = Region::from_mask(
            both.positions
                .iter()
                .map(|p| p.z > 0.01 && (p.x - 1.0).abs() < 0.6 && (p.y - 1.0).abs() < 0.6)
                .collect(),
        );
        let feats = frame_features(&both, &g, &region, 0);
        assert_eq!(feats.len(), 2);
        let sphere = feats.iter().find(|f| f.closed).unwrap();
        let bump = feats.iter().find(|f| !f.closed).unwrap();
        let opts = StampOptions::default();
        match frame_rep(&crate::kernels::CpuKernels, &both, sphere, 3.0, &opts).unwrap() {
            FrameRep::Mesh(s) => {
                assert_eq!(s.vertex_count(), m.vertex_count());
                assert_eq!(s.triangle_count(), m.triangle_count());
            }
            _ => panic!("sphere should be a mesh"),
        }
        assert!(matches!(
            frame_rep(&crate::kernels::CpuKernels, &both, bump, 3.0, &opts).unwrap(),
            FrameRep::Stamp(_)
        ));
    }

    #[test]
    fn clip_file_round_trip_and_every_flip_is_an_error() {
        let plane = bump_plane();
        let verts: Vec<u32> = (0..plane.vertex_count() as u32)
            .filter(|&v| {
                let p = plane.positions[v as usize];
                (p.x - 1.0).abs() < 0.3 && (p.y - 1.0).abs() < 0.3
            })
            .collect();
        let feature = SpaceTimeFeature {
            id: crate::feature::FeatureId(0),
            frames: (0..2)
                .map(|t| FrameFeature {
                    frame: 4 + t,
                    component: 0,
                    vertices: verts.clone(),
                    centroid: glam::DVec3::new(1.0, 1.0, 0.1),
                    area: 0.36,
                    volume: None,
                    closed: false,
                })
                .collect(),
        };
        let opts = StampOptions {
            max_resolution: 24,
            ..Default::default()
        };
        let clip = FeatureClip::from_features(
            &[&feature],
            "bump",
            3.0,
            &opts,
            &crate::kernels::CpuKernels,
            |_| Ok(plane.clone()),
        )
        .unwrap();
        assert_eq!(clip.start(), 4);
        let bytes = clip.to_bytes().unwrap();
        assert_eq!(FeatureClip::from_bytes(&bytes).unwrap(), clip);
        // Every single-byte change (each bit of every byte) and every truncation.
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                assert!(
                    FeatureClip::from_bytes(&b).is_err(),
                    "flip byte {i} bit {bit}"
                );
            }
        }
        // Behind a valid checksum (a hostile file, not a damaged one): every byte of the
        // body changed and every body truncation decodes to an error or a valid clip,
        // never a panic or an unbounded allocation.
        let body = &bytes[format::HEADER_LEN..];
        let mut accepted = 0;
        for i in 0..body.len() {
            let mut b = body.to_vec();
            b[i] ^= 0xFF;
            let file = format::encode_container(CLIP_KIND, CLIP_VERSION, &b);
            if let Ok(c) = FeatureClip::from_bytes(&file) {
                c.validate().unwrap();
                accepted += 1;
            }
        }
        for n in 0..body.len() {
            let file = format::encode_container(CLIP_KIND, CLIP_VERSION, &body[..n]);
            assert!(FeatureClip::from_bytes(&file).is_err(), "body cut to {n}");
        }
        // Float payload bytes may change to other valid values; structure bytes may not.
        assert!(
            accepted < body.len(),
            "{accepted} of {} accepted",
            body.len()
        );
        for n in 0..bytes.len() {
            assert!(
                FeatureClip::from_bytes(&bytes[..n]).is_err(),
                "truncated to {n}"
            );
        }
    }
}
