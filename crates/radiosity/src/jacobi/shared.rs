//! Walks shared among the ranks of a job: in each round every rank runs one walk,
//! rank r the walk of index `round × ranks + r`, and every rank receives every walk
//! of the round, in index order. Every rank then adds the same walks in the same
//! order, so the solution is the one process's bit for bit whatever the rank count
//! (walks past the one that meets the noise target are cast and dropped).

use espelho_cluster::Ranks;

use super::walk::PowerBalance;
use super::WalkResult;

/// The values of a [`PowerBalance`] in a fixed order.
fn power_values(p: &PowerBalance) -> [f64; 7] {
    [p.landed, p.reflected, p.escaped, p.back_faces, p.mirrors, p.depth_cap, p.buried]
}

fn power_from(v: &[f64]) -> PowerBalance {
    PowerBalance {
        landed: v[0],
        reflected: v[1],
        escaped: v[2],
        back_faces: v[3],
        mirrors: v[4],
        depth_cap: v[5],
        buried: v[6],
    }
}

/// Every rank's walk of the round, in rank order (`mine` is this rank's). A walk
/// from another rank comes without what it left unshot (zeros): only a walk that
/// ended is ever added, and an unfinished first walk is shown by rank 0, its own.
pub(super) fn exchange(ranks: &dyn Ranks, mine: WalkResult) -> Vec<WalkResult> {
    if ranks.size() == 1 {
        return vec![mine];
    }
    let n = mine.radiosity.len();
    let mut local = Vec::with_capacity(8 + 6 * n);
    local.push(if mine.ended { 1.0 } else { 0.0 });
    local.extend(power_values(&mine.power));
    local.extend(mine.radiosity.iter().chain(&mine.direct).flatten());
    let all = ranks.all_gather_f64(&local);
    let elements = mine.unshot.len();
    let mut mine = Some(mine);
    all.chunks(local.len())
        .enumerate()
        .map(|(rank, part)| {
            if rank == ranks.rank() {
                return mine.take().expect("this rank's walk, once");
            }
            let triples = |values: &[f64]| values.chunks(3).map(|c| [c[0], c[1], c[2]]).collect::<Vec<_>>();
            WalkResult {
                ended: part[0] != 0.0,
                power: power_from(&part[1..8]),
                radiosity: triples(&part[8..8 + 3 * n]),
                direct: triples(&part[8 + 3 * n..]),
                unshot: vec![[0.0; 3]; elements],
            }
        })
        .collect()
}

/// The solve's counts summed over the ranks (each counted the rays it cast).
pub(super) fn summed_counts(ranks: &dyn Ranks, stats: &mut crate::solution::SolverStats) {
    if ranks.size() == 1 {
        return;
    }
    let sums = ranks.all_sum_u64(&[stats.shots, stats.visibility_rays, stats.stochastic.rays]);
    (stats.shots, stats.visibility_rays, stats.stochastic.rays) = (sums[0], sums[1], sums[2]);
}
