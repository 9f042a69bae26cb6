//! One-to-one matching of two plans' blocks by the positions of their centres.
//!
//! The matching is the assignment of least total cost where a matched pair costs the
//! distance of its centres (plus [`super::CROSS_TYPE_PENALTY_REL`] of its radius for a pair
//! of two types) and a block left unmatched costs half its own radius
//! (`match_radius_rel × diameter / 2`): two blocks are matched only when their centres are
//! closer than the pair's radius, the mean of the two blocks' radii, and among competing
//! partners the assignment with the smaller total distance wins.
//!
//! It is found in three steps, fast on plans of thousands of blocks:
//! 1. candidate pairs within the radius, found on a uniform grid of cells one largest
//!    radius wide;
//! 2. unambiguous pairs are fixed at once: each the other's nearest candidate, and at most
//!    half as far apart as any other candidate of either (most blocks of a survey pair,
//!    which did not move);
//! 3. the rest fall into connected groups of candidates; each group of up to
//!    [`EXACT_GROUP_MAX`] blocks is solved exactly (Hungarian method), a larger one greedily
//!    by increasing cost.

use super::{CROSS_TYPE_PENALTY_REL, Posed};
use std::collections::HashMap;

/// Groups of at most this many blocks (before and after together) are assigned exactly;
/// larger ones greedily. The exact method costs O(n³).
pub const EXACT_GROUP_MAX: usize = 240;

/// A candidate pair: before index, after index, cost (m).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Edge {
    before: usize,
    after: usize,
    cost: f64,
}

/// The matched pairs `(before index, after index)`, each index at most once, in
/// increasing before index.
pub(crate) fn match_blocks(before: &[Posed<'_, '_>], after: &[Posed<'_, '_>], match_radius_rel: f64) -> Vec<(usize, usize)> {
    let edges = candidates(before, after, match_radius_rel);
    let unmatched_before: Vec<f64> = before.iter().map(|p| 0.5 * match_radius_rel * p.shape.diameter).collect();
    let unmatched_after: Vec<f64> = after.iter().map(|p| 0.5 * match_radius_rel * p.shape.diameter).collect();
    let mut pairs = assign(before.len(), after.len(), &edges, &unmatched_before, &unmatched_after);
    pairs.sort_unstable();
    pairs
}

/// Every pair of blocks that may be the same block, with its cost, in a deterministic order.
fn candidates(before: &[Posed<'_, '_>], after: &[Posed<'_, '_>], rel: f64) -> Vec<Edge> {
    let largest = before.iter().chain(after).map(|p| p.shape.diameter).fold(0.0, f64::max);
    let cell = rel * largest;
    if !(cell.is_finite() && cell > 0.0) || before.is_empty() || after.is_empty() {
        return Vec::new();
    }
    let key = |c: glam::DVec3| -> [i64; 3] { [(c.x / cell).floor() as i64, (c.y / cell).floor() as i64, (c.z / cell).floor() as i64] };
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (j, p) in after.iter().enumerate() {
        grid.entry(key(p.centre)).or_default().push(j);
    }
    let mut edges = Vec::new();
    for (i, pb) in before.iter().enumerate() {
        let [kx, ky, kz] = key(pb.centre);
        let first = edges.len();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cell_blocks) = grid.get(&[kx + dx, ky + dy, kz + dz]) else { continue };
                    for &j in cell_blocks {
                        let pa = &after[j];
                        let same_type = pa.type_index == pb.type_index;
                        if !same_type && !pb.shape.can_match(&pa.shape) {
                            continue;
                        }
                        let radius = rel * 0.5 * (pb.shape.diameter + pa.shape.diameter);
                        let penalty = if same_type { 0.0 } else { CROSS_TYPE_PENALTY_REL * radius };
                        let cost = pb.centre.distance(pa.centre) + penalty;
                        if cost < radius {
                            edges.push(Edge { before: i, after: j, cost });
                        }
                    }
                }
            }
        }
        edges[first..].sort_by_key(|e| e.after);
    }
    edges
}

