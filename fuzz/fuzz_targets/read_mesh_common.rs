// Shared by the mesh reader targets: whatever parses must be a mesh every later stage
// accepts (the per-frame geometry and one frame's analysis run without a panic).
use std::path::Path;

use stf_core::extract::{analyze_frame, ExtractParams};
use stf_core::io::{parse_mesh, ReadOptions};

pub fn check(data: &[u8], name: &str) {
    for weld in [0.0, 1e-3] {
        let opts = ReadOptions {
            weld_eps: weld,
            up: None,
        };
        if let Ok((mesh, _)) = parse_mesh(data, Path::new(name), &opts) {
            mesh.validate().expect("a parsed mesh is valid");
            if mesh.vertex_count() <= 20_000 {
                let params = ExtractParams {
                    min_vertices: 1,
                    ..ExtractParams::default()
                };
                let _ = analyze_frame(&mesh, 0, &params, &stf_core::Run::default())
                    .expect("a valid mesh analyses");
            }
        }
    }
}
