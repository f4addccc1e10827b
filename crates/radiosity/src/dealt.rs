//! One shot shared among the ranks of a job ([`crate::Solver::with_ranks`]): the
//! receivers dealt to the ranks in blocks ([`Dealt`]), each rank's form factors and
//! gains for its own blocks, and the exchange that leaves every rank holding the
//! whole shot, bit for bit as one process would have made it.

use espelho_cluster::{Dealt, Ranks};
use rayon::prelude::*;

use crate::groups::GROUP_RECEIVERS;
use crate::receivers::{Receipts, Receiver};
use crate::settings::Accumulation;
use crate::shoot::{
    add_casts, node_runs, share_scale, shoot_into, unoccluded_parts, Grouping, Held, ShotFactors, ShotSamples,
    ShotTask, UNOCCLUDED_CHUNK,
};
use crate::visibility::VisibilityCounts;

/// Receivers per block dealt to a rank: a whole number of the chunks the one
/// process works in ([`UNOCCLUDED_CHUNK`], and the shot's own), so that each
/// chunk is the same work whoever does it.
pub(crate) const RANK_BLOCK: usize = 16 * UNOCCLUDED_CHUNK;

// A rank's blocks hold whole groups of receivers, so each group's choice is its owner's alone.
const _: () = assert!(RANK_BLOCK % GROUP_RECEIVERS == 0);
// And whole runs of links read after a shot (crate::links::read_links).
const _: () = assert!(RANK_BLOCK % crate::shoot::LINK_RUN == 0);

/// The receivers of a shared solve as `ranks` deal them.
pub(crate) fn dealt(receivers: usize, ranks: &dyn Ranks) -> Dealt {
    Dealt::new(receivers, RANK_BLOCK, ranks)
}

/// [`crate::shoot::unoccluded`] for this rank's blocks (the others' form factors
/// are left alone), with the share scale of every rank's, summed chunk by chunk
/// in receiver order.
pub(crate) fn unoccluded_dealt(
    dealt: &Dealt,
    ranks: &dyn Ranks,
    receivers: &[Receiver],
    samples: &ShotSamples,
    factors: &mut ShotFactors,
    grouping: Option<(&Grouping, &[[f64; 3]])>,
) -> f64 {
    let ShotFactors { form_factors, sent, nodes, grouped, .. } = factors;
    let node_blocks = node_runs(nodes, RANK_BLOCK, receivers.len().div_ceil(RANK_BLOCK));
    let own: Vec<(f64, u64)> = receivers
        .par_chunks(RANK_BLOCK)
        .zip(form_factors.par_chunks_mut(RANK_BLOCK))
        .zip(sent.par_chunks_mut(RANK_BLOCK))
        .zip(node_blocks)
        .zip(grouped.par_chunks_mut(RANK_BLOCK / GROUP_RECEIVERS))
        .enumerate()
        .filter(|(b, _)| dealt.owns(*b))
        .flat_map_iter(|(b, ((((r, f), s), n), g))| {
            let first = b * RANK_BLOCK;
            let grouping =
                grouping.map(|(grouping, held)| Held { grouping, first, radiosity: &held[first..first + r.len()] });
            unoccluded_parts(r, samples, f, s, n, grouping, g)
        })
        .collect();
    let power: Vec<f64> = own.iter().map(|p| p.0).collect();
    let seen: Vec<u64> = own.iter().map(|p| p.1).collect();
    // The parts are per chunk: blocks of RANK_BLOCK / UNOCCLUDED_CHUNK of them.
    let chunks =
        Dealt { count: receivers.len().div_ceil(UNOCCLUDED_CHUNK), block: RANK_BLOCK / UNOCCLUDED_CHUNK, ..*dealt };
    let power = chunks.reassemble(&ranks.all_gather_f64(&power), 1);
    let seen = chunks.reassemble(&ranks.all_gather_u64(&seen), 1);
    share_scale(power.into_iter().zip(seen))
}

/// [`crate::shoot::shoot`] by every rank to its own blocks, then exchanged: every
/// rank gets the others' gains and adds them to their radiosity as their own rank
/// did. Returns every rank's rays and counts.
pub(crate) fn shoot_dealt(
    dealt: &Dealt,
    ranks: &dyn Ranks,
    receivers: &[Receiver],
    factors: &mut ShotFactors,
    task: &ShotTask,
    receipts: &mut Receipts,
) -> (u64, VisibilityCounts) {
    let ShotFactors { form_factors, sent, grouped, .. } = factors;
    let accumulation = task.accumulation;
    let (rays, c) = receivers
        .par_chunks(RANK_BLOCK)
        .zip(form_factors.par_chunks(RANK_BLOCK))
        .zip(sent.par_chunks(RANK_BLOCK))
        .zip(grouped.par_chunks(RANK_BLOCK / GROUP_RECEIVERS))
        .zip(receipts.gains.par_chunks_mut(RANK_BLOCK))
        .zip(receipts.radiosity.par_chunks_mut(RANK_BLOCK))
        .enumerate()
        .filter(|(b, _)| dealt.owns(*b))
        .map(|(_, (((((r, f), s), grouped), g), b))| shoot_into(r, f, s, grouped, task, g, b))
        .reduce(|| (0, VisibilityCounts::default()), add_casts);
    exchange_gains(dealt, ranks, receipts, accumulation);
    let sum = ranks.all_sum_u64(&[
        rays,
        c.single,
        c.pilot_agreed,
        c.pilot_refined,
        c.full,
        c.groups_whole,
        c.groups_split,
        c.faint,
    ]);
    let counts = VisibilityCounts {
        single: sum[1],
        pilot_agreed: sum[2],
        pilot_refined: sum[3],
        full: sum[4],
        groups_whole: sum[5],
        groups_split: sum[6],
        faint: sum[7],
    };
    (sum[0], counts)
}

/// Every rank's gains of its own blocks to every rank: each takes the others' and
/// adds them to their radiosity as their own rank did.
pub(crate) fn exchange_gains(dealt: &Dealt, ranks: &dyn Ranks, receipts: &mut Receipts, accumulation: Accumulation) {
    // Only this rank's blocks are copied out, not the whole gains.
    let own: Vec<f64> = dealt.own(&receipts.gains, 1).into_iter().flatten().collect();
    let all = dealt.reassemble(&ranks.all_gather_f64(&own), 3);
    let blocks = dealt.count.div_ceil(dealt.block);
    for b in (0..blocks).filter(|&b| !dealt.owns(b)) {
        for i in dealt.block_range(b) {
            let g = [all[3 * i], all[3 * i + 1], all[3 * i + 2]];
            receipts.gains[i] = g;
            let radiosity = &mut receipts.radiosity[i];
            for ch in 0..3 {
                radiosity[ch] = accumulation.store(radiosity[ch] + g[ch]);
            }
        }
    }
}
