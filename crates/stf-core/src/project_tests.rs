//! Tests of `project`: documents, validation and preparation.
use super::*;

#[test]
fn minimal_and_full_documents_parse_and_round_trip() {
    let p =
        Project::from_json(r#"{"version": 1, "target": {"path": "t"}, "operations": []}"#).unwrap();
    assert_eq!(p.extract, ExtractParams::default());
    let full = r#"{
      "version": 1,
      "target": { "path": "plane.ply", "repeat": 10 },
      "sources": { "drop": { "path": "drop", "frames": "0..40" } },
      "extract": { "detect": { "gamma": 8.0 } },
      "operations": [
        { "cut": { "features": [1] } },
        { "paste": { "clip": { "features": { "sequence": "drop", "features": [8, 10] } },
                     "edit": { "at": [0.5, 0.5, 0.0], "frame": 4, "time_scale": 2.0,
                               "keyframes": { "fade": [ { "time": 0, "value": 1 },
                                                        { "time": 9, "value": 0, "interpolation": "smooth" } ] } } } },
        { "paste": { "clip": { "file": "ball.stf" } } }
      ],
      "output": { "format": "glb" }
    }"#;
    let p = Project::from_json(full).unwrap();
    assert_eq!(p.extract.detect.gamma, 8.0);
    assert_eq!(p.format(), MeshFormat::Glb);
    let again = Project::from_json(&p.to_json().unwrap()).unwrap();
    assert_eq!(again, p);
}

#[test]
fn a_generated_target_needs_no_files() {
    let p = Project::from_json(
        r#"{"version": 1, "target": {"generate": {"plane": {"resolution": 5, "size": 1,
            "origin": [0, 0, 0.1], "frames": 3}}}, "operations": []}"#,
    )
    .unwrap();
    let prepared =
        PreparedProject::prepare(p, Path::new("/nonexistent"), &Run::default(), &|_| {}).unwrap();
    assert_eq!(prepared.frame_count(), 3);
    let (m, _) = prepared.load(2).unwrap();
    assert_eq!(m.vertex_count(), 25);
    assert!(m.positions.iter().all(|p| p.z == 0.1));
}

#[test]
fn bad_documents_are_refused_with_a_reason() {
    let cases = [
        (
            r#"{"version": 3, "target": {"path": "t"}, "operations": []}"#,
            "version",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [], "typo": 1}"#,
            "typo",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [
               {"paste": {"clip": {"file": "a.stf"}}}, {"cut": {"features": [1]}}]}"#,
            "before every paste",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [
               {"paste": {"clip": {"features": {"sequence": "nope", "features": [1]}}}}]}"#,
            "no source named",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [
               {"paste": {"clip": {"file": "a.stf"}, "edit": {"time_scale": 0}}}]}"#,
            "time scale",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [], "output": {"format": "stl"}}"#,
            "stl",
        ),
        (r#"{"version": 1"#, "project JSON"),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [],
               "extract": {"detect": {"gama": 3}}}"#,
            "gama",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [],
               "extract": {"min_vertice": 3}}"#,
            "min_vertice",
        ),
        (
            r#"{"version": 1, "target": {"path": "t"}, "operations": [],
               "extract": {"aggregate": {"weights": {"distance": 1, "area": 0, "volume": 0, "x": 1}}}}"#,
            "`x`",
        ),
        (
            r#"{"version": 1, "target": {}, "operations": []}"#,
            "exactly one",
        ),
        (
            r#"{"version": 1, "target": {"generate": {"ocean": {"resolution": 100, "size": 1,
               "origin": [0,0,0], "wind": [1,0], "rms_height": 0.01, "frames": 3}}}, "operations": []}"#,
            "power of two",
        ),
    ];
    for (doc, needle) in cases {
        let e = Project::from_json(doc).unwrap_err().to_string();
        assert!(e.contains(needle), "{doc}: {e}");
    }
}
