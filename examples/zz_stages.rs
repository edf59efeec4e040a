use stf::core::detect::*;
use stf::core::io::*;
#[inline(never)]
fn s_read(p: &str) -> stf::core::TriMesh {
    let b = std::fs::read(p).unwrap();
    parse_mesh(&b, p.as_ref(), &ReadOptions::default())
        .unwrap()
        .0
}
#[inline(never)]
fn s_geo(m: &stf::core::TriMesh) -> FrameGeometry {
    FrameGeometry::build(m)
}
#[inline(never)]
fn s_curv(m: &stf::core::TriMesh, g: &FrameGeometry) -> Vec<f32> {
    signed_curvature(m, &g.laplacian, &g.normals)
}
#[inline(never)]
fn s_diff(g: &FrameGeometry, c: &[f32]) -> Vec<f32> {
    diffuse_curvature(&g.laplacian, c, 10, 1.0)
}
#[inline(never)]
fn s_morph(g: &FrameGeometry, d: &[f32]) -> Region {
    MorphOp::Close(2).apply(
        &g.laplacian.adjacency,
        &threshold(d, 12.0, ThresholdMode::Signed),
    )
}
#[inline(never)]
fn s_seg(m: &stf::core::TriMesh, g: &FrameGeometry, r: &Region) -> usize {
    stf::core::segment::frame_features(m, g, r, 0).len()
}
fn main() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build()
        .unwrap();
    pool.install(|| {
        let p = std::env::args().nth(1).unwrap();
        let m = s_read(&p);
        let g = s_geo(&m);
        let c = s_curv(&m, &g);
        let d = s_diff(&g, &c);
        let r = s_morph(&g, &d);
        println!("{}", s_seg(&m, &g, &r));
    });
}
