//! Visibility of a shooter from a receiver, estimated with rays spent where they
//! can change the answer (docs/method.md, "Visibility where it matters").
//!
//! The unoccluded form factor F is exact ([`crate::form_factor::point_to_triangle`]);
//! what rays estimate is the visible fraction V, weighted by the point kernel
//! cos θ_R cos θ_E / r² of each sample, so that F·V is exact when the shooter is
//! wholly visible or wholly hidden. How many rays a receiver gets follows its
//! *share* of the shot: the power it receives unoccluded, F · A_v (by reciprocity
//! A_E F(E → v)), over the mean of that power among the receivers that see the
//! shooter at all.
//!
//! | share | rays |
//! |---|---|
//! | F = 0 (behind the shooter, or the shooter below the horizon) | none |
//! | below [`SINGLE_SHARE`] (¼) | one |
//! | below [`PAIR_SHARE`] (1) | a pilot of two (in two quarters of the shooter); every sample if they disagree |
//! | below [`FULL_SHARE`] (64) | a pilot of four (one in each quarter); every sample if they disagree |
//! | from [`FULL_SHARE`] | every sample |
//!
//! Every decision depends on the geometry and the shot's samples, never on which
//! thread does the work.

use espelho_raycast::{Ray, RayCaster};
use serde::{Deserialize, Serialize};

/// Below this share one ray decides a receiver's visibility of the shooter.
///
/// Measured on the built-in scene at residual 1e-3 (docs/first-pass.md): with every
/// sample everywhere (`--visibility full`, 160 million rays) two seeds differ at the
/// vertices by 0.11% on the mean and 0.58% at the 95th percentile; with these
/// thresholds (25 million rays) by 0.29% and 1.5%; with one ray below the mean and
/// the four-ray pilot above (19 million) by 0.44% and 2.2%; with the four-ray pilot
/// everywhere (45 million) by 0.19% and 1.0%. The image error against the path tracer
/// is the same in all of them: the mesh, not the visibility, sets it.
pub const SINGLE_SHARE: f64 = 0.25;
/// Below this share (less than the mean among the receivers that see the shooter)
/// the pilot is two rays.
pub const PAIR_SHARE: f64 = 1.0;
/// From this share on a receiver takes every sample at once (the near field: a
/// thin occluder between a receiver and a shooter this close could slip between
/// the pilot's four rays).
pub const FULL_SHARE: f64 = 64.0;
/// The pilot's size: one sample in each quarter of the shooter's midpoint subdivision.
pub const PILOT: usize = 4;

/// How visibility rays are spent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum VisibilityMode {
    /// By the receiver's share of the shot (the table in docs/method.md).
    #[default]
    Adaptive,
    /// Every sample for every receiver that sees the shooter: the yardstick.
    Full,
}

impl VisibilityMode {
    pub fn name(self) -> &'static str {
        match self {
            VisibilityMode::Adaptive => "adaptive",
            VisibilityMode::Full => "full",
        }
    }
}

impl std::fmt::Display for VisibilityMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How many (receiver, shooter) pairs took each number of rays, summed over shots.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct VisibilityCounts {
    pub single: u64,
    /// Pilots whose rays agreed, and those that went on to every sample.
    pub pilot_agreed: u64,
    pub pilot_refined: u64,
    pub full: u64,
    /// Groups of receivers that took a shot as one ([`crate::groups`]), and groups that
    /// could have but whose probes disagreed, so that their receivers took it one by one
    /// (and are counted above).
    pub groups_whole: u64,
    pub groups_split: u64,
    /// Receivers that took a faint shot one by one, their rays stopped at a pilot of
    /// four ([`crate::groups`]); each is counted by its plan above as well (a pilot
    /// that disagreed, as refined).
    pub faint: u64,
}

impl VisibilityCounts {
    pub(crate) fn add(&mut self, other: &VisibilityCounts) {
        self.single += other.single;
        self.pilot_agreed += other.pilot_agreed;
        self.pilot_refined += other.pilot_refined;
        self.full += other.full;
        self.groups_whole += other.groups_whole;
        self.groups_split += other.groups_split;
        self.faint += other.faint;
    }
}

