//! One iteration of stochastic Jacobi radiosity with incremental shooting
//! \[NFKP94\] (Neumann, Feda, Kopp, Purgathofer, "A new stochastic radiosity
//! method for highly complex scenes", EGWR 1994; Bekaert, *Hierarchical and
//! stochastic algorithms for radiosity*, 1999, §6.3): every element shoots its
//! unshot radiosity at once, by rays of one power, each left where it first lands
//! on a diffuse surface, by way of any mirrors on the way.
//!
//! Element `e` holds unshot power `Φ_e = ΔB_e A_e` (summed over channels for the
//! count). With the pass's ray power `φ`, it sends `x_e = Φ_e / φ` rays on average:
//! `⌊x_e⌋`, and one more with probability `x_e − ⌊x_e⌋` (stochastic rounding), each
//! carrying `ΔB_e A_e / x_e` per channel. So every ray carries about the same power,
//! what an element sends is unbiased for what it holds, and an element holding less
//! than a ray's worth sends one ray or none: the iteration's cost follows the light,
//! not the number of elements, and the walk ends by itself when nothing is left,
//! with no truncation (a light-tracing estimator over the mesh's hat functions).
//!
//! Each ray leaves a uniform point of its element in a cosine-distributed direction.
//! At a mirror's front face it is reflected about the mirror's normal and its power
//! scaled by ρ_s, up to the mirror depth (then it is lost, and counted); at a diffuse
//! element's front face its three vertices take it by the hit's barycentric weights,
//! each as radiosity over the area it stands for, times its reflectance:
//! `ΔB_v += ρ_v Φ_ray w_v / A_v`. A back face or the
//! open sky takes it and it is gone.
//!
//! **Rays that start inside something.** Where an element lies partly under another
//! object (a table's foot on a floor that contact lines did not cut, furniture that
//! intersects as modelled), a ray from its covered part starts inside that object and
//! meets its back face at once; the light the element holds came to its visible part
//! and would be lost. So a ray from an element whose first hit is a back face closer
//! than the element's longest edge is launched again from a new point and direction
//! of the same element, up to [`LAUNCHES`] times (then it is lost at the back face):
//! the element sends its light from its visible part. This is an approximation: a
//! ray from a visible point that meets a one-sided face from behind that close (the
//! inside of an open, one-sided object right beside it) is sent again instead of
//! absorbed. On the Conference Room a ray from an element met a back face within 10
//! units (its elements are up to 150) for 1% of the emitted power.
//!
//! The error it adds is noise only, unbiased for each vertex's hat-function mean of
//! the irradiance (not its point value): the noise falls as 1/√N in the rays, and the
//! hat-function mean differs from the point value by the mesh's discretisation error,
//! which falls with the element size.
//!
//! Every ray's stream is keyed by the seed, the iteration's key and the ray's index,
//! and the gains are added in the rays' order: the same whatever the thread count.

use espelho_raycast::offset::{ray_from, SurfacePoint};
use espelho_raycast::sampling::{cosine_ray_from_element, Sampler};
use espelho_raycast::{Coherence, Hit, Ray, RayCaster};
use espelho_scene::Mesh;
use glam::DVec3;
use rayon::prelude::*;

use crate::receivers::Receivers;

/// Rays per task of an iteration.
const CHUNK: usize = 1024;

/// Most rays of an iteration in flight at once (a ray, its power and what it
/// found are about 80 bytes).
const BATCH: usize = 1 << 20;

/// The stream purpose of the rays' origins and directions.
const RAY_STREAM: u64 = 0x4a41_434f_4249_5259;

/// The stream purpose of a ray launched again from its element (the attempt is added).
const RELAUNCH_STREAM: u64 = 0x4a41_434f_4249_524c;

/// Launches of a ray from its element before a back face right beside it takes it
/// (module doc, "Rays that start inside something").
const LAUNCHES: u32 = 4;

/// The stream purpose of each element's stochastic rounding.
const COUNT_STREAM: u64 = 0x4a41_434f_4249_434e;

/// What one iteration needs of the scene.
#[derive(Clone, Copy)]
pub(crate) struct Walk<'a> {
    pub(crate) mesh: &'a Mesh,
    pub(crate) receivers: &'a Receivers,
    pub(crate) caster: &'a dyn RayCaster,
    /// Most mirror reflections along a ray; `None` where mirrors only block (`--mirrors off`).
    pub(crate) mirror_depth: Option<u32>,
    pub(crate) seed: u64,
    /// Each element's rays per unit of power, relative to the others (its shooting
    /// importance, [`super::importance`]); `None`: the same for every element.
    pub(crate) weights: Option<&'a [f64]>,
}

