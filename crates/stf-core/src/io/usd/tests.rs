//! Round trips through usd-core's and Blender's files, the writer's format, hostile text.
use super::parse::*;
use super::*;
use crate::mesh::TriMesh;
use crate::synth::icosphere;

fn fixture(name: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/usd")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn stage(name: &str) -> UsdStage {
    UsdStage {
        up_axis: UpAxis::Z,
        meters_per_unit: 1.0,
        time_codes_per_second: 30.0,
        start: 1.0,
        end: 3.0,
        prim_name: name.into(),
    }
}

fn frame(time: f64, m: &TriMesh) -> UsdFrame {
    UsdFrame {
        time,
        positions: m.positions.clone(),
        triangles: m.triangles.clone(),
        normals: None,
        velocities: None,
    }
}

/// Three frames of changing topology; normals on two, velocities on one.
fn sequence() -> Vec<UsdFrame> {
    let mut a = frame(1.0, &icosphere(0.3, 1));
    a.normals = Some(a.positions.iter().map(|p| p.normalize()).collect());
    let mut b = frame(2.0, &icosphere(0.25, 2));
    b.velocities = Some(
        b.positions
            .iter()
            .map(|p| Vec3::new(0.0, 0.0, -p.z))
            .collect(),
    );
    let mut c = frame(3.5, &icosphere(1.0 / 3.0, 0));
    c.normals = Some(c.positions.iter().map(|p| p.normalize()).collect());
    vec![a, b, c]
}

#[test]
fn write_then_parse_round_trips() {
    let frames = sequence();
    let text = write_usda(&frames, &stage("liquid")).unwrap();
    let s = parse_usda(&text).unwrap();
    assert_eq!(s.stage, stage("liquid"));
    assert_eq!(s.prim_path, "/liquid");
    assert!(!s.transformed);
    assert_eq!(s.frames.len(), 3);
    for (r, f) in s.frames.iter().zip(&frames) {
        assert_eq!(r.time, f.time);
        assert_eq!(r.triangles, f.triangles);
        assert_eq!(r.positions.len(), f.positions.len());
        for (a, b) in r.positions.iter().zip(&f.positions) {
            assert!((*a - *b).abs().max_element() <= 1e-6, "{a} {b}");
        }
        assert_eq!(r.normals, f.normals);
        assert_eq!(r.velocities, f.velocities);
        let (m, _) = r.to_mesh().unwrap();
        assert_eq!(m.triangles.len(), f.triangles.len());
    }
    // The layout usd-core reads: interpolation declared before the samples, blocked
    // samples for frames without normals, uniform tokens.
    assert!(
        text.starts_with("#usda 1.0\n(\n    defaultPrim = \"liquid\"\n"),
        "{text}"
    );
    assert!(text.contains(
            "    normal3f[] normals (\n        interpolation = \"vertex\"\n    )\n    normal3f[] normals.timeSamples = {\n"
        ));
    assert!(text.contains("        2: None,\n"));
    assert!(text.contains("    uniform token subdivisionScheme = \"none\"\n"));
    assert!(text.contains("    uniform token orientation = \"rightHanded\"\n"));
    assert!(text.contains("    float3[] extent.timeSamples = {\n"));
    assert!(text.contains("framesPerSecond = 30\n"));
    // Streaming to a writer gives the same bytes.
    let mut streamed = Vec::new();
    write_usda_to(&mut streamed, &frames, &stage("liquid")).unwrap();
    assert_eq!(streamed, text.as_bytes());
}