/// What a pair's first round of rays is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Plan {
    Single,
    /// The first this many samples (one per quarter of the shooter, in random
    /// quarters), then every sample if they disagree.
    Pilot(usize),
    Full,
}

/// The plan for a pair of `share`.
pub(crate) fn plan(mode: VisibilityMode, share: f64) -> Plan {
    if mode == VisibilityMode::Full || share >= FULL_SHARE {
        Plan::Full
    } else if share >= PAIR_SHARE {
        Plan::Pilot(PILOT)
    } else if share >= SINGLE_SHARE {
        Plan::Pilot(2)
    } else {
        Plan::Single
    }
}

/// What a patch's disagreeing pilot of share one goes on to, in element shooters'
/// sample sets.
///
/// Measured on the built-in scene at residual 1e-3 (`tests/patches.rs`, area-weighted
/// vertex difference between two seeds): going on to every sample (up to 256) cast
/// 36 000 rays a shot; one set times the share, 5 500 rays and 0.83% between seeds;
/// four sets, 13 000 rays and 0.49%; sixteen, 36 000 and 0.40%. Four is where the
/// noise stops paying for the rays; the image error against the path tracer is the
/// same in all (element shooting: 0.10% between seeds at 57 000 rays a shot).
pub const PATCH_REFINEMENT: f64 = 4.0;

/// The plan for a pair of `share` whose shooter is a patch of several elements: one
/// level up from [`plan`] (no single rays; pilots of four from a share of one); a
/// pilot that disagrees goes on to [`patch_refinement`] samples.
///
/// One ray across a whole patch misjudges partial visibility more often than across
/// an element, and it stands for the rays of several element shots. Measured on the
/// built-in scene at 128 × 128, patches of two element edges, three seeds
/// (docs/first-pass.md, "Patches"): the element plan's relMSE was 5% above element
/// shooting's; this plan's equals it, with 1.6 times the rays per shot.
pub(crate) fn patch_plan(mode: VisibilityMode, share: f64) -> Plan {
    match plan(mode, share) {
        Plan::Single => Plan::Pilot(2),
        Plan::Pilot(_) => Plan::Pilot(PILOT),
        Plan::Full => Plan::Full,
    }
}

/// How many of a patch's `samples` a disagreeing pilot of `share` goes on to:
/// [`PATCH_REFINEMENT`] times `per_element` (an element shooter's whole set) times
/// the share (at least one), at most all: the rays follow the power at stake, as
/// the plan does.
pub(crate) fn patch_refinement(share: f64, per_element: u32, samples: usize) -> u32 {
    ((PATCH_REFINEMENT * per_element as f64 * share.max(1.0)).ceil() as usize).min(samples) as u32
}

/// What one sample of a pair comes to before any ray is cast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum SampleLegs {
    /// Zero kernel (behind the receiver, say): not counted.
    Ignore,
    /// Blocked without a ray (an unfolded path that misses an aperture), of this weight.
    Blocked(f64),
    /// The rays pushed for it, all of which must be clear, of this weight.
    Cast(f64),
}

/// One (receiver, target) pair of a task: its unoccluded form factor and what its rays found.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pair {
    /// The receiver's index within the task, and the target's (an image chain; 0 for the shooter itself).
    pub(crate) slot: u32,
    pub(crate) target: u32,
    pub(crate) form_factor: f64,
    pub(crate) plan: Plan,
    /// The sample a single ray goes to.
    pub(crate) single: u32,
    /// How many samples a pilot that disagrees goes on to (all of them unless limited).
    refine_to: u32,
    clear: f64,
    blocked: f64,
}

impl Pair {
    pub(crate) fn new(slot: u32, target: u32, form_factor: f64, plan: Plan, single: u32) -> Pair {
        Pair { slot, target, form_factor, plan, single, refine_to: u32::MAX, clear: 0.0, blocked: 0.0 }
    }

    /// The pair with a pilot that disagrees going on to the first `samples` samples
    /// only (the samples after the pilot are in random order, so any first few are a
    /// uniform choice of the strata).
    pub(crate) fn refining_to(mut self, samples: u32) -> Pair {
        self.refine_to = samples;
        self
    }