/// What an iteration cast and lost.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct IterationCounts {
    /// Rays sent from elements, and segments traced (a reflection traces one more).
    pub(crate) rays: u64,
    pub(crate) segments: u64,
    /// Rays stopped at the mirror depth, with their power still on them.
    pub(crate) at_depth_cap: u64,
    /// Where the rays' power went (summed over channels).
    pub(crate) power: PowerBalance,
}

/// Where the power of a set of rays went, summed over channels: what a walk's light
/// balance is made of ([`crate::solution::LightBalance`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PowerBalance {
    /// Arrived at diffuse front faces, and of that what they reflect (ρΦ).
    pub(crate) landed: f64,
    pub(crate) reflected: f64,
    /// Met nothing (left an open scene), met a back face, absorbed by mirrors
    /// ((1 − ρ_s)Φ, or all of it under `--mirrors off`), stopped at the mirror depth,
    /// and landed on a buried element.
    pub(crate) escaped: f64,
    pub(crate) back_faces: f64,
    pub(crate) mirrors: f64,
    pub(crate) depth_cap: f64,
    pub(crate) buried: f64,
}

impl PowerBalance {
    pub(crate) fn add(&mut self, other: &PowerBalance) {
        self.landed += other.landed;
        self.reflected += other.reflected;
        self.escaped += other.escaped;
        self.back_faces += other.back_faces;
        self.mirrors += other.mirrors;
        self.depth_cap += other.depth_cap;
        self.buried += other.buried;
    }
}

/// A ray in flight, what it carries, and, until it first reflects, the element it
/// left, its index and its launch (to launch it again: module doc).
#[derive(Debug, Clone, Copy)]
struct Flight {
    ray: Ray,
    power: [f64; 3],
    from: Option<(u32, u64, u32)>,
    /// The element it left (kept past reflections, for [`Walk::gather`]).
    source: u32,
    reflections: u32,
}

/// Where a ray came to rest on a diffuse element, and what it carried there.
#[derive(Debug, Clone, Copy)]
struct Landing {
    element: u32,
    u: f32,
    v: f32,
    power: [f64; 3],
    source: u32,
}

/// How many rays each element sends at ray power `ray_power` (channels summed):
/// `⌊x_e⌋`, plus one with probability `x_e − ⌊x_e⌋`, where `x_e = q_e Φ_e / φ` with
/// `q_e` the element's weight (1 without `weights`); and the `x_e` themselves,
/// which set each ray's power (`Φ_e / x_e`, so what an element sends stays unbiased
/// whatever its weight). Deterministic in `(seed, key)`.
fn ray_counts(
    mesh: &Mesh,
    unshot: &[[f64; 3]],
    weights: Option<&[f64]>,
    ray_power: f64,
    (seed, key): (u64, u64),
) -> (Vec<u64>, Vec<f64>) {
    unshot
        .iter()
        .zip(&mesh.elements)
        .enumerate()
        .map(|(e, (b, element))| {
            let q = weights.map_or(1.0, |w| w[e]);
            let x = q * (b[0] + b[1] + b[2]) * element.area / ray_power;
            if x.is_nan() || x <= 0.0 {
                return (0, 0.0);
            }
            let whole = x.floor();
            let extra = Sampler::new(seed ^ COUNT_STREAM, key, e as u64).uniform() < x - whole;
            (whole as u64 + u64::from(extra), x)
        })
        .unzip()
}