#[test]
fn numbers_read_back_bit_for_bit() {
    let xs = [
        0.1f32,
        1.0 / 3.0,
        -0.0,
        1e-30,
        f32::MIN_POSITIVE,
        1e-45,
        3.4e38,
        -123456.79,
        1e15,
        0.000123,
    ];
    let positions: Vec<Vec3> = xs.iter().map(|&x| Vec3::new(x, -x, 0.5 * x)).collect();
    let f = UsdFrame {
        time: 0.5,
        triangles: vec![[0, 1, 2]],
        positions: positions.clone(),
        ..Default::default()
    };
    let mut st = stage("x");
    st.start = 0.5;
    st.end = 0.5;
    let text = write_usda(&[f], &st).unwrap();
    let s = parse_usda(&text).unwrap();
    for (a, b) in s.frames[0].positions.iter().zip(&positions) {
        for k in 0..3 {
            assert_eq!(a[k].to_bits(), b[k].to_bits(), "{} vs {}", a[k], b[k]);
        }
    }
    assert_eq!(s.frames[0].time, 0.5);
    assert!(text.contains("1e-30"), "{text}");
}

#[test]
fn the_writer_refuses_what_usda_cannot_say() {
    let good = sequence();
    let st = stage("liquid");
    let mut f = good.clone();
    f[1].positions[5].y = f32::NAN;
    let e = write_usda(&f, &st).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::NonFinite), "{e}");
    assert_eq!((e.frame, e.element), (Some(1), Some(Element::Vertex(5))));
    let mut f = good.clone();
    f[0].normals.as_mut().unwrap()[3] = Vec3::INFINITY;
    assert!(matches!(
        write_usda(&f, &st).unwrap_err().kind,
        ErrorKind::NonFinite
    ));
    let mut f = good.clone();
    f[2].triangles[0][1] = 12;
    let e = write_usda(&f, &st).unwrap_err();
    assert!(
        matches!(e.kind, ErrorKind::IndexOutOfRange { index: 12, .. }),
        "{e}"
    );
    let mut f = good.clone();
    f[2].time = 2.0;
    assert!(write_usda(&f, &st).is_err());
    let mut f = good.clone();
    f[0].velocities = Some(vec![Vec3::ZERO; 2]);
    assert!(write_usda(&f, &st).is_err());
    assert!(write_usda(&good, &stage("has space")).is_err());
    assert!(write_usda(&good, &stage("9lives")).is_err());
    assert!(write_usda(&[], &st).is_err());
    let mut bad = st.clone();
    bad.meters_per_unit = 0.0;
    assert!(write_usda(&good, &bad).is_err());
}

/// (points, triangles) of each frame.
fn counts(s: &UsdMeshSequence) -> Vec<(usize, usize)> {
    s.frames
        .iter()
        .map(|f| (f.positions.len(), f.triangles.len()))
        .collect()
}

