//! Per-component report of one frame: curvature range of each mesh component and how much
//! of it the default detection selects.
//!
//! `cargo run --release --example frame_report -- FRAME.ply [GAMMA]`
#![allow(clippy::unwrap_used, clippy::expect_used)] // an example: failures may panic

use stf::core::detect::{detect, DetectParams, FrameGeometry, Region};
use stf::core::io::{read_mesh, ReadOptions};
use stf::core::segment::frame_features;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: frame_report FRAME [GAMMA]")?;
    let mut params = DetectParams::default();
    if let Some(g) = args.next() {
        params.gamma = g.parse()?;
    }
    let (mesh, _) = read_mesh(path.as_ref(), &ReadOptions::default())?;
    let geo = FrameGeometry::build(&mesh);
    let det = detect(&mesh, &geo, 0, &params, &stf::core::Run::default())?;
    let comps = frame_features(&mesh, &geo, &Region::full(mesh.vertex_count()), 0);
    println!(
        "{} vertices, {} triangles, {} mesh components",
        mesh.vertex_count(),
        mesh.triangle_count(),
        comps.len()
    );
    for c in &comps {
        let (mut lo, mut hi, mut dlo, mut dhi, mut sel) =
            (f32::MAX, f32::MIN, f32::MAX, f32::MIN, 0);
        for &v in &c.vertices {
            let (k, d) = (det.curvature[v as usize], det.diffused[v as usize]);
            lo = lo.min(k);
            hi = hi.max(k);
            dlo = dlo.min(d);
            dhi = dhi.max(d);
            sel += det.region.contains(v as usize) as usize;
        }
        println!(
            "component {:>2}: {:>6} vertices, closed {}, centroid {:.3?}, curvature [{lo:.1}, {hi:.1}], diffused [{dlo:.1}, {dhi:.1}], selected {sel}",
            c.component,
            c.vertices.len(),
            c.closed,
            c.centroid.to_array(),
        );
    }
    Ok(())
}
