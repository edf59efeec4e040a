//! A byte-budgeted cache of a sequence's frames with prefetch around a playhead
//! (ARCHITECTURE.md D19): what lets the editor open a thousand-frame cache of
//! million-vertex frames in a fixed amount of memory.
//!
//! One background thread reads frames in order of priority: the playhead's frame first,
//! then alternately ahead (in the play direction) and behind, twice as many ahead, as far
//! as the budget reaches. When a frame does not fit, the resident frame farthest from the
//! playhead is evicted, never the playhead's own. Frames are never read twice at once.
//!
//! Boundary rules: the budget counts the frames' meshes and attributes
//! ([`CachedFrame::heap_bytes`]); one frame bigger than the budget is still held while it
//! is the playhead's. As a [`FrameSource`] the cache reads through: a resident frame is
//! cloned, any other is read from the source without being kept, so that extraction or
//! export of the whole sequence does not evict what is around the playhead.

use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, Weak};

use crate::error::{Error, Result};
use crate::extract::FrameSource;
use crate::mesh::attributes::VertexAttributes;
use crate::mesh::{Aabb, Repairs, TriMesh};

/// One frame as read: its mesh, its attributes and what reading repaired.
#[derive(Debug, Clone)]
pub struct CachedFrame {
    /// The mesh.
    pub mesh: TriMesh,
    /// Its per-vertex attributes.
    pub attributes: VertexAttributes,
    /// What reading it repaired.
    pub repairs: Repairs,
    /// The attributes were refused (a NaN velocity: [`crate::io::check_velocities`]) and
    /// are not held: the frame is shown, and what carries them reads it again for the
    /// error.
    pub attributes_refused: bool,
}

impl CachedFrame {
    /// The bytes its mesh and attributes hold on the heap (what the budget counts).
    pub fn heap_bytes(&self) -> usize {
        let mesh = self.mesh.positions.capacity() * std::mem::size_of::<glam::Vec3>()
            + self.mesh.triangles.capacity() * std::mem::size_of::<[u32; 3]>();
        let columns: usize = self
            .attributes
            .columns
            .iter()
            .map(|c| c.capacity() * std::mem::size_of::<f32>())
            .sum();
        mesh + columns
    }
}

/// What the cache holds, for the UI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CacheStats {
    /// Frames resident.
    pub frames: usize,
    /// Their bytes ([`CachedFrame::heap_bytes`]).
    pub bytes: usize,
    /// The budget.
    pub budget: usize,
    /// Frames read so far (each read counts, re-reads of evicted frames too).
    pub reads: usize,
}

struct State {
    resident: BTreeMap<usize, Arc<CachedFrame>>,
    bytes: usize,
    playhead: usize,
    /// +1 playing forward, -1 backward.
    direction: i64,
    /// Per frame, its box once read.
    boxes: Vec<Option<Aabb>>,
    /// Frames that could not be read, with the error.
    failed: BTreeMap<usize, String>,
    /// A frame read but not kept (the budget was full of nearer frames), for the
    /// playhead it was read for: nothing more is read until the playhead moves.
    refused: Option<(usize, usize)>,
    reads: usize,
    /// The mean size of the frames read, to tell whether the next one fits.
    mean_bytes: usize,
    stop: bool,
}

impl State {
    /// The order in which frames are wanted around the playhead (0 for the playhead's,
    /// smaller is wanted more): two frames ahead for each one behind.
    fn rank(&self, t: usize) -> usize {
        let d = (t as i64 - self.playhead as i64) * self.direction;
        match d {
            0 => 0,
            a if a > 0 => {
                let a = a as usize;
                3 * (a.div_ceil(2) - 1) + if a % 2 == 1 { 1 } else { 2 }
            }
            b => 3 * (b.unsigned_abs() as usize - 1) + 3,
        }
    }

    /// The most wanted frame that is neither resident nor failed, if it may fit: the budget has room for a frame of the mean size, or a
    /// less wanted frame can make room.
    fn next_to_read(&self, budget: usize) -> Option<usize> {
        let n = self.boxes.len();
        let t = (0..n)
            .filter(|t| !self.resident.contains_key(t) && !self.failed.contains_key(t))
            .min_by_key(|&t| self.rank(t))?;
        // A frame read and not kept means the budget is full of frames nearer than it:
        // no frame wanted as little or less is read until the playhead moves. A more
        // wanted one still is (the playhead may have moved onto it while the refused
        // frame was being read, so that it was refused for this playhead).
        if let Some((_, x)) = self.refused.filter(|&(p, _)| p == self.playhead) {
            if self.rank(t) >= self.rank(x) {
                return None;
            }
        }
        let room = self.bytes + self.mean_bytes <= budget;
        let worse = self.resident.keys().any(|&k| self.rank(k) > self.rank(t));
        (room || worse || t == self.playhead).then_some(t)
    }