#[test]
fn fixtures_from_blender_usd_core_and_by_hand_parse() {
    // Blender 5.0.1's exporter: /root/Liquid/LiquidMesh, default values beside the
    // samples, faceVarying normals (left out), velocities.
    let s = parse_usda(&fixture("blender_export2.usda")).unwrap();
    assert_eq!(s.prim_path, "/root/Liquid/LiquidMesh");
    assert_eq!(s.stage.up_axis, UpAxis::Z);
    assert_eq!(
        (s.stage.meters_per_unit, s.stage.time_codes_per_second),
        (1.0, 24.0)
    );
    assert_eq!((s.stage.start, s.stage.end), (1.0, 3.0));
    assert_eq!(counts(&s), vec![(4, 2), (9, 8), (16, 18)]);
    assert!(s.frames.iter().all(|f| f.normals.is_none()));
    assert_eq!(
        s.frames[2].velocities.as_ref().unwrap()[15],
        Vec3::new(0.0, 0.0, -1.5)
    );
    assert_eq!(s.frames[2].positions[1], Vec3::new(-2.0, -0.16666667, 0.0));
    assert_eq!(s.frames[0].triangles, vec![[2, 1, 0], [1, 2, 3]]);
    for f in &s.frames {
        f.to_mesh().unwrap();
    }
    // usd-core's Python API, Blender's hierarchy.
    let s = parse_usda(&fixture("api_blender_style.usda")).unwrap();
    assert_eq!(s.prim_path, "/root/Liquid/LiquidMesh");
    assert_eq!(counts(&s), vec![(3, 1), (4, 2)]);
    assert_eq!(s.frames[1].normals.as_ref().unwrap().len(), 4);
    assert_eq!(s.frames[1].triangles, vec![[0, 1, 2], [0, 2, 3]]);
    // usd-core, a root mesh; interpolation after the samples; no interpolation at all
    // (normals default to per-vertex).
    for name in [
        "minimal_final.usda",
        "metadata_after_samples.usda",
        "no_interpolation.usda",
    ] {
        let s = parse_usda(&fixture(name)).unwrap();
        assert_eq!(s.prim_path, "/liquid", "{name}");
        assert_eq!(s.stage.prim_name, "liquid");
        assert_eq!(counts(&s), vec![(3, 1), (4, 2)], "{name}");
        assert_eq!(
            s.frames[0].normals.as_deref(),
            Some(&[Vec3::Z; 3][..]),
            "{name}"
        );
        assert_eq!(
            s.frames[0].velocities.as_ref().unwrap()[0],
            Vec3::new(0.0, 0.0, -0.5)
        );
        assert_eq!(
            s.frames.iter().map(|f| f.time).collect::<Vec<_>>(),
            [1.0, 2.0]
        );
    }
    // Houdini style: Y-up, primvars:normals, left-handed faces (reversed on reading).
    let mut s = parse_usda(&fixture("houdini_style.usda")).unwrap();
    assert_eq!(s.stage.up_axis, UpAxis::Y);
    assert_eq!(s.prim_path, "/fluid/mesh_0");
    assert_eq!(counts(&s), vec![(3, 1), (4, 2)]);
    assert_eq!(s.frames[1].triangles, vec![[0, 2, 1], [2, 3, 1]]);
    assert_eq!(s.frames[0].normals.as_ref().unwrap().len(), 3);
    s.to_z_up_meters();
    assert_eq!(s.frames[0].positions[1], Vec3::new(0.0, 0.0, 1.0));
    assert_eq!(
        s.frames[0].velocities.as_ref().unwrap()[0],
        Vec3::new(0.0, 0.0, -1.0)
    );
    assert_eq!(
        s.frames[0].normals.as_ref().unwrap()[0],
        Vec3::new(0.0, -1.0, 0.0)
    );
    assert_eq!(s.stage.up_axis, UpAxis::Z);
}

const VARIETY: &str = r#"#usda 1.0
(
    """A layer with everything a mesh layer may hold. # not a comment"""
    customLayerData = {
        string note = "braces } and ) in a string"
        dictionary nested = { int[] list = [1, 2, 3,] double3 t = (1, 2, 3) }
    }
    prepend subLayers = [ @./other.usda@ (offset = 10; scale = 2) ]
)

# upAxis and metersPerUnit are unauthored: Y and 0.01. Only framesPerSecond: 12.
class "_template" { def Mesh "nope" { point3f[] points = [(9, 9, 9)] } }
over "overridden" { def Mesh "nope" { point3f[] points = [(9, 9, 9)] } }
def Mesh "inactive" ( active = false ) { point3f[] points = [(9, 9, 9)] }

def Xform "world" (
    kind = "assembly"
    prepend references = @./asset.usda@</Asset>
    variants = { string look = "wet" }
    prepend variantSets = "look"
)
{
    double3 xformOp:translate = (0, 1e+1, -0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    rel proxyPrim = </world/proxy>
    variantSet "look" = {
        "wet" { def Mesh "in_variant" { } }
    }
    def Scope "geo"
    {
        custom string note = 'single # quoted'
        def Mesh "liquid" (
            prepend apiSchemas = ["MaterialBindingAPI"]
        )
        {
            int[] faceVertexCounts = [4, 3,]
            int[] faceVertexIndices = [0, 1, 2, 3, 0, 2, 4] # a quad and a triangle
            point3f[] points.timeSamples = {
                -1.5: [(0, 0, 0), (1e0, 0, 0), (1, 1, 0), (0, 1, 0), (5E-1, .5, -0),],
                4: [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0), (nan, inf, -inf)],
            }
            normal3f[] normals = [(0, 0, 1), (0, 0, 1)] (
                interpolation = "uniform"
                customData = { dictionary d = { bool b = 1 } }
            )
            vector3f[] velocities = [(0, 0, -1), (0, 0, -1), (0, 0, -1), (0, 0, -1), (0, 0, -1)]
            float3[] extent.connect = </world/geo/liquid.other>
            uniform token subdivisionScheme = "none"
            rel material:binding = </mat>
            reorder properties = ["points"]
        }
        def Mesh "second" { point3f[] points = [(7, 7, 7)] }
    }
}
"#;