/// The least-cost assignment (see the module notes) over the candidate `edges` of `n`
/// before and `m` after blocks, with the cost of leaving each unmatched.
fn assign(n: usize, m: usize, edges: &[Edge], unmatched_before: &[f64], unmatched_after: &[f64]) -> Vec<(usize, usize)> {
    // Nearest and second-nearest candidate cost of every block.
    let mut best_b: Vec<(f64, f64, usize)> = vec![(f64::INFINITY, f64::INFINITY, usize::MAX); n];
    let mut best_a: Vec<(f64, f64, usize)> = vec![(f64::INFINITY, f64::INFINITY, usize::MAX); m];
    let note = |slot: &mut (f64, f64, usize), cost: f64, other: usize| {
        if cost < slot.0 {
            *slot = (cost, slot.0, other);
        } else if cost < slot.1 {
            slot.1 = cost;
        }
    };
    for e in edges {
        note(&mut best_b[e.before], e.cost, e.after);
        note(&mut best_a[e.after], e.cost, e.before);
    }
    let mut pairs = Vec::new();
    let mut fixed_b = vec![false; n];
    let mut fixed_a = vec![false; m];
    for e in edges {
        let (cb, second_b, to_a) = best_b[e.before];
        let (ca, second_a, to_b) = best_a[e.after];
        let mutual = to_a == e.after && to_b == e.before && cb == e.cost && ca == e.cost;
        let profitable = e.cost < unmatched_before[e.before] + unmatched_after[e.after];
        if mutual && profitable && 2.0 * e.cost <= second_b && 2.0 * e.cost <= second_a {
            pairs.push((e.before, e.after));
            fixed_b[e.before] = true;
            fixed_a[e.after] = true;
        }
    }
    let open: Vec<Edge> = edges.iter().copied().filter(|e| !fixed_b[e.before] && !fixed_a[e.after]).collect();

    // Connected groups of the open candidates: before i is node i, after j node n + j.
    let mut groups = UnionFind::new(n + m);
    for e in &open {
        groups.union(e.before, n + e.after);
    }
    let mut by_group: HashMap<usize, Vec<Edge>> = HashMap::new();
    for e in &open {
        by_group.entry(groups.find(e.before)).or_default().push(*e);
    }
    let mut roots: Vec<usize> = by_group.keys().copied().collect();
    roots.sort_unstable();
    for root in roots {
        let group = &by_group[&root];
        let mut bs: Vec<usize> = group.iter().map(|e| e.before).collect();
        let mut as_: Vec<usize> = group.iter().map(|e| e.after).collect();
        bs.sort_unstable();
        bs.dedup();
        as_.sort_unstable();
        as_.dedup();
        if bs.len() + as_.len() <= EXACT_GROUP_MAX {
            pairs.extend(exact(&bs, &as_, group, unmatched_before, unmatched_after));
        } else {
            pairs.extend(greedy(group));
        }
    }
    pairs
}

/// The greedy assignment: pairs taken by increasing cost while both blocks are free.
fn greedy(edges: &[Edge]) -> Vec<(usize, usize)> {
    let mut sorted = edges.to_vec();
    sorted.sort_by(|x, y| x.cost.total_cmp(&y.cost).then(x.before.cmp(&y.before)).then(x.after.cmp(&y.after)));
    let mut taken_b = std::collections::HashSet::new();
    let mut taken_a = std::collections::HashSet::new();
    let mut pairs = Vec::new();
    for e in sorted {
        if !taken_b.contains(&e.before) && !taken_a.contains(&e.after) {
            taken_b.insert(e.before);
            taken_a.insert(e.after);
            pairs.push((e.before, e.after));
        }
    }
    pairs
}

/// The exact least-cost assignment of one group: before blocks `bs`, after blocks `as_`
/// (global indices), each block either matched along an edge or left unmatched at its cost.
fn exact(bs: &[usize], as_: &[usize], edges: &[Edge], unmatched_before: &[f64], unmatched_after: &[f64]) -> Vec<(usize, usize)> {
    // Square problem: rows = before blocks, then one dummy per after block; columns = after
    // blocks, then one dummy per before block. A row's own dummy column means "unmatched".
    let (n, m) = (bs.len(), as_.len());
    let size = n + m;
    let local_b: HashMap<usize, usize> = bs.iter().enumerate().map(|(k, &i)| (i, k)).collect();
    let local_a: HashMap<usize, usize> = as_.iter().enumerate().map(|(k, &j)| (j, k)).collect();
    let forbidden = 1e12;
    let mut cost = vec![forbidden; size * size];
    for e in edges {
        cost[local_b[&e.before] * size + local_a[&e.after]] = e.cost;
    }
    for (k, &i) in bs.iter().enumerate() {
        cost[k * size + m + k] = unmatched_before[i];
    }
    for (k, &j) in as_.iter().enumerate() {
        cost[(n + k) * size + k] = unmatched_after[j];
        for c in m..size {
            cost[(n + k) * size + c] = 0.0;
        }
    }
    let column_of_row = hungarian(size, &cost);
    let mut pairs = Vec::new();
    for (row, &col) in column_of_row.iter().enumerate().take(n) {
        if col < m && cost[row * size + col] < forbidden {
            pairs.push((bs[row], as_[col]));
        }
    }
    pairs
}