    /// Keeps `f` as frame `t`, evicting the least wanted frames until it fits; a frame
    /// less wanted than everything resident is not kept when it does not fit.
    fn insert(&mut self, budget: usize, t: usize, f: Arc<CachedFrame>) {
        let size = f.heap_bytes();
        if let Some(b) = self.boxes.get_mut(t) {
            *b = Some(f.mesh.bounding_box());
        }
        self.reads += 1;
        self.mean_bytes = (self.mean_bytes * (self.reads - 1) + size) / self.reads;
        if let Some(old) = self.resident.remove(&t) {
            self.bytes -= old.heap_bytes();
        }
        let rank = self.rank(t);
        while self.bytes + size > budget {
            let worst = self
                .resident
                .keys()
                .copied()
                .max_by_key(|&k| self.rank(k))
                .filter(|&k| self.rank(k) > rank);
            let Some(worst) = worst else { break };
            if let Some(old) = self.resident.remove(&worst) {
                self.bytes -= old.heap_bytes();
            }
        }
        if self.bytes + size > budget && t != self.playhead {
            self.refused = Some((self.playhead, t));
            return;
        }
        self.bytes += size;
        self.resident.insert(t, f);
    }
}

type Notify = Arc<dyn Fn() + Send + Sync>;

struct Shared {
    source: Arc<dyn FrameSource + Send + Sync>,
    budget: usize,
    state: Mutex<State>,
    wake: Condvar,
    notify: Option<Notify>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A poisoned lock means a reader panicked; the state itself is still consistent.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A sequence's frames under a byte budget, read ahead of a playhead by a background
/// thread (see the module documentation).
pub struct FrameCache {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for FrameCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameCache")
            .field("stats", &self.stats())
            .finish()
    }
}

impl FrameCache {
    /// A cache of `source`'s frames holding at most `budget_bytes` (see the module
    /// documentation), with its reader thread started at frame `playhead`. `notify` is
    /// called from the reader thread after each frame it reads (a repaint).
    pub fn new(
        source: Arc<dyn FrameSource + Send + Sync>,
        budget_bytes: usize,
        playhead: usize,
        notify: Option<Notify>,
    ) -> Result<Self> {
        let n = source.frame_count();
        let shared = Arc::new(Shared {
            source,
            budget: budget_bytes,
            state: Mutex::new(State {
                resident: BTreeMap::new(),
                bytes: 0,
                playhead: playhead.min(n.saturating_sub(1)),
                direction: 1,
                boxes: vec![None; n],
                failed: BTreeMap::new(),
                refused: None,
                reads: 0,
                mean_bytes: 0,
                stop: false,
            }),
            wake: Condvar::new(),
            notify,
        });
        let weak = Arc::downgrade(&shared);
        std::thread::Builder::new()
            .name("stf frame cache".into())
            .spawn(move || reader(weak))
            .map_err(|e| Error::new(crate::error::ErrorKind::Io(e)))?;
        Ok(Self { shared })
    }

    /// Moves the playhead to `t`, playing in `direction` (+1 forward, -1 backward, 0 as
    /// before): the reader turns to the frames around it.
    pub fn set_playhead(&self, t: usize, direction: i64) {
        let mut s = self.shared.lock();
        let t = t.min(s.boxes.len().saturating_sub(1));
        let direction = if direction == 0 {
            s.direction
        } else {
            direction.signum()
        };
        if s.playhead != t || s.direction != direction {
            s.playhead = t;
            s.direction = direction;
            self.shared.wake.notify_all();
        }
    }

    /// Frame `t` if it is resident (never waits).
    pub fn get(&self, t: usize) -> Option<Arc<CachedFrame>> {
        self.shared.lock().resident.get(&t).cloned()
    }

    /// Why frame `t` could not be read, if it could not.
    pub fn failure(&self, t: usize) -> Option<String> {
        self.shared.lock().failed.get(&t).cloned()
    }

    /// The union of the boxes of the frames read so far.
    pub fn bbox_seen(&self) -> Aabb {
        self.shared
            .lock()
            .boxes
            .iter()
            .flatten()
            .fold(Aabb::EMPTY, |b, x| b.union(*x))
    }

    /// What it holds now.
    pub fn stats(&self) -> CacheStats {
        let s = self.shared.lock();
        CacheStats {
            frames: s.resident.len(),
            bytes: s.bytes,
            budget: self.shared.budget,
            reads: s.reads,
        }
    }
}

impl Drop for FrameCache {
    fn drop(&mut self) {
        self.shared.lock().stop = true;
        self.shared.wake.notify_all();
    }
}

