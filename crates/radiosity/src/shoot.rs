//! One shot: the exact unoccluded form factor from every receiver to the shooter
//! (Lambert's contour integral, [`point_to_triangle`]), its visible fraction
//! estimated with the shot's stratified sample rays where they can change it
//! ([`crate::visibility`]), and the gain of Eq. 3 with the receiver's reflectance.

use espelho_raycast::offset::{segment, Endpoint, SurfacePoint};
use espelho_raycast::sampling::Sampler;
use espelho_raycast::RayCaster;
use espelho_scene::Mesh;
use glam::DVec3;
use rayon::prelude::*;

use crate::form_factor::{vertex_gain, Triangle};
use crate::receivers::{Receipts, Receiver};
use crate::sampling;
use crate::settings::{Accumulation, SolverSettings};
use crate::visibility::{self, Batch, Pair, SampleLegs, VisibilityCounts, VisibilityMode};

/// Stream of the shot's sample points.
const SHOT_STREAM: u64 = 0x5348_4f54;
/// Stream of a receiver's roulette, per shot.
pub(crate) const ROULETTE_STREAM: u64 = 0x524f_554c;

/// The sample points of one shot on its shooter, shared by direct and mirror transfer.
#[derive(Debug)]
pub(crate) struct ShotSamples {
    /// The shooter, corners and emitting normal, ready for its form factors.
    pub(crate) triangle: Triangle,
    pub(crate) corners: [DVec3; 3],
    pub(crate) normal: DVec3,
    pub(crate) area: f64,
    /// `samples` stratified points in random order, except that the first
    /// [`visibility::PILOT`] lie in different quarters of the shooter (the pilot).
    pub(crate) points: Vec<DVec3>,
    pub(crate) ends: Vec<Endpoint>,
    /// The run's seed and this shot's number: the receivers' roulette streams.
    pub(crate) seed: u64,
    pub(crate) shot_index: u64,
}

impl ShotSamples {
    /// The sample points of shot number `shot_index`, from element `shooter`.
    pub(crate) fn new(mesh: &Mesh, settings: &SolverSettings, shooter: usize, shot_index: u64) -> ShotSamples {
        let element = &mesh.elements[shooter];
        let corners = mesh.corners(element);
        let normal = mesh.attributes.normal[shooter];
        let scale = mesh.attributes.scale[shooter];
        let mut rng = Sampler::new(settings.seed, SHOT_STREAM, shot_index);
        let points = sampling::pilot_first(
            corners,
            sampling::stratified_triangle_points(corners, settings.samples, &mut rng),
            &mut rng,
        );
        let ends = points.iter().map(|&p| SurfacePoint { position: p, normal, scale }.endpoint()).collect();
        ShotSamples {
            triangle: Triangle::new(corners, normal),
            corners,
            normal,
            area: element.area,
            points,
            ends,
            seed: settings.seed,
            shot_index,
        }
    }

    /// The sample a receiver's single ray goes to: one of the pilot's, turning with
    /// the shot so that a receiver does not always look at the same quarter.
    pub(crate) fn single_sample(&self, vertex: u32, target: u64) -> u32 {
        let pilot = visibility::PILOT.min(self.points.len()) as u64;
        ((vertex as u64 + self.shot_index + target) % pilot) as u32
    }

    /// The roulette stream of receiver `vertex` for target `target` of this shot.
    pub(crate) fn roulette(&self, vertex: u32, target: u64) -> Sampler {
        Sampler::new(self.seed ^ ROULETTE_STREAM, self.shot_index, (vertex as u64) << 16 | target)
    }
}

/// The point kernel cos θ_R cos θ_E / r² from `from` (normal `normal`) to the sample
/// `y` on a shooter of normal `shooter_normal`; zero when either cosine is not positive.
#[inline]
pub(crate) fn kernel(from: DVec3, normal: DVec3, y: DVec3, shooter_normal: DVec3) -> f64 {
    let d = y - from;
    let r2 = d.length_squared();
    let (a, b) = (d.dot(normal), -d.dot(shooter_normal));
    if a <= 0.0 || b <= 0.0 {
        0.0
    } else {
        a * b / (r2 * r2)
    }
}

/// Receivers per task of a shot (see [`shoot`]).
///
/// No task may run long: a rayon worker with nothing to steal sleeps after some 30
/// rounds of `sched_yield`, and waking it is paid at the end of the shot. 16
/// receivers are 64 rays in the common case (the pilot), at most 256 at the
/// default 16 samples. ARCHITECTURE.md ("Threads") has the measurements.
const CHUNK_RECEIVERS: usize = 16;

