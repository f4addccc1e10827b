//! One shot: stratified sample points on the shooter, one occlusion ray from each
//! receiver to each sample, and the form factor (seed Eq. 2, [WEH89]) turned into
//! each receiver's gain (Eq. 3 with the receiver's reflectance).

use espelho_raycast::offset::{segment, Endpoint, SurfacePoint};
use espelho_raycast::sampling::Sampler;
use espelho_raycast::{Ray, RayCaster};
use espelho_scene::Mesh;
use glam::DVec3;
use rayon::prelude::*;

use crate::form_factor::{disk_term, vertex_gain};
use crate::receivers::{Receipts, Receiver};
use crate::sampling;
use crate::settings::{Accumulation, SolverSettings};

/// The near field of a shooter, in shooter diameters from its centroid.
///
/// Where the receiver is as close to the shooter as the shooter is large, the
/// kernel cos θ₁ cos θ₂ / (π r²) varies by a large factor across each delta-area
/// and the few samples of the far field leave errors of several percent (10% is
/// common for a vertex next to an abutting wall). \[WEH89\] varies the number of
/// samples with distance for this reason; here near receivers get
/// `near_field_factor` times more strata, so a shot's cost grows only by the
/// handful of vertices around the shooter.
pub const NEAR_FIELD_DIAMETERS: f64 = 2.0;

/// The sample points of one shot on its shooter, shared by direct and mirror transfer.
#[derive(Debug)]
pub(crate) struct ShotSamples {
    pub(crate) corners: [DVec3; 3],
    pub(crate) normal: DVec3,
    pub(crate) centroid: DVec3,
    pub(crate) scale: f64,
    /// `samples` stratified points, and `samples × near_field_factor` for the near field.
    pub(crate) far_points: Vec<DVec3>,
    pub(crate) near_points: Vec<DVec3>,
    pub(crate) far: Vec<Endpoint>,
    pub(crate) near: Vec<Endpoint>,
    /// The delta-area of each far and near sample.
    pub(crate) far_area: f64,
    pub(crate) near_area: f64,
    pub(crate) near_distance_squared: f64,
}

impl ShotSamples {
    /// The sample points of shot number `shot_index`, from element `shooter`.
    pub(crate) fn new(mesh: &Mesh, settings: &SolverSettings, shooter: usize, shot_index: u64) -> ShotSamples {
        let element = &mesh.elements[shooter];
        let corners = mesh.corners(element);
        let normal = mesh.attributes.normal[shooter];
        let scale = mesh.attributes.scale[shooter];
        let mut rng = Sampler::new(settings.seed, 0x5348_4f54, shot_index);
        let far_points = sampling::stratified_triangle_points(corners, settings.samples, &mut rng);
        let near_count = settings.samples * settings.near_field_factor.max(1);
        let near_points = sampling::stratified_triangle_points(corners, near_count, &mut rng);
        let ends = |points: &[DVec3]| -> Vec<Endpoint> {
            points.iter().map(|&p| SurfacePoint { position: p, normal, scale }.endpoint()).collect()
        };
        let diameter =
            corners[0].distance(corners[1]).max(corners[1].distance(corners[2])).max(corners[2].distance(corners[0]));
        ShotSamples {
            corners,
            normal,
            centroid: corners.iter().copied().sum::<DVec3>() / 3.0,
            scale,
            far: ends(&far_points),
            near: ends(&near_points),
            far_area: element.area / far_points.len() as f64,
            near_area: element.area / near_points.len() as f64,
            far_points,
            near_points,
            near_distance_squared: (NEAR_FIELD_DIAMETERS * diameter).powi(2),
        }
    }

    /// Which samples receiver `r` takes: none (culled: behind the shooter, or the
    /// shooter wholly behind it), the near field's (`Some(true)`) or the far field's.
    pub(crate) fn field_of(&self, r: &Receiver) -> Option<bool> {
        let p = r.point.position;
        if (p - self.corners[0]).dot(self.normal) <= 0.0
            || self.corners.iter().all(|c| (*c - p).dot(r.point.normal) <= 0.0)
        {
            None
        } else {
            Some((p - self.centroid).length_squared() < self.near_distance_squared)
        }
    }
}

/// Receivers per task of a shot (see [`shoot`]).
///
/// No task may run long: a rayon worker with nothing to steal sleeps after some 30
/// rounds of `sched_yield`, and waking it is paid at the end of the shot. 8
/// far-field receivers are at most 128 rays at the default 16 samples. The
/// measurements that chose 8 are in ARCHITECTURE.md ("Threads").
const CHUNK_RECEIVERS: usize = 8;

/// Rays per sub-batch when one task of a shot has more than twice this many (see
/// [`shoot_chunk`]): the near field's `near_field_factor` times the rays
/// (16 by default), cast as tasks no longer than a far run's.
const SPLIT_RAYS: usize = 128;

/// What every task of one shot shares.
#[derive(Clone, Copy)]
struct ShotTask<'s> {
    caster: &'s dyn RayCaster,
    samples: &'s ShotSamples,
    /// The radiosity shot, per channel.
    shot: [f64; 3],
    /// The task's receivers, at most [`CHUNK_RECEIVERS`].
    chunk: &'s [Receiver],
    accumulation: Accumulation,
}

/// Scratch space a worker thread reuses from chunk to chunk and shot to shot.
#[derive(Debug, Default)]
struct ShotBuffers {
    rays: Vec<Ray>,
    /// The form-factor term of each ray; each receiver's rays are one run of them.
    terms: Vec<f64>,
    blocked: Vec<bool>,
}