fn read(source: &(dyn FrameSource + Send + Sync), t: usize) -> Result<CachedFrame> {
    let named = |e: crate::Error| e.with_frame(source.frame_number(t));
    match source.load_attributed(t) {
        Ok((mesh, repairs, attributes)) => Ok(CachedFrame {
            mesh,
            attributes,
            repairs,
            attributes_refused: false,
        }),
        // The mesh may be good where its attributes are not: it is shown (and extracted
        // from) all the same.
        Err(e) => match source.load(t) {
            Ok((mesh, repairs)) => Ok(CachedFrame {
                mesh,
                attributes: VertexAttributes::default(),
                repairs,
                attributes_refused: true,
            }),
            Err(_) => Err(named(e)),
        },
    }
}

/// The reader thread: reads the next frame [`State::next_to_read`] names, until the cache
/// is dropped. It holds the shared state only while it works, so a dropped cache ends it.
fn reader(shared: Weak<Shared>) {
    loop {
        let Some(sh) = shared.upgrade() else { return };
        let next = {
            let mut s = sh.lock();
            loop {
                if s.stop {
                    return;
                }
                if let Some(t) = s.next_to_read(sh.budget) {
                    break t;
                }
                // Wait for a new playhead; wake now and then to notice a drop.
                let (g, _) = sh
                    .wake
                    .wait_timeout(s, std::time::Duration::from_millis(200))
                    .unwrap_or_else(|e| e.into_inner());
                s = g;
            }
        };
        let result = read(sh.source.as_ref(), next);
        {
            let mut s = sh.lock();
            match result {
                Ok(f) => s.insert(sh.budget, next, Arc::new(f)),
                Err(e) => {
                    s.failed.insert(next, e.to_string());
                }
            }
        }
        if let Some(cb) = &sh.notify {
            cb();
        }
    }
}

/// Reads through (see the module documentation).
impl FrameSource for FrameCache {
    fn frame_count(&self) -> usize {
        self.shared.source.frame_count()
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        match self.get(t) {
            Some(f) => Ok((f.mesh.clone(), f.repairs)),
            None => self.shared.source.load(t),
        }
    }
    fn load_into(&self, t: usize, spare: TriMesh) -> Result<(TriMesh, Repairs)> {
        match self.get(t) {
            Some(f) => Ok((f.mesh.clone(), f.repairs)),
            None => self.shared.source.load_into(t, spare),
        }
    }
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        match self.get(t) {
            Some(f) if !f.attributes_refused => {
                Ok((f.mesh.clone(), f.repairs, f.attributes.clone()))
            }
            _ => self.shared.source.load_attributed(t),
        }
    }
    fn frame_number(&self, t: usize) -> i64 {
        self.shared.source.frame_number(t)
    }
    fn naming(&self) -> Option<crate::io::output::FrameNaming> {
        self.shared.source.naming()
    }
    fn unchanged_file(&self, t: usize) -> Option<(std::path::PathBuf, crate::io::MeshKind)> {
        self.shared.source.unchanged_file(t)
    }
    fn fingerprint(&self) -> Option<u64> {
        self.shared.source.fingerprint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(n: usize, playhead: usize) -> State {
        State {
            resident: BTreeMap::new(),
            bytes: 0,
            playhead,
            direction: 1,
            boxes: vec![None; n],
            failed: BTreeMap::new(),
            refused: None,
            reads: 0,
            mean_bytes: 10,
            stop: false,
        }
    }

    #[test]
    fn a_frame_refused_for_this_playhead_stops_only_the_frames_wanted_as_little() {
        // The budget is full; frame 50 was read for the playhead at 40, but the playhead
        // moved to 3 meanwhile, so 50 was refused for playhead 3.
        let mut s = state(100, 3);
        for k in 4..=9 {
            s.resident.insert(
                k,
                Arc::new(CachedFrame {
                    mesh: TriMesh::default(),
                    attributes: VertexAttributes::default(),
                    repairs: Repairs::default(),
                    attributes_refused: false,
                }),
            );
        }
        s.bytes = 60;
        s.refused = Some((3, 50));
        // The playhead's own frame is missing: it is read.
        assert_eq!(s.next_to_read(60), Some(3));
        // Then frame 2, one behind: wanted more than 50 and more than frames 6–9, which
        // it can evict.
        s.resident.insert(3, s.resident[&4].clone());
        s.bytes = 70;
        assert!(s.rank(2) < s.rank(50) && s.rank(2) < s.rank(9));
        assert_eq!(s.next_to_read(70), Some(2));
        // Everything wanted more than 50 resident: nothing more is read.
        let mut full = state(100, 3);
        full.refused = Some((3, 4));
        full.resident.insert(3, s.resident[&4].clone());
        full.bytes = 10;
        assert_eq!(full.next_to_read(10), None, "4 and beyond were refused");
        // A new playhead lifts the refusal.
        full.playhead = 60;
        assert_eq!(full.next_to_read(10), Some(60));
    }
}