/// What every task of one shot shares.
#[derive(Clone, Copy)]
pub(crate) struct ShotTask<'s> {
    pub(crate) caster: &'s dyn RayCaster,
    pub(crate) samples: &'s ShotSamples,
    /// The radiosity shot, per channel.
    pub(crate) shot: [f64; 3],
    pub(crate) accumulation: Accumulation,
    pub(crate) visibility: VisibilityMode,
    /// N / A_E: turns F · A_v into the receiver's share of the shot.
    pub(crate) share_scale: f64,
}

/// Scratch space a worker thread reuses from chunk to chunk and shot to shot.
#[derive(Debug, Default)]
struct ShotBuffers {
    pairs: Vec<Pair>,
    batch: Batch,
}

thread_local! {
    /// Each worker's [`ShotBuffers`]: kept for the thread's life, so that a shot's
    /// many small tasks do not each grow fresh vectors.
    static SHOT_BUFFERS: std::cell::RefCell<ShotBuffers> = std::cell::RefCell::new(ShotBuffers::default());
}

/// Shoots the task's radiosity to every receiver: writes each receiver's gain into
/// `receipts.gains`, adds it to `receipts.radiosity`, returns the rays cast and how
/// they were spent.
pub(crate) fn shoot(receivers: &[Receiver], task: &ShotTask, receipts: &mut Receipts) -> (u64, VisibilityCounts) {
    let (gains, radiosity) = (receipts.gains.as_mut_slice(), receipts.radiosity.as_mut_slice());
    // Fixed runs of receivers, one task each, whatever the thread count, and all the
    // per-shot work inside this one parallel region, so that no worker idles long
    // enough between shots to fall asleep.
    receivers
        .par_chunks(CHUNK_RECEIVERS)
        .zip(gains.par_chunks_mut(CHUNK_RECEIVERS))
        .zip(radiosity.par_chunks_mut(CHUNK_RECEIVERS))
        .with_max_len(1)
        .map(|((chunk, chunk_gains), chunk_radiosity)| {
            // A caster that enters rayon may start another task of the shot while this
            // one holds the buffers: that task gets fresh ones.
            SHOT_BUFFERS.with(|cell| match cell.try_borrow_mut() {
                Ok(mut buffers) => shoot_chunk(task, chunk, &mut buffers, chunk_gains, chunk_radiosity),
                Err(_) => shoot_chunk(task, chunk, &mut ShotBuffers::default(), chunk_gains, chunk_radiosity),
            })
        })
        .reduce(
            || (0, VisibilityCounts::default()),
            |(a, mut ca), (b, cb)| {
                ca.add(&cb);
                (a + b, ca)
            },
        )
}

/// One task of [`shoot`]: writes the gains of `chunk`'s receivers into `gains`, adds
/// them to `radiosity` (both as long as the chunk), returns the rays cast and their counts.
fn shoot_chunk(
    task: &ShotTask,
    chunk: &[Receiver],
    buffers: &mut ShotBuffers,
    gains: &mut [[f64; 3]],
    radiosity: &mut [[f64; 3]],
) -> (u64, VisibilityCounts) {
    let samples = task.samples;
    let n_s = samples.normal;
    let ShotBuffers { pairs, batch } = buffers;
    pairs.clear();
    for (slot, r) in chunk.iter().enumerate() {
        let f = samples.triangle.form_factor_from(r.point.position, r.point.normal);
        if f > 0.0 {
            let share = f * r.area * task.share_scale;
            let plan = visibility::plan(task.visibility, share, || samples.roulette(r.vertex, 0));
            pairs.push(Pair::new(slot as u32, 0, f, plan, samples.single_sample(r.vertex, 0)));
        }
    }
    let mut counts = VisibilityCounts::default();
    let cast = visibility::estimate(task.caster, batch, pairs, samples.points.len(), &mut counts, |pair, i, rays| {
        let r = &chunk[pair.slot as usize];
        let weight = kernel(r.point.position, r.point.normal, samples.points[i], n_s);
        if weight <= 0.0 {
            return SampleLegs::Ignore;
        }
        let d = samples.ends[i].point - r.origin.point;
        rays.push(segment(&r.origin, &samples.ends[i], d, 1.0 / d.length()));
        SampleLegs::Cast(weight)
    });
    let mut pending = pairs.iter().peekable();
    for (slot, ((r, gain), b)) in chunk.iter().zip(gains.iter_mut()).zip(radiosity.iter_mut()).enumerate() {
        let mut f = 0.0;
        while let Some(pair) = pending.next_if(|p| p.slot as usize == slot) {
            f += pair.visible_form_factor();
        }
        *gain = vertex_gain(r.reflectance, task.shot, f);
        for c in 0..3 {
            b[c] = task.accumulation.store(b[c] + gain[c]);
        }
    }
    (cast, counts)
}