thread_local! {
    /// Each worker's [`ShotBuffers`]: kept for the thread's life, so that a shot's
    /// many small tasks do not each grow fresh vectors.
    static SHOT_BUFFERS: std::cell::RefCell<ShotBuffers> = std::cell::RefCell::new(ShotBuffers::default());
}

/// Shoots radiosity `shot` from the shooter of `samples` to every receiver: writes
/// each receiver's gain into `receipts.gains`, adds it to `receipts.radiosity`,
/// returns the rays cast.
pub(crate) fn shoot(
    receivers: &[Receiver],
    accumulation: Accumulation,
    caster: &dyn RayCaster,
    samples: &ShotSamples,
    shot: [f64; 3],
    receipts: &mut Receipts,
) -> u64 {
    let (gains, radiosity) = (receipts.gains.as_mut_slice(), receipts.radiosity.as_mut_slice());
    // Fixed runs of receivers, one task each, whatever the thread count (a run
    // with near-field receivers shares out its casting, see `shoot_chunk`), and
    // all the per-shot work is inside this one parallel region, so that no worker
    // idles long enough between shots to fall asleep.
    receivers
        .par_chunks(CHUNK_RECEIVERS)
        .zip(gains.par_chunks_mut(CHUNK_RECEIVERS))
        .zip(radiosity.par_chunks_mut(CHUNK_RECEIVERS))
        .with_max_len(1)
        .map(|((chunk, chunk_gains), chunk_radiosity)| {
            let task = ShotTask { caster, samples, shot, chunk, accumulation };
            // While this thread waits on its own near-field sub-tasks (or inside a
            // caster that enters rayon) it may start another task of the shot with
            // the buffers borrowed: that task gets fresh ones.
            SHOT_BUFFERS.with(|cell| match cell.try_borrow_mut() {
                Ok(mut buffers) => shoot_chunk(&task, &mut buffers, chunk_gains, chunk_radiosity),
                Err(_) => shoot_chunk(&task, &mut ShotBuffers::default(), chunk_gains, chunk_radiosity),
            })
        })
        .sum()
}

/// One task of [`shoot`]: writes the gains of `task.chunk`'s receivers
/// into `gains`, adds them to `radiosity` (both as long as the chunk), returns the
/// rays cast.
fn shoot_chunk(task: &ShotTask, buffers: &mut ShotBuffers, gains: &mut [[f64; 3]], radiosity: &mut [[f64; 3]]) -> u64 {
    let ShotTask { caster, samples, shot, chunk, accumulation } = *task;
    let n_s = samples.normal;
    let ShotBuffers { rays, terms, blocked } = buffers;
    rays.clear();
    terms.clear();
    // Where each receiver's run of rays ends.
    let mut run_ends = [0usize; CHUNK_RECEIVERS];
    for (r, run_end) in chunk.iter().zip(&mut run_ends) {
        let (ends, points, delta_area) = match samples.field_of(r) {
            None => (&[][..], &[][..], 0.0),
            Some(true) => (&samples.near[..], &samples.near_points[..], samples.near_area),
            Some(false) => (&samples.far[..], &samples.far_points[..], samples.far_area),
        };
        let origin = r.point.endpoint();
        rays.reserve(ends.len());
        terms.reserve(ends.len());
        for (s, point) in ends.iter().zip(points) {
            // The kernel on the true points; the offset ends only carry the ray
            // (offsets grow with coordinate magnitude, and would tilt the cosines
            // of a vertex on a huge element by offset/distance).
            let d_true = *point - r.point.position;
            let r2 = d_true.length_squared();
            let inverse_length = 1.0 / r2.sqrt();
            let cos_receiver = d_true.dot(r.point.normal) * inverse_length;
            let cos_shooter = -d_true.dot(n_s) * inverse_length;
            let term = disk_term(cos_receiver, cos_shooter, r2, delta_area);
            if term > 0.0 {
                // 1/|d_true| for 1/|d|: they differ by the offsets, ~1e-6 relative,
                // and only scale the ends' guard distances.
                rays.push(segment(&origin, s, s.point - origin.point, inverse_length));
                terms.push(term);
            }
        }
        *run_end = rays.len();
    }
    blocked.clear();
    blocked.resize(rays.len(), false);
    if rays.len() > 2 * SPLIT_RAYS {
        // A run of near-field receivers casts many times a far run's rays: share them
        // out, or the thread that drew this run is still casting when the others finish.
        rays.par_chunks(SPLIT_RAYS)
            .zip(blocked.par_chunks_mut(SPLIT_RAYS))
            .with_max_len(1)
            .for_each(|(rays, blocked)| caster.occluded(rays, blocked));
    } else {
        caster.occluded(rays, blocked);
    }
    let mut run_start = 0;
    for (((r, &run_end), gain), b) in chunk.iter().zip(&run_ends).zip(gains.iter_mut()).zip(radiosity.iter_mut()) {
        let mut f = 0.0;
        for (term, &blocked) in terms[run_start..run_end].iter().zip(&blocked[run_start..run_end]) {
            if !blocked {
                f += term;
            }
        }
        run_start = run_end;
        *gain = vertex_gain(r.reflectance, shot, f);
        for c in 0..3 {
            b[c] = accumulation.store(b[c] + gain[c]);
        }
    }
    rays.len() as u64
}
