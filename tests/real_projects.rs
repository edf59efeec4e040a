//! The README's figures as edit projects on the real simulations: Figure 9 (the crown
//! splash of `drop` with its droplets, slowed 2×, pasted twice on a plane, the droplets
//! raised, faded out) and Figure 8 (the `boat` wave pasted three times on an FFT ocean).
//! A few frames of each are checked (the whole runs take `stf apply`).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

mod common;

use std::path::{Path, PathBuf};

use stf::core::extract::FrameSource;
use stf::core::project::{Operation, PreparedProject, Project};
use stf::core::TriMesh;

fn project(name: &str, data: &Path, source: &str) -> Project {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut p = Project::read(&root.join("examples").join(name).join("project.json")).unwrap();
    p.sources.get_mut(source).unwrap().path = Some(data.join(source));
    p
}

fn prepare(p: Project) -> PreparedProject {
    PreparedProject::prepare(p, Path::new("."), &stf_core::Run::default(), &|_| {}).unwrap()
}

fn components(m: &TriMesh) -> usize {
    let mut parent: Vec<usize> = (0..m.vertex_count()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for t in &m.triangles {
        for e in 0..3 {
            let (a, b) = (
                find(&mut parent, t[e] as usize),
                find(&mut parent, t[(e + 1) % 3] as usize),
            );
            parent[a] = b;
        }
    }
    (0..m.vertex_count())
        .filter(|&v| find(&mut parent, v) == v)
        .count()
}

#[test]
fn figure9_crowns_droplets_and_raised_trajectory() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let fig = prepare(project("figure9", &data, "drop"));
    assert_eq!(fig.frame_count(), 80);
    // Frame 24: both pastes show a crown (clip frames 12 and 7) around their paste point.
    let (m, _) = fig.load(24).unwrap();
    for centre in [glam::Vec2::new(0.6, 1.0), glam::Vec2::new(1.4, 1.0)] {
        let raised = m
            .positions
            .iter()
            .filter(|p| (p.truncate() - centre).length() < 0.3 && p.z > 0.16)
            .count();
        assert!(raised > 20, "{raised} raised vertices near {centre}");
    }
    // Frame 58 (clip frame 29 of the first paste): droplets as separate meshes, lifted by
    // the trajectory: half of its 0.15 m rise (clip frames 24 → 34) at clip frame 29.
    let (m, _) = fig.load(58).unwrap();
    assert!(components(&m) >= 5, "{} components", components(&m));
    let mut flat = project("figure9", &data, "drop");
    for op in &mut flat.operations {
        if let Operation::Paste { edit, .. } = op {
            edit.trajectory.clear();
        }
    }
    let (m0, _) = prepare(flat).load(58).unwrap();
    let top = |m: &TriMesh| m.positions.iter().map(|p| p.z).fold(f32::MIN, f32::max);
    let lift = top(&m) - top(&m0);
    assert!(
        (lift - 0.075).abs() < 0.03,
        "the highest droplet rose {lift} m, expected about 0.075 m"
    );
    assert_eq!(fig.load(58).unwrap().0, m, "deterministic");
}

#[test]
fn figure8_wave_pasted_three_times_on_the_ocean() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let p = project("figure8", &data, "boat");
    let ocean = p.target.open(Path::new(".")).unwrap();
    let fig = prepare(p);
    assert_eq!(fig.frame_count(), 60);
    for t in [20, 30] {
        // The wake around and behind the hull (its cavity painted out of the source), at the
        // ocean's 1.6 cm spacing: hundreds of vertices per paste.
        let (m, _) = fig.load(t).unwrap();
        let (o, _) = ocean.load(t).unwrap();
        // Refinement only appends vertices: the ocean's own keep their indices.
        assert!(m.vertex_count() >= o.vertex_count());
        let moved: Vec<f32> = o
            .positions
            .iter()
            .zip(&m.positions)
            .map(|(a, b)| a.distance(*b))
            .collect();
        let n = moved.iter().filter(|&&d| d > 2e-4).count();
        let worst = moved.iter().copied().fold(0.0, f32::max);
        eprintln!("frame {t}: {n} ocean vertices moved more than 0.2 mm, the most {worst} m");
        assert!(n >= 150, "frame {t}: only {n} vertices moved");
        assert!(
            worst > 0.004,
            "frame {t}: the wake is missing (largest move {worst} m)"
        );
        assert!(worst < 0.1, "frame {t}: a vertex moved {worst} m");
        // Three separate regions moved: cluster the moved vertices along y (the pastes
        // are at y 0.35, 1.0 and 1.75).
        for band in [(0.0, 0.7), (0.7, 1.35), (1.35, 2.0)] {
            let k = o
                .positions
                .iter()
                .zip(&moved)
                .filter(|(p, &d)| d > 2e-4 && p.y >= band.0 && p.y < band.1)
                .count();
            assert!(k >= 2, "frame {t}: {k} moved vertices in y {band:?}");
        }
    }
}