/// The Hungarian method (Kuhn–Munkres with potentials, O(size³)) on a square row-major
/// cost matrix: the column assigned to each row, of least total cost.
fn hungarian(size: usize, cost: &[f64]) -> Vec<usize> {
    // 1-based rows and columns; column 0 and row 0 are the algorithm's sentinels.
    let mut u = vec![0.0; size + 1];
    let mut v = vec![0.0; size + 1];
    let mut row_of_col = vec![0usize; size + 1];
    let mut way = vec![0usize; size + 1];
    for row in 1..=size {
        row_of_col[0] = row;
        let mut col0 = 0;
        let mut min_slack = vec![f64::INFINITY; size + 1];
        let mut used = vec![false; size + 1];
        loop {
            used[col0] = true;
            let row0 = row_of_col[col0];
            let mut delta = f64::INFINITY;
            let mut col1 = 0;
            for col in 1..=size {
                if used[col] {
                    continue;
                }
                let slack = cost[(row0 - 1) * size + (col - 1)] - u[row0] - v[col];
                if slack < min_slack[col] {
                    min_slack[col] = slack;
                    way[col] = col0;
                }
                if min_slack[col] < delta {
                    delta = min_slack[col];
                    col1 = col;
                }
            }
            for col in 0..=size {
                if used[col] {
                    u[row_of_col[col]] += delta;
                    v[col] -= delta;
                } else {
                    min_slack[col] -= delta;
                }
            }
            col0 = col1;
            if row_of_col[col0] == 0 {
                break;
            }
        }
        loop {
            let col1 = way[col0];
            row_of_col[col0] = row_of_col[col1];
            col0 = col1;
            if col0 == 0 {
                break;
            }
        }
    }
    let mut column_of_row = vec![0; size];
    for col in 1..=size {
        if row_of_col[col] > 0 {
            column_of_row[row_of_col[col] - 1] = col - 1;
        }
    }
    column_of_row
}

/// Disjoint sets with path halving.
struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind { parent: (0..n).collect() }
    }

    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb)] = ra.min(rb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge(before: usize, after: usize, cost: f64) -> Edge {
        Edge { before, after, cost }
    }

    #[test]
    fn least_total_distance_beats_greedy() {
        // Two blocks both moved 0.3 m along a line of spacing 0.6 m: greedy may take the
        // tie B→A', leaving A→B' at 0.9; the exact assignment pairs A→A', B→B'.
        let edges = [edge(0, 0, 0.3), edge(1, 0, 0.3), edge(1, 1, 0.3), edge(0, 1, 0.9)];
        let mut pairs = assign(2, 2, &edges, &[0.7, 0.7], &[0.7, 0.7]);
        pairs.sort_unstable();
        assert_eq!(pairs, vec![(0, 0), (1, 1)]);
    }

    #[test]
    fn a_far_partner_is_worse_than_none() {
        // Matching 0 with 0 costs 1.3, more than leaving both unmatched (0.6 + 0.6).
        let pairs = assign(1, 1, &[edge(0, 0, 1.3)], &[0.6], &[0.6]);
        assert!(pairs.is_empty());
        let pairs = assign(1, 1, &[edge(0, 0, 1.1)], &[0.6], &[0.6]);
        assert_eq!(pairs, vec![(0, 0)]);
    }

    #[test]
    fn hungarian_solves_a_small_square_problem() {
        let cost = [4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0];
        let cols = hungarian(3, &cost);
        let total: f64 = cols.iter().enumerate().map(|(r, &c)| cost[r * 3 + c]).sum();
        assert_eq!(total, 5.0);
    }
}