#[test]
fn syntax_variety_parses() {
    let text = VARIETY.replace("# upAxis", "(\n    framesPerSecond = 12\n)\n# upAxis");
    assert!(
        parse_usda(&text).is_err(),
        "a second layer metadata block is not a prim"
    );
    let s = parse_usda(VARIETY).unwrap();
    assert_eq!(s.prim_path, "/world/geo/liquid");
    assert!(s.transformed);
    assert_eq!(s.stage.up_axis, UpAxis::Y);
    assert_eq!(s.stage.meters_per_unit, 0.01);
    assert_eq!(s.stage.time_codes_per_second, 24.0);
    assert_eq!((s.stage.start, s.stage.end), (0.0, 0.0));
    assert_eq!(
        s.frames.iter().map(|f| f.time).collect::<Vec<_>>(),
        [-1.5, 4.0]
    );
    // Topology held from the defaults, the quad fanned.
    for f in &s.frames {
        assert_eq!(f.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 4]]);
        assert!(f.normals.is_none(), "uniform normals are left out");
        assert_eq!(f.velocities.as_ref().unwrap().len(), 5);
    }
    assert_eq!(s.frames[0].positions[4], Vec3::new(0.5, 0.5, 0.0));
    assert!(s.frames[0].positions[4].z.is_sign_negative());
    let p = s.frames[1].positions[4];
    assert!(p.x.is_nan() && p.y == f32::INFINITY && p.z == f32::NEG_INFINITY);
    // Non-finite coordinates are refused when the mesh is built.
    let f = &s.frames[1];
    assert!(f.to_mesh().is_err());
    // Metadata alone: framesPerSecond stands in for timeCodesPerSecond.
    let text = VARIETY.replacen(
            "    prepend subLayers",
            "    framesPerSecond = 12\n    upAxis = \"Z\"\n    metersPerUnit = 1e-3\n    prepend subLayers",
            1,
        );
    let s = parse_usda(&text).unwrap();
    assert_eq!(s.stage.time_codes_per_second, 12.0);
    assert_eq!(
        (s.stage.up_axis, s.stage.meters_per_unit),
        (UpAxis::Z, 1e-3)
    );
}

fn mesh_layer(body: &str) -> String {
    format!("#usda 1.0\ndef Mesh \"m\"\n{{\n{body}\n}}\n")
}

