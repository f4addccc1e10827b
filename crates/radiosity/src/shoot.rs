//! One shot: the exact unoccluded form factor from every receiver to the shooter
//! (Lambert's contour integral, [`point_to_triangle`]), its visible fraction
//! estimated with the shot's stratified sample rays where they can change it
//! ([`crate::visibility`]), and the gain of Eq. 3 with the receiver's reflectance.

use espelho_raycast::offset::{segment_between_endpoints, Endpoint, SurfacePoint};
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

/// The sample points of one shot on its shooter, shared by direct and mirror transfer.
#[derive(Debug)]
pub(crate) struct ShotSamples {
    /// The shooter, corners and emitting normal, ready for its form factors.
    pub(crate) triangle: Triangle,
    /// `samples` stratified points in random order, except that the first
    /// [`visibility::PILOT`] lie in different quarters of the shooter (the pilot).
    pub(crate) points: Vec<DVec3>,
    pub(crate) ends: Vec<Endpoint>,
    /// This shot's number.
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
        ShotSamples { triangle: Triangle::new(corners, normal), points, ends, shot_index }
    }

    /// The sample a receiver's single ray goes to: one of the pilot's, turning with
    /// the shot so that a receiver does not always look at the same quarter.
    pub(crate) fn single_sample(&self, vertex: u32, target: u64) -> u32 {
        let pilot = visibility::PILOT.min(self.points.len()) as u64;
        ((vertex as u64 + self.shot_index + target) % pilot) as u32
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
    /// Turns a receiver's unoccluded power F · A_v into its share of the shot
    /// (see [`unoccluded`]).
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

/// The unoccluded form factor from every receiver to the shooter of `samples`, into
/// `form_factors`; returns the share scale, the number of receivers that see the
/// shooter over their total unoccluded power Σ F · A_v (zero when none sees it).
/// Fixed chunks, summed in order: the same whatever the thread count.
pub(crate) fn unoccluded(receivers: &[Receiver], samples: &ShotSamples, form_factors: &mut [f64]) -> f64 {
    let parts: Vec<(f64, u64)> = receivers
        .par_chunks(UNOCCLUDED_CHUNK)
        .zip(form_factors.par_chunks_mut(UNOCCLUDED_CHUNK))
        .with_max_len(1)
        .map(|(chunk, out)| {
            let (mut power, mut seen) = (0.0, 0);
            for (r, f) in chunk.iter().zip(out.iter_mut()) {
                *f = samples.triangle.form_factor_from(r.point.position, r.point.normal);
                if *f > 0.0 {
                    power += *f * r.area;
                    seen += 1;
                }
            }
            (power, seen)
        })
        .collect();
    let (power, seen) = parts.iter().fold((0.0, 0), |(p, n), &(q, m)| (p + q, n + m));
    if power > 0.0 {
        seen as f64 / power
    } else {
        0.0
    }
}

/// Receivers per task of [`unoccluded`]: a contour integral each, about 0.1 µs.
const UNOCCLUDED_CHUNK: usize = 64;

/// Shoots the task's radiosity to every receiver, given their unoccluded form
/// factors: writes each receiver's gain into `receipts.gains`, adds it to
/// `receipts.radiosity`, returns the rays cast and how they were spent.
pub(crate) fn shoot(
    receivers: &[Receiver],
    form_factors: &[f64],
    task: &ShotTask,
    receipts: &mut Receipts,
) -> (u64, VisibilityCounts) {
    let (gains, radiosity) = (receipts.gains.as_mut_slice(), receipts.radiosity.as_mut_slice());
    // Fixed runs of receivers, one task each, whatever the thread count, and all the
    // casting inside this one parallel region, so that no worker idles long enough
    // between shots to fall asleep.
    receivers
        .par_chunks(CHUNK_RECEIVERS)
        .zip(form_factors.par_chunks(CHUNK_RECEIVERS))
        .zip(gains.par_chunks_mut(CHUNK_RECEIVERS))
        .zip(radiosity.par_chunks_mut(CHUNK_RECEIVERS))
        .with_max_len(1)
        .map(|(((chunk, chunk_factors), chunk_gains), chunk_radiosity)| {
            let run = Run { receivers: chunk, form_factors: chunk_factors };
            // A caster that enters rayon may start another task of the shot while this
            // one holds the buffers: that task gets fresh ones.
            SHOT_BUFFERS.with(|cell| match cell.try_borrow_mut() {
                Ok(mut buffers) => shoot_chunk(task, run, &mut buffers, chunk_gains, chunk_radiosity),
                Err(_) => shoot_chunk(task, run, &mut ShotBuffers::default(), chunk_gains, chunk_radiosity),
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

/// A run of receivers with their unoccluded form factors.
#[derive(Clone, Copy)]
struct Run<'a> {
    receivers: &'a [Receiver],
    form_factors: &'a [f64],
}

/// One task of [`shoot`]: writes the gains of the run's receivers into `gains`, adds
/// them to `radiosity` (both as long as the run), returns the rays cast and their counts.
fn shoot_chunk(
    task: &ShotTask,
    run: Run,
    buffers: &mut ShotBuffers,
    gains: &mut [[f64; 3]],
    radiosity: &mut [[f64; 3]],
) -> (u64, VisibilityCounts) {
    let samples = task.samples;
    let n_s = samples.triangle.normal;
    let ShotBuffers { pairs, batch } = buffers;
    pairs.clear();
    for (slot, (r, &f)) in run.receivers.iter().zip(run.form_factors).enumerate() {
        if f > 0.0 {
            let plan = visibility::plan(task.visibility, f * r.area * task.share_scale);
            pairs.push(Pair::new(slot as u32, 0, f, plan, samples.single_sample(r.vertex, 0)));
        }
    }
    let mut counts = VisibilityCounts::default();
    let cast = visibility::estimate(task.caster, batch, pairs, samples.points.len(), &mut counts, |pair, i, rays| {
        let r = &run.receivers[pair.slot as usize];
        let weight = kernel(r.point.position, r.point.normal, samples.points[i], n_s);
        if weight <= 0.0 {
            return SampleLegs::Ignore;
        }
        rays.push(segment_between_endpoints(&r.origin, &samples.ends[i]));
        SampleLegs::Cast(weight)
    });
    let mut pending = pairs.iter().peekable();
    for (slot, ((r, gain), b)) in run.receivers.iter().zip(gains.iter_mut()).zip(radiosity.iter_mut()).enumerate() {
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
