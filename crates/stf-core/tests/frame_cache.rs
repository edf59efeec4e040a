//! The frame cache's memory bound (issue 15): scrubbing a 200-frame sequence keeps the
//! live heap, counted by this test binary's allocator, within the budget plus two frames
//! (the one being read and the one being handed out), and the cache reads ahead of the
//! playhead in the play direction.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use stf_core::extract::FrameSource;
use stf_core::frame_cache::FrameCache;
use stf_core::mesh::Repairs;
use stf_core::synth::icosphere;
use stf_core::TriMesh;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

/// 200 frames, each a sphere of 10,242 vertices (about 360 kB), cloned on every read (so
/// a read allocates the frame and nothing else) and counted: the frames alive at once are
/// what the allocator sees.
struct Spheres {
    sphere: TriMesh,
    reads: AtomicUsize,
}

const FRAMES: usize = 200;

impl FrameSource for Spheres {
    fn frame_count(&self) -> usize {
        FRAMES
    }
    fn load(&self, t: usize) -> stf_core::Result<(TriMesh, Repairs)> {
        self.reads.fetch_add(1, Ordering::SeqCst);
        let mut m = self.sphere.clone();
        m.positions[0].x += t as f32 * 0.01;
        Ok((m, Repairs::default()))
    }
}

/// Waits until frame `t` is resident.
fn wait_for(cache: &FrameCache, t: usize) {
    let start = Instant::now();
    while cache.get(t).is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "frame {t} never arrived"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn scrubbing_two_hundred_frames_stays_within_the_budget() {
    let source = Arc::new(Spheres {
        sphere: icosphere(1.0, 5),
        reads: AtomicUsize::new(0),
    });
    let frame_bytes = {
        let (m, _) = source.load(0).unwrap();
        m.positions.len() * 12 + m.triangles.len() * 12
    };
    let budget = 8 * frame_bytes + frame_bytes / 2;
    let baseline = counting_alloc::start();
    let cache = FrameCache::new(source.clone(), budget, 0, None).unwrap();

    // Play forward through the whole sequence, then scrub back and jump about.
    let mut stops: Vec<usize> = (0..FRAMES).step_by(3).collect();
    stops.extend((0..FRAMES).rev().step_by(7));
    stops.extend([150, 3, 199, 0, 100, 101, 102, 60]);
    let mut previous = 0;
    for &t in &stops {
        cache.set_playhead(t, t as i64 - previous as i64);
        previous = t;
        wait_for(&cache, t);
        let frame = cache.get(t).unwrap();
        assert_eq!(frame.mesh.vertex_count(), 10_242);
        let stats = cache.stats();
        assert!(stats.bytes <= budget, "{stats:?}");
        assert!(stats.frames <= 8, "{stats:?}");
    }
    // The last move was backwards (102 → 60): the reader comes to hold two frames before
    // 60 for each one after it. It reads in the background: eight frames resident may
    // still include two from around 100, evicted only as it reads 55 and 62, so the set is
    // waited for (a slow machine showed [56..=61, 98, 99] at the first eight).
    let wanted = vec![55, 56, 57, 58, 59, 60, 61, 62];
    let resident = || -> Vec<usize> { (0..FRAMES).filter(|&t| cache.get(t).is_some()).collect() };
    let start = Instant::now();
    while resident() != wanted && start.elapsed() < Duration::from_secs(20) {
        assert!(cache.stats().bytes <= budget, "{:?}", cache.stats());
        std::thread::sleep(Duration::from_millis(2));
    }
    let resident = resident();
    assert_eq!(resident, wanted, "{resident:?}");

    // Reading through the cache (extraction, export) keeps nothing.
    let before = cache.stats();
    let (m, _) = cache.load(120).unwrap();
    assert_eq!(m.vertex_count(), 10_242);
    drop(m);
    assert_eq!(cache.stats().frames, before.frames);
    assert!(cache.get(120).is_none());

    let peak = counting_alloc::peak_since(baseline);
    let reads = source.reads.load(Ordering::SeqCst);
    drop(cache);
    // Budget + the frame being read + the frame a caller holds, and 256 kB of the
    // cache's own bookkeeping and the test's.
    let bound = budget + 2 * frame_bytes + 256 * 1024;
    eprintln!(
        "frame {frame_bytes} B, budget {budget} B, peak live heap {peak} B (bound {bound}), \
         {reads} reads for {} stops",
        stops.len()
    );
    assert!(peak <= bound, "peak live heap {peak} B > {bound} B");
    // Every frame is read, but not every one many times over.
    assert!(reads < 4 * FRAMES, "{reads} reads");
}

/// Frames whose attributes are refused at frame 1 (as a NaN velocity is), their meshes
/// good.
struct RefusedAttributes {
    sphere: TriMesh,
}

impl FrameSource for RefusedAttributes {
    fn frame_count(&self) -> usize {
        3
    }
    fn load(&self, _t: usize) -> stf_core::Result<(TriMesh, Repairs)> {
        Ok((self.sphere.clone(), Repairs::default()))
    }
    fn load_attributed(
        &self,
        t: usize,
    ) -> stf_core::Result<(
        TriMesh,
        Repairs,
        stf_core::mesh::attributes::VertexAttributes,
    )> {
        if t == 1 {
            return Err(stf_core::Error::malformed("PLY", "the velocity is NaN")
                .with_element(stf_core::error::Element::Vertex(7)));
        }
        let (m, r) = self.load(t)?;
        Ok((m, r, Default::default()))
    }
}

/// A frame whose attributes are refused is held and shown (its mesh is good), and what
/// carries attributes (an export through the cache) gets the refusal, not a frame
/// without them.
#[test]
fn a_frame_whose_attributes_are_refused_is_shown_and_its_export_refused() {
    let source = Arc::new(RefusedAttributes {
        sphere: icosphere(1.0, 1),
    });
    let cache = FrameCache::new(source, 64 << 20, 1, None).unwrap();
    wait_for(&cache, 1);
    assert!(cache.get(1).unwrap().attributes_refused);
    assert!(cache.failure(1).is_none());
    assert!(cache.load(1).is_ok());
    let e = cache.load_attributed(1).unwrap_err().to_string();
    assert!(e.contains("velocity") && e.contains("vertex 7"), "{e}");
    wait_for(&cache, 0);
    assert!(cache.load_attributed(0).is_ok());
}