#[test]
fn attributes_are_held_between_their_samples() {
    let text = mesh_layer(
            "int[] faceVertexCounts.timeSamples = { 1: [3], 2: [3, 3], 3: [3] }
             int[] faceVertexIndices.timeSamples = { 1: [0, 1, 2], 2: [0, 1, 2, 0, 2, 3], 3: [1, 2, 3] }
             point3f[] points = [(9, 9, 9)]
             point3f[] points.timeSamples = { 0: [(0,0,0), (1,0,0), (0,1,0), (1,1,1)], 2.5: [(0,0,0), (2,0,0), (0,2,0), (2,2,2)] }
             normal3f[] normals.timeSamples = { 3: [(0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1)] }",
        );
    let s = parse_usda(&text).unwrap();
    let times: Vec<f64> = s.frames.iter().map(|f| f.time).collect();
    assert_eq!(times, [0.0, 1.0, 2.0, 2.5, 3.0]);
    // Time 0 holds the first topology sample backwards; 2 holds the points of 0.
    assert_eq!(s.frames[0].triangles, vec![[0, 1, 2]]);
    assert_eq!(s.frames[2].positions[1], Vec3::X);
    assert_eq!(s.frames[2].triangles.len(), 2);
    assert_eq!(s.frames[3].positions[1], Vec3::new(2.0, 0.0, 0.0));
    assert_eq!(s.frames[4].triangles, vec![[1, 2, 3]]);
    // The only normal sample is held backwards too (USD holds the first sample).
    assert!(s
        .frames
        .iter()
        .all(|f| f.normals.as_ref().is_some_and(|n| n.len() == 4)));
    // Nothing sampled: one frame at the start time.
    let s = parse_usda(&format!(
            "#usda 1.0\n( startTimeCode = 7 )\n{}",
            mesh_layer("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, 1, 2]\npoint3f[] points = [(0,0,0), (1,0,0), (0,1,0)]")
                .trim_start_matches("#usda 1.0\n")
        ))
        .unwrap();
    assert_eq!(s.frames.len(), 1);
    assert_eq!(s.frames[0].time, 7.0);
}

#[test]
fn missing_and_blocked_attributes_are_named() {
    let e = parse_usda(&mesh_layer(
        "int[] faceVertexCounts = [3]\npoint3f[] points = [(0,0,0), (1,0,0), (0,1,0)]",
    ))
    .unwrap_err();
    assert!(e.to_string().contains("'faceVertexIndices'"), "{e}");
    assert_eq!(e.element, Some(Element::Line(2)));
    let e = parse_usda(&mesh_layer(
            "int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, 1, 2]\npoint3f[] points.timeSamples = { 1: [(0,0,0), (1,0,0), (0,1,0)], 2: None }",
        ))
        .unwrap_err();
    assert!(e.to_string().contains("'points' is blocked"), "{e}");
    assert_eq!(e.element, Some(Element::Line(6)));
    assert!(parse_usda("#usda 1.0\ndef Xform \"x\" {}\n").is_err());
}

#[test]
fn hostile_input_is_an_error_with_its_line() {
    // The body starts on line 4.
    let cases: &[(&str, usize)] = &[
            ("int[] faceVertexCounts = [3\nint[] faceVertexIndices = [0, 1, 2]", 5),
            ("int[] faceVertexCounts = [3]]", 4),
            ("custom string s = \"unterminated\n", 4),
            ("int[] faceVertexCounts = [3000000000]", 4),
            ("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, -1, 2]\npoint3f[] points = [(0,0,0)]", 5),
            ("int[] faceVertexCounts = [2]\nint[] faceVertexIndices = [0, 1]\npoint3f[] points = [(0,0,0)]", 4),
            ("int[] faceVertexCounts = [3, 3]\nint[] faceVertexIndices = [0, 1, 2]\npoint3f[] points = [(0,0,0)]", 5),
            ("point3f[] points = [(0, 0)]", 4),
            ("point3f[] points = [(0, 0, zero)]", 4),
            ("float[] points = [1]", 4),
            ("int[] faceVertexCounts = [3] (", 5),
            ("custom double x = $", 4),
            ("double3 x = (1, 2, 3]", 4),
        ];
    for &(body, line) in cases {
        let e = parse_usda(&mesh_layer(body)).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Malformed { .. }), "{body}: {e}");
        assert_eq!(e.element, Some(Element::Line(line)), "{body}: {e}");
        // The layer says the same, on parsing or on reading the frame.
        let l = layer_frames(&mesh_layer(body)).map(|_| ()).unwrap_err();
        assert_eq!(l.element, e.element, "{body}: {l}");
    }
    assert!(parse_usda("").is_err());
    assert!(parse_usda("#sdf 1.0\n").is_err());
    assert!(parse_usda("#usda 1.0\n( metersPerUnit = -1 )\n").is_err());
    // Deep nesting: values and prims, refused without deep recursion.
    let deep = format!(
        "custom double x = {}{}",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    let e = parse_usda(&mesh_layer(&deep)).unwrap_err();
    assert!(e.to_string().contains("nested deeper"), "{e}");
    let prims = format!(
        "#usda 1.0\n{}{}",
        "def \"a\" {\n".repeat(10_000),
        "}\n".repeat(10_000)
    );
    let e = parse_usda(&prims).unwrap_err();
    assert!(e.to_string().contains("nested deeper"), "{e}");
    assert_eq!(e.element, Some(Element::Line(MAX_DEPTH + 2)));
    // Held samples may not blow up: a big default held over many tiny samples.
    let points = format!("point3f[] points = [{}]", "(0,0,0),".repeat(1000));
    let many: String = (0..2000).map(|t| format!("{t}: [0, 1, 2],")).collect();
    let text = mesh_layer(&format!(
            "{points}\nint[] faceVertexCounts = [3]\nint[] faceVertexIndices.timeSamples = {{ {many} }}"
        ));
    assert_eq!(parse_usda(&text).unwrap().frames.len(), 2000);
    let e = parse_bounded(&text, 16 * text.len() as u64).unwrap_err();
    assert!(e.to_string().contains("held samples"), "{e}");
}

