//! A caster that records every batch it is given, for benchmarks that replay
//! the renderer's exact rays through a bare loop.

use std::sync::Mutex;

use crate::caster::{Coherence, Hit, Query, Ray, RayCaster, StagedBatch};

/// Wraps a caster and keeps a copy of every batch.
pub struct RecordingCaster<'a> {
    inner: &'a dyn RayCaster,
    batches: Mutex<Vec<(Query, Vec<Ray>)>>,
}

impl std::fmt::Debug for RecordingCaster<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingCaster").field("inner", &self.inner.name()).finish_non_exhaustive()
    }
}

impl<'a> RecordingCaster<'a> {
    /// Records every batch given to it before handing it on to `inner`.
    pub fn new(inner: &'a dyn RayCaster) -> RecordingCaster<'a> {
        RecordingCaster { inner, batches: Mutex::new(Vec::new()) }
    }

    /// The recorded batches, in the order they arrived (which depends on scheduling).
    pub fn into_batches(self) -> Vec<(Query, Vec<Ray>)> {
        self.batches.into_inner().unwrap_or_else(|e| e.into_inner())
    }

    fn keep(&self, query: Query, rays: &[Ray]) {
        self.batches.lock().unwrap_or_else(|e| e.into_inner()).push((query, rays.to_vec()));
    }
}

impl RayCaster for RecordingCaster<'_> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn memory_bytes(&self) -> u64 {
        self.inner.memory_bytes()
    }

    fn closest_hits(&self, rays: &[Ray], coherence: Coherence, hits: &mut [Option<Hit>]) {
        self.keep(Query::ClosestHit(coherence), rays);
        self.inner.closest_hits(rays, coherence, hits);
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        self.keep(Query::Occluded, rays);
        self.inner.occluded(rays, occluded);
    }

    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_> {
        self.inner.stage(query, rays)
    }
}

/// Wraps a caster and adds up the time spent in its calls, over every thread: how
/// much of a pass is ray casting, conversion to the backend's layout included.
pub struct TimingCaster<'a> {
    inner: &'a dyn RayCaster,
    nanoseconds: std::sync::atomic::AtomicU64,
}

impl std::fmt::Debug for TimingCaster<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TimingCaster").field("inner", &self.inner.name()).finish_non_exhaustive()
    }
}

impl<'a> TimingCaster<'a> {
    /// Times every call handed on to `inner`.
    pub fn new(inner: &'a dyn RayCaster) -> TimingCaster<'a> {
        TimingCaster { inner, nanoseconds: std::sync::atomic::AtomicU64::new(0) }
    }

    /// Seconds spent in calls so far, summed over threads.
    pub fn seconds(&self) -> f64 {
        self.nanoseconds.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
    }

    fn timed<R>(&self, call: impl FnOnce() -> R) -> R {
        let start = std::time::Instant::now();
        let result = call();
        let elapsed = start.elapsed().as_nanos() as u64;
        self.nanoseconds.fetch_add(elapsed, std::sync::atomic::Ordering::Relaxed);
        result
    }
}

impl RayCaster for TimingCaster<'_> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn memory_bytes(&self) -> u64 {
        self.inner.memory_bytes()
    }

    fn closest_hits(&self, rays: &[Ray], coherence: Coherence, hits: &mut [Option<Hit>]) {
        self.timed(|| self.inner.closest_hits(rays, coherence, hits));
    }

    fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
        self.timed(|| self.inner.occluded(rays, occluded));
    }

    fn stage(&self, query: Query, rays: &[Ray]) -> Box<dyn StagedBatch + '_> {
        self.inner.stage(query, rays)
    }
}
