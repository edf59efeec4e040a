//! Image outputs: previews as PNG (image crate) and stamp maps as OpenEXR (exr crate).
//!
//! A stamp's EXR holds one layer named `stamp` of `nx × ny` 32-bit float pixels, row 0 at
//! v = extent_min.y (so the image is the stamp seen from above, flipped vertically in most
//! viewers), with channels `disp.u`, `disp.v`, `disp.n` (τ_d, metres, in the stamp frame),
//! `normal.u`, `normal.v`, `normal.n` (τ_n), `height` (S' above the stamp plane) and
//! `coverage` (1 where S' covered the texel, else 0; other channels are 0 there). Both are
//! written atomically ([`super::write_atomic`]).

use std::io::Cursor;
use std::path::Path;

use crate::clip::Stamp;
use crate::error::{Error, ErrorKind, Result};
use crate::preview::Image;

/// Encodes an image as PNG.
pub fn encode_png(img: &Image) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    image::write_buffer_with_format(
        &mut Cursor::new(&mut out),
        &img.rgb,
        img.width as u32,
        img.height as u32,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid_parameter(format!("cannot encode PNG: {e}")))?;
    Ok(out)
}

/// Writes an image to `path` as PNG ([`encode_png`]), atomically
/// ([`super::write_atomic`]): a failed write leaves `path` as it was.
pub fn write_png(path: &Path, img: &Image) -> Result<()> {
    super::write_atomic(path, &encode_png(img)?)
}

/// The channel names of a stamp EXR, in the order [`stamp_channels`] gives them.
pub const STAMP_CHANNELS: [&str; 8] = [
    "disp.u", "disp.v", "disp.n", "normal.u", "normal.v", "normal.n", "height", "coverage",
];

/// The stamp's maps as eight planes of `nx × ny` values.
pub fn stamp_channels(s: &Stamp) -> [Vec<f32>; 8] {
    let n = s.nx as usize * s.ny as usize;
    let mut ch: [Vec<f32>; 8] = Default::default();
    for c in &mut ch {
        c.reserve(n);
    }
    for k in 0..n {
        let d = s.displacement[k];
        let m = s.normal_map[k];
        let vals = [
            d[0],
            d[1],
            d[2],
            m[0],
            m[1],
            m[2],
            s.height[k],
            if s.coverage[k] { 1.0 } else { 0.0 },
        ];
        for (c, v) in ch.iter_mut().zip(vals) {
            c.push(v);
        }
    }
    ch
}

/// Encodes a stamp's maps as OpenEXR.
pub fn encode_stamp_exr(s: &Stamp) -> Result<Vec<u8>> {
    use exr::prelude::{
        AnyChannel, AnyChannels, Encoding, FlatSamples, Layer, LayerAttributes, SmallVec,
        WritableImage,
    };
    let channels: Vec<AnyChannel<FlatSamples>> = STAMP_CHANNELS
        .iter()
        .zip(stamp_channels(s))
        .map(|(name, v)| AnyChannel::new(*name, FlatSamples::F32(v)))
        .collect();
    let layer = Layer::new(
        (s.nx as usize, s.ny as usize),
        LayerAttributes::named("stamp"),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    let mut out = Vec::new();
    exr::prelude::Image::from_layer(layer)
        .write()
        .to_buffered(Cursor::new(&mut out))
        .map_err(|e| Error::invalid_parameter(format!("cannot encode EXR: {e}")))?;
    Ok(out)
}

/// Writes a stamp's maps to `path` as OpenEXR ([`encode_stamp_exr`], layout in the module
/// docs), atomically ([`super::write_atomic`]).
pub fn write_stamp_exr(path: &Path, s: &Stamp) -> Result<()> {
    super::write_atomic(path, &encode_stamp_exr(s)?)
}

/// The first layer of an EXR file as float planes.
#[derive(Debug, Clone, PartialEq)]
pub struct ExrLayer {
    /// Pixels per row (the layer's x resolution; a stamp's `nx`).
    pub width: usize,
    /// Number of rows (the layer's y resolution; a stamp's `ny`).
    pub height: usize,
    /// (name, row-major values).
    pub channels: Vec<(String, Vec<f32>)>,
}

/// Reads the channels of the first layer of an EXR file.
pub fn read_exr_channels(bytes: &[u8]) -> Result<ExrLayer> {
    use exr::prelude::{read, FlatSamples, ReadChannels, ReadLayers};
    let bad = |e: exr::error::Error| {
        Error::new(ErrorKind::Malformed {
            format: "EXR",
            detail: e.to_string(),
        })
    };
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(bad)?;
    let layer = img.layer_data.first().ok_or_else(|| {
        Error::new(ErrorKind::Malformed {
            format: "EXR",
            detail: "no layer".into(),
        })
    })?;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| {
            let v: Vec<f32> = match &c.sample_data {
                FlatSamples::F32(v) => v.clone(),
                FlatSamples::F16(v) => v.iter().map(|x| x.to_f32()).collect(),
                FlatSamples::U32(v) => v.iter().map(|&x| x as f32).collect(),
            };
            (c.name.to_string(), v)
        })
        .collect();
    Ok(ExrLayer {
        width: layer.size.0,
        height: layer.size.1,
        channels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clip::{sub_mesh, StampOptions};
    use crate::synth::grid_plane;
    use glam::Vec3;

    #[test]
    fn stamp_exr_round_trips_every_channel_exactly() {
        let mut m = grid_plane(21, 21, 1.0, 0.0, 0);
        for p in &mut m.positions {
            p.z = 0.05 * (-(*p - Vec3::new(0.5, 0.5, 0.0)).length_squared() / 0.02).exp();
        }
        let keep: Vec<u32> = (0..m.vertex_count() as u32)
            .filter(|&v| (m.positions[v as usize] - Vec3::new(0.5, 0.5, 0.0)).length() < 0.3)
            .collect();
        let (s, _) = sub_mesh(&m, &keep);
        let stamp = Stamp::build(
            &s,
            1.0,
            &StampOptions::default(),
            &crate::kernels::CpuKernels,
        )
        .unwrap();
        let bytes = encode_stamp_exr(&stamp).unwrap();
        let layer = read_exr_channels(&bytes).unwrap();
        assert_eq!(
            (layer.width, layer.height),
            (stamp.nx as usize, stamp.ny as usize)
        );
        let ch = layer.channels;
        let want = stamp_channels(&stamp);
        for (name, plane) in STAMP_CHANNELS.iter().zip(&want) {
            let got = &ch.iter().find(|(n, _)| n == name).unwrap().1;
            assert_eq!(got, plane, "channel {name}");
        }
        assert!(read_exr_channels(&bytes[..bytes.len() / 2]).is_err());
        assert_eq!(bytes, encode_stamp_exr(&stamp).unwrap(), "deterministic");
    }

    #[test]
    fn png_decodes_to_the_same_pixels() {
        let mut img = Image::filled(5, 3, [1, 2, 3]);
        img.rgb[3 * 7] = 200;
        let png = encode_png(&img).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(back.as_raw(), &img.rgb);
    }
}