#[test]
fn every_prefix_and_garbage_never_panics() {
    let text = write_usda(&sequence()[..1], &stage("liquid")).unwrap();
    let mut ok = 0;
    // Only the final line end may go.
    for len in 0..text.len() - 1 {
        if let Some(prefix) = text.get(..len) {
            ok += parse_usda(prefix).is_ok() as usize;
            ok += layer_frames(prefix).is_ok() as usize;
        }
    }
    assert_eq!(ok, 0, "a cut file parsed");
    for name in ["blender_export2.usda", "houdini_style.usda"] {
        let t = fixture(name);
        for len in (0..t.len()).step_by(7) {
            let _ = parse_usda(&t[..len]);
            let _ = layer_frames(&t[..len]);
        }
    }
    // Bytes shuffled by a fixed generator.
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let alphabet = b"()[]{},=:;<>@\"'#\n -.0123456789eEnaifdefMshpoints.timeSamples";
    for _ in 0..300 {
        let mut s = String::from("#usda 1.0\n");
        for _ in 0..200 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            s.push(alphabet[(x % alphabet.len() as u64) as usize] as char);
        }
        let _ = parse_usda(&s);
        let _ = parse_usda(&VARIETY.replacen("{", &s, 1));
        let _ = layer_frames(&s);
        let _ = layer_frames(&VARIETY.replacen("{", &s, 1));
    }
}

#[test]
fn axis_and_unit_helpers() {
    let v = Vec3::new(1.0, 2.0, 3.0);
    assert_eq!(to_z_up(v, UpAxis::Y), Vec3::new(1.0, -3.0, 2.0));
    assert_eq!(to_z_up(v, UpAxis::Z), v);
    assert_eq!(scale_to_meters(v, 0.01), Vec3::new(0.01, 0.02, 0.03));
    // Y-up centimetres to Z-up metres keeps outward windings outward.
    let m = icosphere(100.0, 1);
    let yup: Vec<Vec3> = m
        .positions
        .iter()
        .map(|p| Vec3::new(p.x, p.z, -p.y))
        .collect();
    let mut s = UsdMeshSequence {
        stage: UsdStage {
            up_axis: UpAxis::Y,
            meters_per_unit: 0.01,
            ..stage("x")
        },
        prim_path: "/x".into(),
        transformed: false,
        frames: vec![UsdFrame {
            positions: yup,
            ..frame(0.0, &m)
        }],
    };
    s.to_z_up_meters();
    for (a, b) in s.frames[0].positions.iter().zip(&m.positions) {
        assert!((*a - *b * 0.01).length() < 1e-6, "{a} {b}");
    }
}

