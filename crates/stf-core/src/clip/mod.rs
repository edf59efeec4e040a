//! Feature clips (§5.1, "copy"): a space-time feature made independent of its source.
//!
//! Each frame of a [`FeatureClip`] is either a mesh representation (a closed component
//! becomes its own mesh) or a differential stamp (an open patch: see [`stamp`]). A clip
//! keeps no reference to the source meshes, so it can be saved as a `.stf` file and pasted
//! into another animation. Mixed clips (a drop that becomes a splash) are normal.

pub mod raster;
pub mod stamp;

use serde::{Deserialize, Serialize};

use crate::error::{Element, Error, Result};
use crate::feature::{FrameFeature, SpaceTimeFeature};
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipFrame {
    /// The source frame this was copied from.
    pub source_frame: usize,
    pub rep: FrameRep,
}

/// A copied space-time feature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureClip {
    /// Where it came from (for display only).
    pub source: Text,
    /// L(M) of the source sequence, the scale the clip was extracted at.
    pub source_characteristic_length: f64,
    /// One entry per consecutive source frame.
    pub frames: Vec<ClipFrame>,
}

pub const CLIP_KIND: [u8; 4] = *b"CLIP";
pub const CLIP_VERSION: u32 = 1;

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
    /// Copies a space-time feature; `frame_mesh(t)` yields source frame t.
    pub fn from_feature(
        feature: &SpaceTimeFeature,
        source: &str,
        characteristic_length: f64,
        options: &StampOptions,
        mut frame_mesh: impl FnMut(usize) -> Result<TriMesh>,
    ) -> Result<Self> {
        let mut frames = Vec::with_capacity(feature.len());
        for ff in &feature.frames {
            let mesh = frame_mesh(ff.frame)?;
            frames.push(ClipFrame {
                source_frame: ff.frame,
                rep: frame_rep(&mesh, ff, characteristic_length, options)
                    .map_err(|e| e.with_frame(ff.frame))?,
            });
        }
        Ok(Self {
            source: Text(source.to_string()),
            source_characteristic_length: characteristic_length,
            frames,
        })
    }

    pub fn start(&self) -> usize {
        self.frames.first().map_or(0, |f| f.source_frame)
    }

    /// The clip's reference point: its first frame's centre (a mesh's bounding-box centre,
    /// a stamp's origin). Placements move this point.
    pub fn anchor(&self) -> glam::Vec3 {
        match self.frames.first().map(|f| &f.rep) {
            Some(FrameRep::Mesh(m)) => {
                let b = m.bounding_box();
                0.5 * (b.min + b.max)
            }
            Some(FrameRep::Stamp(s)) => s.origin,
            None => glam::Vec3::ZERO,
        }
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Bounding box of everything the clip places (meshes, and stamps' displaced patches).
    pub fn bounding_box(&self) -> Aabb {
        self.frames.iter().fold(Aabb::EMPTY, |b, f| {
            b.union(match &f.rep {
                FrameRep::Mesh(m) => m.bounding_box(),
                FrameRep::Stamp(s) => s.bounding_box(),
            })
        })
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        format::encode(CLIP_KIND, CLIP_VERSION, self)
    }

    /// Decodes and checks a `.stf` clip.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let c: FeatureClip = format::decode(bytes, CLIP_KIND, CLIP_VERSION)?;
        c.validate()?;
        Ok(c)
    }

    /// Checks what decoding cannot: consecutive frames, valid meshes and stamps.
    pub fn validate(&self) -> Result<()> {
        if self.frames.is_empty() {
            return Err(Error::corrupt("clip has no frames"));
        }
        for (k, f) in self.frames.iter().enumerate() {
            if f.source_frame != self.start() + k {
                return Err(Error::corrupt("clip frames are not consecutive")
                    .with_element(Element::Feature(k)));
            }
            match &f.rep {
                FrameRep::Mesh(m) => m.validate(),
                FrameRep::Stamp(s) => s.validate(),
            }
            .map_err(|e| {
                Error::corrupt(format!("clip frame {k}: {}", e.kind)).with_frame(f.source_frame)
            })?;
        }
        Ok(())
    }
}

fn frame_rep(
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
        Ok(FrameRep::Stamp(Box::new(Stamp::build(&sub, l, options)?)))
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
        match frame_rep(&both, sphere, 3.0, &opts).unwrap() {
            FrameRep::Mesh(s) => {
                assert_eq!(s.vertex_count(), m.vertex_count());
                assert_eq!(s.triangle_count(), m.triangle_count());
            }
            _ => panic!("sphere should be a mesh"),
        }
        assert!(matches!(
            frame_rep(&both, bump, 3.0, &opts).unwrap(),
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
            id: 0,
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
        let clip =
            FeatureClip::from_feature(&feature, "bump", 3.0, &opts, |_| Ok(plane.clone())).unwrap();
        assert_eq!(clip.start(), 4);
        let bytes = clip.to_bytes().unwrap();
        assert_eq!(FeatureClip::from_bytes(&bytes).unwrap(), clip);
        for i in (0..bytes.len()).step_by(7) {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(FeatureClip::from_bytes(&b).is_err(), "flip at {i}");
        }
        for n in (0..bytes.len()).step_by(11) {
            assert!(
                FeatureClip::from_bytes(&bytes[..n]).is_err(),
                "truncated to {n}"
            );
        }
    }
}