    /// F · V for this pair: the unoccluded factor times the kernel-weighted visible
    /// fraction (one where no sample had weight: the part above the horizon then
    /// lies between the samples, a sliver seen at grazing incidence).
    pub(crate) fn visible_form_factor(&self) -> f64 {
        self.visible_form_factor_or(1.0)
    }

    /// [`Pair::visible_form_factor`] with `unseen` as the visible fraction where no
    /// sample had weight: zero for the method of images, where a sliver no sample
    /// reached is not known to be seen through the mirrors at all.
    pub(crate) fn visible_form_factor_or(&self, unseen: f64) -> f64 {
        let total = self.clear + self.blocked;
        self.form_factor * if total > 0.0 { self.clear / total } else { unseen }
    }
}

/// A sample's rays within a task's batch.
#[derive(Debug, Clone, Copy)]
struct Group {
    pair: u32,
    first_ray: u32,
    end_ray: u32,
    weight: f64,
}

/// A worker's scratch space for [`estimate`], reused from task to task.
#[derive(Debug, Default)]
pub(crate) struct Batch {
    rays: Vec<Ray>,
    groups: Vec<Group>,
    blocked: Vec<bool>,
}

/// Estimates the visibility of every pair of a task in at most two rounds of rays:
/// the plan's first round for all pairs in one batch, then every remaining sample of
/// the pilots whose rays disagreed, in a second. `legs(pair, sample, rays)` pushes the
/// rays of one sample of `samples` and says what it weighs. Returns the rays cast.
pub(crate) fn estimate(
    caster: &dyn RayCaster,
    batch: &mut Batch,
    pairs: &mut [Pair],
    samples: usize,
    counts: &mut VisibilityCounts,
    mut legs: impl FnMut(&Pair, usize, &mut Vec<Ray>) -> SampleLegs,
) -> u64 {
    let mut cast = 0;
    for round in 0..2 {
        batch.rays.clear();
        batch.groups.clear();
        for (index, pair) in pairs.iter_mut().enumerate() {
            let range = match (round, pair.plan) {
                (0, Plan::Single) => pair.single as usize..pair.single as usize + 1,
                (0, Plan::Pilot(k)) => 0..k.min(samples),
                (0, Plan::Full) => 0..samples,
                (1, Plan::Pilot(k)) if pair.clear > 0.0 && pair.blocked > 0.0 => {
                    k.min(samples)..(pair.refine_to as usize).min(samples)
                }
                _ => 0..0,
            };
            for sample in range {
                let first_ray = batch.rays.len() as u32;
                match legs(pair, sample, &mut batch.rays) {
                    SampleLegs::Ignore => {}
                    SampleLegs::Blocked(weight) => pair.blocked += weight,
                    SampleLegs::Cast(weight) => batch.groups.push(Group {
                        pair: index as u32,
                        first_ray,
                        end_ray: batch.rays.len() as u32,
                        weight,
                    }),
                }
            }
        }
        if !batch.groups.is_empty() {
            batch.blocked.clear();
            batch.blocked.resize(batch.rays.len(), false);
            caster.occluded(&batch.rays, &mut batch.blocked);
            cast += batch.rays.len() as u64;
            for g in &batch.groups {
                let pair = &mut pairs[g.pair as usize];
                if batch.blocked[g.first_ray as usize..g.end_ray as usize].iter().any(|&b| b) {
                    pair.blocked += g.weight;
                } else {
                    pair.clear += g.weight;
                }
            }
        }
    }
    for pair in pairs.iter() {
        match pair.plan {
            Plan::Single => counts.single += 1,
            Plan::Pilot(_) if pair.clear > 0.0 && pair.blocked > 0.0 => counts.pilot_refined += 1,
            Plan::Pilot(_) => counts.pilot_agreed += 1,
            Plan::Full => counts.full += 1,
        }
    }
    cast
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Blocks a ray when its origin's x is negative: each test sample is a ray whose
    /// origin says whether it is clear.
    struct SignCaster;

    impl RayCaster for SignCaster {
        fn name(&self) -> &'static str {
            "sign"
        }
        fn closest_hits(&self, _: &[Ray], _: espelho_raycast::Coherence, _: &mut [Option<espelho_raycast::Hit>]) {
            unreachable!("visibility casts occlusion rays only")
        }
        fn occluded(&self, rays: &[Ray], occluded: &mut [bool]) {
            for (r, o) in rays.iter().zip(occluded) {
                *o = r.origin.x < 0.0;
            }
        }
        fn stage(&self, _: espelho_raycast::Query, _: &[Ray]) -> Box<dyn espelho_raycast::StagedBatch + '_> {
            unreachable!("not benchmarked")
        }
    }

    #[test]
    fn pilots_stop_when_they_agree_and_go_on_when_they_disagree() {
        // Per pair, which of its 16 samples are blocked; every sample weighs its index + 1.
        let blocked: [&[usize]; 5] = [&[], &[1], &[10], &[0, 3, 5], &[0]];
        let plans = [Plan::Pilot(4), Plan::Pilot(4), Plan::Pilot(4), Plan::Full, Plan::Single];
        let mut pairs: Vec<Pair> =
            plans.iter().enumerate().map(|(i, &plan)| Pair::new(i as u32, 0, 0.5, plan, 0)).collect();
        let mut counts = VisibilityCounts::default();
        let mut batch = Batch::default();
        let cast = estimate(&SignCaster, &mut batch, &mut pairs, 16, &mut counts, |pair, i, rays| {
            let x = if blocked[pair.slot as usize].contains(&i) { -1.0 } else { 1.0 };
            rays.push(Ray { origin: glam::Vec3::new(x, 0.0, 0.0), direction: glam::Vec3::X, t_min: 0.0, t_max: 1.0 });
            SampleLegs::Cast(i as f64 + 1.0)
        });
        // Clear pilot: 4 rays, all visible. Disagreeing pilot: all 16, sample 1 (weight 2)
        // of 136 blocked. A miss outside the pilot: 4 rays, taken as visible. Full: 16.
        // Single: sample 0, blocked.
        assert_eq!(cast, 4 + 16 + 4 + 16 + 1);
        let f: Vec<f64> = pairs.iter().map(Pair::visible_form_factor).collect();
        assert_eq!(f[0], 0.5);
        assert!((f[1] - 0.5 * 134.0 / 136.0).abs() < 1e-15, "{}", f[1]);
        assert_eq!(f[2], 0.5);
        assert!((f[3] - 0.5 * (136.0 - 1.0 - 4.0 - 6.0) / 136.0).abs() < 1e-15, "{}", f[3]);
        assert_eq!(f[4], 0.0);
        assert_eq!(
            counts,
            VisibilityCounts { single: 1, pilot_agreed: 2, pilot_refined: 1, full: 1, ..Default::default() }
        );
        // Samples blocked without a ray count against, and weightless ones not at all.
        let mut pairs = vec![Pair::new(0, 0, 1.0, Plan::Full, 0)];
        let cast = estimate(&SignCaster, &mut batch, &mut pairs, 4, &mut counts, |_, i, rays| match i {
            0 => SampleLegs::Ignore,
            1 => SampleLegs::Blocked(1.0),
            _ => {
                rays.push(Ray { origin: glam::Vec3::X, direction: glam::Vec3::X, t_min: 0.0, t_max: 1.0 });
                SampleLegs::Cast(1.0)
            }
        });
        assert_eq!(cast, 2);
        assert!((pairs[0].visible_form_factor() - 2.0 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn the_plan_follows_the_share() {
        assert_eq!(plan(VisibilityMode::Adaptive, 100.0), Plan::Full);
        assert_eq!(plan(VisibilityMode::Adaptive, 1.0), Plan::Pilot(PILOT));
        assert_eq!(plan(VisibilityMode::Adaptive, 0.5), Plan::Pilot(2));
        assert_eq!(plan(VisibilityMode::Adaptive, 0.1), Plan::Single);
        assert_eq!(plan(VisibilityMode::Full, 0.1), Plan::Full);
    }
}