fn fixture_bytes(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/usd")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn binary_usd_is_refused_with_the_way_to_convert_it() {
    // A y-up centimetre stage written by usd-core as .usdc.
    let e = usd_text(fixture_bytes("houdini_style_cm.usdc")).unwrap_err();
    assert!(e.to_string().contains("usdcat"), "{e}");
    assert!(usd_text(fixture("houdini_style.usda").into_bytes()).is_ok());
    assert!(usd_text(vec![0xff, 0xfe]).is_err());
}

/// Every frame of `text` read through [`UsdLayer`], one at a time.
fn layer_frames(text: &str) -> Result<(UsdLayer, Vec<UsdFrame>)> {
    let layer = UsdLayer::parse(text.to_string())?;
    let frames = layer.frames()?;
    Ok((layer, frames))
}

/// The layer's frames are the whole parse's, bit for bit (NaNs included), and so are
/// its stage, path and transform flag.
fn assert_layer_reads_as_parse(name: &str, text: &str) {
    let whole = parse_usda(text).unwrap_or_else(|e| panic!("{name}: {e}"));
    let (layer, frames) = layer_frames(text).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(layer.stage, whole.stage, "{name}");
    assert_eq!(layer.prim_path, whole.prim_path, "{name}");
    assert_eq!(layer.transformed, whole.transformed, "{name}");
    assert_eq!(frames.len(), whole.frames.len(), "{name}");
    for (a, b) in frames.iter().zip(&whole.frames) {
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{name} at {}", b.time);
    }
    // Read back from its file, the text not kept.
    let path = std::env::temp_dir().join(format!("stf-layer-{}-{name}.usda", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let from_file = UsdLayer::parse_file(&path, text.to_string()).unwrap();
    let frames = from_file.frames().unwrap();
    assert_eq!(
        format!("{frames:?}"),
        format!("{:?}", whole.frames),
        "{name} from its file"
    );
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_layer_reads_each_frame_as_the_whole_parse_does() {
    for name in [
        "blender_export2.usda",
        "api_blender_style.usda",
        "minimal_final.usda",
        "metadata_after_samples.usda",
        "no_interpolation.usda",
        "houdini_style.usda",
    ] {
        assert_layer_reads_as_parse(name, &fixture(name));
    }
    assert_layer_reads_as_parse("variety", VARIETY);
    let written = write_usda(&sequence(), &stage("liquid")).unwrap();
    assert_layer_reads_as_parse("written", &written);
    // A byte order mark: spans count from after it. Two are not a header, for both.
    assert_layer_reads_as_parse("bom", &format!("\u{feff}{written}"));
    let twice = format!("\u{feff}\u{feff}{written}");
    assert!(parse_usda(&twice).is_err());
    assert!(UsdLayer::parse(twice.clone()).is_err());
    let path = std::env::temp_dir().join(format!("stf-layer-{}-bom2.usda", std::process::id()));
    assert!(UsdLayer::parse_file(&path, twice).is_err());
    // Held, blocked and default values; arrays with comments, line ends and brackets in
    // comments (found by their brackets), and arrays holding what only the lexer reads
    // (a string: read at once).
    let text = mesh_layer(
        "int[] faceVertexCounts.timeSamples = { 1: [3], 2: [3, 3], 3: [3] }
         int[] faceVertexIndices.timeSamples = { 1: [0, 1, 2], 2: [0, 1, 2,
             0, 2, 3], # a comment with ] and ( in it
             3: [1, 2, 3] }
         point3f[] points = [(9, 9, 9)]
         point3f[] points.timeSamples = { 0: [(0,0,0), (1,0,0), # ]]
             (0,1,0), (1,1,1)], 2.5: [(0,0,0), (2,0,0), (0,2,0), (2,2,2)] }
         normal3f[] normals.timeSamples = { 2: None, 3: [(0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1)] }
         vector3f[] velocities.timeSamples = { 1: [(1e-05, -0, +2.5), (nan, inf, -inf), (1, 1, 1), (0, 0, 0)] }",
    );
    assert_layer_reads_as_parse("held", &text);
    let stringy = text.replace("3: [1, 2, 3] }", "3: [1, 2, \"3\"] }");
    let e = parse_usda(&stringy).unwrap_err();
    let l = UsdLayer::parse(stringy).unwrap_err();
    assert_eq!(l.element, e.element, "{l} / {e}");
}

#[test]
fn a_malformed_array_is_an_error_when_its_frame_is_read_naming_its_line() {
    // The third frame's points hold a pair (line 9): the whole parse refuses the file,
    // the layer reads frames 0 and 1 and refuses frame 2 with the same line.
    let text = mesh_layer(
        "int[] faceVertexCounts = [3]
         int[] faceVertexIndices = [0, 1, 2]
         point3f[] points.timeSamples = {
             1: [(0,0,0), (1,0,0), (0,1,0)],
             2: [(0,0,0), (2,0,0), (0,2,0)],
             3: [(0,0,0), (3,0),
                 (0,3,0)],
         }",
    );
    let e = parse_usda(&text).unwrap_err();
    assert_eq!(e.element, Some(Element::Line(9)), "{e}");
    let layer = UsdLayer::parse(text).unwrap();
    assert_eq!(layer.times(), &[1.0, 2.0, 3.0]);
    assert_eq!(
        layer.frame(1).unwrap().positions[1],
        Vec3::new(2.0, 0.0, 0.0)
    );
    let l = layer.frame(2).unwrap_err();
    assert_eq!((l.element, l.to_string()), (e.element, e.to_string()));
    assert!(layer.frame(3).is_err(), "past the end");
}

/// Time codes become frame numbers: one beyond ±2^40, or a start time code that is not
/// finite, is refused instead of overflowing the numbers later.
#[test]
fn time_codes_beyond_frame_numbers_are_refused() {
    let triangle = "int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, 1, 2]\n";
    let e = parse_usda(&mesh_layer(&format!(
        "{triangle}point3f[] points.timeSamples = {{ 1e19: [(0,0,0), (1,0,0), (0,1,0)] }}"
    )))
    .unwrap_err();
    assert!(e.to_string().contains("time code"), "{e}");
    assert!(UsdLayer::parse(mesh_layer(&format!(
        "{triangle}point3f[] points.timeSamples = {{ -2e12: [(0,0,0), (1,0,0), (0,1,0)] }}"
    )))
    .is_err());
    for start in ["inf", "1e30"] {
        let text = format!(
            "#usda 1.0\n( startTimeCode = {start} )\n{}",
            mesh_layer(&format!(
                "{triangle}point3f[] points = [(0,0,0), (1,0,0), (0,1,0)]"
            ))
            .trim_start_matches("#usda 1.0\n")
        );
        let e = parse_usda(&text).unwrap_err();
        assert!(e.to_string().contains("startTimeCode"), "{start}: {e}");
    }
    // 2^40 itself is a frame number.
    let s = parse_usda(&mesh_layer(&format!(
        "{triangle}point3f[] points.timeSamples = {{ 1099511627776: [(0,0,0), (1,0,0), (0,1,0)] }}"
    )))
    .unwrap();
    assert_eq!(s.frames[0].time, 1099511627776.0);
}

/// Counts, velocities and normals held over many times count in the expansion bound,
/// whatever their lengths (they are cloned per time before being checked).
#[test]
fn held_velocities_count_in_the_expansion_bound() {
    let samples: Vec<String> = (0..2000)
        .map(|t| format!("{t}: [(0,0,0), (1,0,0), (0,1,0)]"))
        .collect();
    let velocities = vec!["(0,0,0)"; 20_000].join(", ");
    let text = mesh_layer(&format!(
        "int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, 1, 2]\n\
         point3f[] points.timeSamples = {{ {} }}\nvector3f[] velocities = [{velocities}]",
        samples.join(", ")
    ));
    // 2000 copies of 240 KB: far more than the layer's size allows (a small budget
    // here, the same rule as parse_usda's).
    let e = super::parse::parse_bounded(&text, 64 << 20).unwrap_err();
    assert!(e.to_string().contains("held samples"), "{e}");
}