impl Walk<'_> {
    /// Shoots every element's `unshot` radiosity by rays of power `ray_power`
    /// (module doc), adding each receiver's gain into `gains` (which the caller
    /// zeroes). `key` names the iteration in the random streams.
    pub(crate) fn iterate(
        &self,
        unshot: &[[f64; 3]],
        ray_power: f64,
        key: u64,
        gains: &mut [[f64; 3]],
    ) -> IterationCounts {
        let (counts, expected) = ray_counts(self.mesh, unshot, self.weights, ray_power, (self.seed, key));
        // Each element's first ray, and the total.
        let mut first = Vec::with_capacity(counts.len());
        let mut n = 0u64;
        for &count in &counts {
            first.push(n);
            n += count;
        }
        let mut total = IterationCounts { rays: n, ..IterationCounts::default() };
        for start in (0..n).step_by(BATCH) {
            let end = (start + BATCH as u64).min(n);
            let chunks: Vec<(Vec<Landing>, IterationCounts)> = (start as usize..end as usize)
                .into_par_iter()
                .chunks(CHUNK)
                .map(|indices| {
                    let rays = indices
                        .iter()
                        .map(|&i| {
                            let i = i as u64;
                            let e = first.partition_point(|&f| f <= i) - 1;
                            let power = unshot[e].map(|b| b * self.mesh.elements[e].area / expected[e]);
                            self.launch(e, power, key, (i, 0))
                        })
                        .collect();
                    self.trace(rays, key)
                })
                .collect();
            for (landings, counts) in chunks {
                total.segments += counts.segments;
                total.at_depth_cap += counts.at_depth_cap;
                total.power.add(&counts.power);
                self.deposit(&landings, gains, &mut total.power);
            }
        }
        total
    }

    /// Ray `i` of iteration `key`, from a uniform point of element `e`, carrying
    /// `power`: its `attempt`-th launch (0 the first).
    fn launch(&self, e: usize, power: [f64; 3], key: u64, (i, attempt): (u64, u32)) -> Flight {
        let mut rng = match attempt {
            0 => Sampler::new(self.seed ^ RAY_STREAM, key, i),
            k => Sampler::new(self.seed ^ RELAUNCH_STREAM ^ k as u64, key, i),
        };
        let ray = cosine_ray_from_element(self.mesh, e, &mut rng);
        Flight { ray, power, from: Some((e as u32, i, attempt)), source: e as u32, reflections: 0 }
    }

    /// Whether `flight`, which met a back face at `t`, left its element from under
    /// something and is launched again (module doc): its launch again, if so.
    fn relaunched(&self, flight: &Flight, t: f32, key: u64) -> Option<Flight> {
        let (e, i, attempt) = flight.from?;
        let [a, b, c] = self.mesh.corners(&self.mesh.elements[e as usize]);
        let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
        ((t as f64) < longest && attempt + 1 < LAUNCHES)
            .then(|| self.launch(e as usize, flight.power, key, (i, attempt + 1)))
    }

    /// Follows `flights` to their first diffuse front face, reflecting them off
    /// mirrors up to the mirror depth: where they came to rest, in a fixed order
    /// (each wave's in the rays' order, the rays of later waves after).
    fn trace(&self, mut flights: Vec<Flight>, key: u64) -> (Vec<Landing>, IterationCounts) {
        let attributes = &self.mesh.attributes;
        let mut landings = Vec::with_capacity(flights.len());
        let mut counts = IterationCounts::default();
        let mut hits: Vec<Option<Hit>> = Vec::new();
        while !flights.is_empty() {
            let segments: Vec<Ray> = flights.iter().map(|f| f.ray).collect();
            hits.clear();
            hits.resize(segments.len(), None);
            self.caster.closest_hits(&segments, Coherence::Incoherent, &mut hits);
            counts.segments += segments.len() as u64;
            let mut next = Vec::new();
            for (flight, hit) in flights.iter().zip(&hits) {
                let (power, total) = (flight.power, flight.power.iter().sum::<f64>());
                let Some(hit) = *hit else {
                    counts.power.escaped += total;
                    continue;
                };
                let e = hit.element as usize;
                let normal = attributes.normal[e];
                let d = flight.ray.direction.as_dvec3();
                if d.dot(normal) >= 0.0 {
                    // A back face takes it, unless it left from under something.
                    match self.relaunched(flight, hit.t, key) {
                        Some(again) => next.push(again),
                        None => counts.power.back_faces += total,
                    }
                    continue;
                }
                let Some(rho) = attributes.mirror_reflectance(e) else {
                    landings.push(Landing { element: hit.element, u: hit.u, v: hit.v, power, source: flight.source });
                    continue;
                };
                match self.mirror_depth {
                    None => counts.power.mirrors += total,
                    Some(depth) if flight.reflections >= depth => {
                        counts.at_depth_cap += 1;
                        counts.power.depth_cap += total;
                    }
                    Some(_) => {
                        let kept = [0, 1, 2].map(|c| power[c] * rho[c]);
                        counts.power.mirrors += total - kept.iter().sum::<f64>();
                        let ray = self.reflected(e, &hit, d);
                        next.push(Flight {
                            ray,
                            power: kept,
                            from: None,
                            source: flight.source,
                            reflections: flight.reflections + 1,
                        });
                    }
                }
            }
            flights = next;
        }
        (landings, counts)
    }

    /// The adjoint of an iteration: for every element that receives, the mean over
    /// `rays` cosine rays from it (launched as a shot's rays are) of `value` at the
    /// diffuse element each lands on, times the mean reflectance of the mirrors on its
    /// way; zero where it escapes, meets a back face or lands on a buried element;
    /// and the mean of its square. Also the segments traced. `key` names the gather
    /// in the random streams.
    pub(crate) fn gather(&self, value: &[f64], rays: u32, key: u64) -> (Vec<[f64; 2]>, u64) {
        let shooters: Vec<usize> =
            (0..self.mesh.elements.len()).filter(|&e| self.receivers.of_element[e].is_some()).collect();
        let per_chunk = (CHUNK / rays.max(1) as usize).max(1);
        let parts: Vec<(Vec<(u32, f64)>, u64)> = shooters
            .par_chunks(per_chunk)
            .map(|elements| {
                let flights = elements
                    .iter()
                    .flat_map(|&e| (0..rays).map(move |j| (e, e as u64 * rays as u64 + j as u64)))
                    .map(|(e, i)| self.launch(e, [1.0 / 3.0; 3], key, (i, 0)))
                    .collect();
                let (landings, counts) = self.trace(flights, key);
                let found = landings
                    .iter()
                    .filter(|l| self.receivers.of_element[l.element as usize].is_some())
                    .map(|l| (l.source, value[l.element as usize] * l.power.iter().sum::<f64>()))
                    .collect();
                (found, counts.segments)
            })
            .collect();
        let mut gathered = vec![[0.0; 2]; value.len()];
        let mut segments = 0;
        for (found, traced) in parts {
            segments += traced;
            for (e, x) in found {
                gathered[e as usize][0] += x / rays as f64;
                gathered[e as usize][1] += x * x / rays as f64;
            }
        }
        (gathered, segments)
    }

    /// The ray that leaves mirror element `e` where `hit` met it, travelling along
    /// `d` reflected about the mirror's normal.
    fn reflected(&self, e: usize, hit: &Hit, d: DVec3) -> Ray {
        let normal = self.mesh.attributes.normal[e];
        let point = SurfacePoint {
            position: self.mesh.point_at(e, hit.u, hit.v),
            normal,
            scale: self.mesh.attributes.scale[e],
        };
        ray_from(&point, d - 2.0 * d.dot(normal) * normal)
    }

    /// Adds each landing's power to its element's three receivers' `gains` by its
    /// barycentric weights: `ΔB_v += ρ_v Φ w_v / A_v`; and to `balance`.
    fn deposit(&self, landings: &[Landing], gains: &mut [[f64; 3]], balance: &mut PowerBalance) {
        for landing in landings {
            let total: f64 = landing.power.iter().sum();
            // A buried element takes nothing ([`super::buried`]).
            let Some(at) = self.receivers.of_element[landing.element as usize] else {
                balance.buried += total;
                continue;
            };
            balance.landed += total;
            let rho = self.receivers.list[at[0] as usize].reflectance;
            balance.reflected += (0..3).map(|c| rho[c] * landing.power[c]).sum::<f64>();
            let (u, v) = (landing.u as f64, landing.v as f64);
            for (r, w) in at.into_iter().zip([1.0 - u - v, u, v]) {
                let receiver = &self.receivers.list[r as usize];
                for (c, gain) in gains[r as usize].iter_mut().enumerate() {
                    *gain += receiver.reflectance[c] * landing.power[c] * w / receiver.area;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stochastic_rounding_is_unbiased_and_sends_the_whole_part() {
        use espelho_scene::builder::ObjBuilder;
        use espelho_scene::MeshSettings;
        let mut obj = ObjBuilder::default();
        obj.polygon("w", &espelho_scene::builder::horizontal_rect(0.0, 1.0, 0.0, 1.0, 0.0, false));
        let scene = obj.scene("newmtl w\nKd 0.5 0.5 0.5\nKe 1 1 1\n");
        let mesh = Mesh::build(&scene, &MeshSettings::elements(1.0, 1.0));
        let unshot = vec![[0.7, 0.0, 0.0]; mesh.elements.len()];
        let x: Vec<f64> = mesh.elements.iter().map(|e| 0.7 * e.area / 0.1).collect();
        let trials = 20_000u64;
        let mut sums = vec![0u64; mesh.elements.len()];
        for key in 0..trials {
            let (counts, expected) = ray_counts(&mesh, &unshot, None, 0.1, (3, key));
            for (e, &n) in counts.iter().enumerate() {
                assert_eq!(expected[e], x[e]);
                assert!(n == x[e].floor() as u64 || n == x[e].floor() as u64 + 1, "{n} rays for {}", x[e]);
                sums[e] += n;
            }
        }
        for (e, &s) in sums.iter().enumerate() {
            let mean = s as f64 / trials as f64;
            let frac = x[e] - x[e].floor();
            // The extra ray is a Bernoulli trial: within four of its standard errors.
            let bound = 4.0 * (frac * (1.0 - frac) / trials as f64).sqrt() + 1e-12;
            assert!((mean - x[e]).abs() <= bound, "element {e}: {mean} rays on average, expected {}", x[e]);
        }
    }
}
