//! Vertex-disjoint path cover between two consecutive frames: a bipartite matching.
//!
//! Algorithm 1 of the paper tests `deg(v) < 2`, which would let a frame feature keep two
//! outgoing edges (a branch). Its proof needs the rule used here: an edge t→t+1 is taken
//! only if its tail has no outgoing and its head no incoming edge yet. That greedy rule is
//! not optimal (a→x 1, a→y 2, b→x 2, b→y 100: greedy takes 1+100, the optimum 2+2), so
//! [`assign_optimal`] solves the assignment exactly: the most links, then the least total
//! cost, by the Hungarian algorithm on each connected part of the candidate graph.

/// The paper's greedy rule: edges in ascending cost (ties by tail, then head), each kept if
/// its tail has no successor and its head no predecessor yet.
pub fn assign_greedy(edges: &[(usize, usize, f64)]) -> Vec<(usize, usize, f64)> {
    let mut order: Vec<usize> = (0..edges.len()).collect();
    order.sort_by(|&a, &b| {
        let (ea, eb) = (edges[a], edges[b]);
        ea.2.total_cmp(&eb.2)
            .then(ea.0.cmp(&eb.0))
            .then(ea.1.cmp(&eb.1))
    });
    let n_tail = edges.iter().map(|e| e.0 + 1).max().unwrap_or(0);
    let n_head = edges.iter().map(|e| e.1 + 1).max().unwrap_or(0);
    let mut out_used = vec![false; n_tail];
    let mut in_used = vec![false; n_head];
    let mut chosen = Vec::new();
    for k in order {
        let (i, j, w) = edges[k];
        if !out_used[i] && !in_used[j] {
            out_used[i] = true;
            in_used[j] = true;
            chosen.push((i, j, w));
        }
    }
    chosen.sort_by_key(|e| (e.0, e.1));
    chosen
}

/// Maximum-cardinality, then minimum-cost matching of the tails to the heads of `edges`.
pub fn assign_optimal(edges: &[(usize, usize, f64)]) -> Vec<(usize, usize, f64)> {
    let mut chosen = Vec::new();
    for ks in &connected_parts(edges) {
        let part: Vec<(usize, usize, f64)> = ks.iter().map(|&k| edges[k]).collect();
        if part.len() == 1 {
            chosen.push(part[0]);
            continue;
        }
        // Allowed edges cost ω − B, missing ones 0; B exceeds any total cost, so one more
        // link always beats any saving in cost.
        let big = 1.0 + part.iter().map(|e| e.2.abs()).sum::<f64>();
        if !big.is_finite() || part.iter().any(|e| !e.2.is_finite()) {
            // Costs out of the range where the shift is exact: fall back to the greedy rule.
            chosen.extend(assign_greedy(&part));
            continue;
        }
        chosen.extend(assign_part(&part, big));
    }
    chosen.sort_by_key(|e| (e.0, e.1));
    chosen
}

/// Minimum-cost matching where every tail left without a successor and every head without a
/// predecessor costs `unmatched`: the links chosen minimise Σ cost + `unmatched` × (tails
/// and heads left over). A link is worth taking only if its cost is below 2·`unmatched`;
/// among those, the total is least (a maximum-weight matching of weights 2·`unmatched` −
/// cost, Hungarian on each connected part of at most `track::MAX_EXACT` nodes, greedy by
/// ascending cost on larger ones).
pub fn assign_min_cost(edges: &[(usize, usize, f64)], unmatched: f64) -> Vec<(usize, usize, f64)> {
    let worth: Vec<(usize, usize, f64)> = edges
        .iter()
        .copied()
        .filter(|e| e.2.is_finite() && e.2 < 2.0 * unmatched)
        .collect();
    let mut chosen = Vec::new();
    for ks in connected_parts(&worth) {
        let part: Vec<(usize, usize, f64)> = ks.iter().map(|&k| worth[k]).collect();
        if part.len() == 1 {
            chosen.push(part[0]);
            continue;
        }
        let (tails, heads) = ends(&part);
        if tails.len() + heads.len() > super::track::MAX_EXACT {
            chosen.extend(assign_greedy(&part));
            continue;
        }
        chosen.extend(assign_part(&part, 2.0 * unmatched));
    }
    chosen.sort_by_key(|e| (e.0, e.1));
    chosen
}

/// The distinct tails and heads of `edges`, each sorted.
fn ends(edges: &[(usize, usize, f64)]) -> (Vec<usize>, Vec<usize>) {
    let mut tails: Vec<usize> = edges.iter().map(|e| e.0).collect();
    let mut heads: Vec<usize> = edges.iter().map(|e| e.1).collect();
    tails.sort_unstable();
    tails.dedup();
    heads.sort_unstable();
    heads.dedup();
    (tails, heads)
}

/// The assignment of one connected part of least total cost, each edge costing its weight
/// less `shift` and a missing edge 0 (Hungarian on the smaller side as rows; of parallel
/// edges the cheapest, the first among equals), in the order of the rows.
fn assign_part(part: &[(usize, usize, f64)], shift: f64) -> Vec<(usize, usize, f64)> {
    let (tails, heads) = ends(part);
    let (rows, cols, transposed) = if tails.len() <= heads.len() {
        (&tails, &heads, false)
    } else {
        (&heads, &tails, true)
    };
    let mut cost = vec![0f64; rows.len() * cols.len()];
    let mut exists: Vec<Option<usize>> = vec![None; rows.len() * cols.len()];
    for (k, &(i, j, w)) in part.iter().enumerate() {
        let ti = tails.binary_search(&i).unwrap_or(0);
        let hj = heads.binary_search(&j).unwrap_or(0);
        let (r, c) = if transposed { (hj, ti) } else { (ti, hj) };
        let cell = r * cols.len() + c;
        if exists[cell].is_none_or(|e| w < part[e].2) {
            cost[cell] = w - shift;
            exists[cell] = Some(k);
        }
    }
    hungarian(rows.len(), cols.len(), &cost)
        .into_iter()
        .enumerate()
        .filter_map(|(r, c)| exists[r * cols.len() + c].map(|k| part[k]))
        .collect()
}

/// The edges of each connected part of a bipartite graph (tails first, heads after), as
/// indices into `edges`, parts in order of their smallest tail.
fn connected_parts(edges: &[(usize, usize, f64)]) -> Vec<Vec<usize>> {
    let n_tail = edges.iter().map(|e| e.0 + 1).max().unwrap_or(0);
    let n_head = edges.iter().map(|e| e.1 + 1).max().unwrap_or(0);
    let mut parent: Vec<usize> = (0..n_tail + n_head).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for &(i, j, _) in edges {
        let (a, b) = (find(&mut parent, i), find(&mut parent, n_tail + j));
        if a != b {
            parent[a.max(b)] = a.min(b);
        }
    }
    let mut parts: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for (k, &(i, _, _)) in edges.iter().enumerate() {
        let root = find(&mut parent, i);
        parts.entry(root).or_default().push(k);
    }
    parts.into_values().collect()
}

/// Hungarian algorithm (Kuhn–Munkres with potentials, O(n²m)) for an n×m cost matrix
/// (row-major), n ≤ m: the column assigned to each row, minimising the total.
pub(crate) fn hungarian(n: usize, m: usize, a: &[f64]) -> Vec<usize> {
    let inf = f64::INFINITY;
    let mut u = vec![0f64; n + 1];
    let mut v = vec![0f64; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![inf; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = a[(i0 - 1) * m + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut row_to_col = vec![0usize; n];
    for j in 1..=m {
        if p[j] != 0 {
            row_to_col[p[j] - 1] = j - 1;
        }
    }
    row_to_col
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn total(m: &[(usize, usize, f64)]) -> f64 {
        m.iter().map(|e| e.2).sum()
    }

    /// Best matching by exhaustive search: most links, then least cost.
    fn brute_force(n_tail: usize, edges: &[(usize, usize, f64)]) -> (usize, f64) {
        fn rec(
            i: usize,
            n_tail: usize,
            edges: &[(usize, usize, f64)],
            used: &mut Vec<bool>,
            acc: (usize, f64),
            best: &mut (usize, f64),
        ) {
            if i == n_tail {
                if acc.0 > best.0 || (acc.0 == best.0 && acc.1 < best.1) {
                    *best = acc;
                }
                return;
            }
            rec(i + 1, n_tail, edges, used, acc, best);
            for &(a, b, w) in edges.iter().filter(|e| e.0 == i) {
                if !used[b] {
                    used[b] = true;
                    rec(i + 1, n_tail, edges, used, (acc.0 + 1, acc.1 + w), best);
                    used[b] = false;
                }
                let _ = a;
            }
        }
        let n_head = edges.iter().map(|e| e.1 + 1).max().unwrap_or(0);
        let mut best = (0, 0.0);
        rec(
            0,
            n_tail,
            edges,
            &mut vec![false; n_head],
            (0, 0.0),
            &mut best,
        );
        best
    }

    fn is_matching(m: &[(usize, usize, f64)]) -> bool {
        let mut t: Vec<usize> = m.iter().map(|e| e.0).collect();
        let mut h: Vec<usize> = m.iter().map(|e| e.1).collect();
        t.sort_unstable();
        h.sort_unstable();
        let n = t.len();
        t.dedup();
        h.dedup();
        t.len() == n && h.len() == n
    }

    #[test]
    fn greedy_is_worse_than_optimal_on_the_design_example() {
        // a→x 1, a→y 2, b→x 2, b→y 100.
        let e = [(0, 0, 1.0), (0, 1, 2.0), (1, 0, 2.0), (1, 1, 100.0)];
        let g = assign_greedy(&e);
        let o = assign_optimal(&e);
        assert_eq!(total(&g), 101.0);
        assert_eq!(total(&o), 4.0);
        assert_eq!(g.len(), 2);
        assert_eq!(o.len(), 2);
    }

    #[test]
    fn huge_costs_do_not_hang() {
        let e = [
            (0, 0, 1e308),
            (0, 1, 1e308),
            (1, 0, 1e308),
            (1, 1, f64::MAX),
        ];
        let o = assign_optimal(&e);
        assert!(is_matching(&o) && o.len() == 2);
        // Edges naming more tails or heads than declared are still handled.
        assert_eq!(assign_optimal(&[(3, 2, 0.1)]).len(), 1);
    }

    #[test]
    fn optimal_prefers_more_links_over_lower_cost() {
        // a→x 0.1 alone, or a→y 0.29 + b→x 0.29.
        let e = [(0, 0, 0.1), (0, 1, 0.29), (1, 0, 0.29)];
        let o = assign_optimal(&e);
        assert_eq!(o.len(), 2);
        assert_eq!(assign_greedy(&e).len(), 1);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn optimal_equals_brute_force(
            n_tail in 1usize..6,
            n_head in 1usize..6,
            raw in proptest::collection::vec((0usize..6, 0usize..6, 0u32..1000, any::<bool>()), 0..30),
        ) {
            let mut edges: Vec<(usize, usize, f64)> = raw
                .into_iter()
                .filter(|e| e.3 && e.0 < n_tail && e.1 < n_head)
                .map(|(i, j, w, _)| (i, j, w as f64 / 1000.0))
                .collect();
            edges.sort_by_key(|e| (e.0, e.1));
            edges.dedup_by_key(|e| (e.0, e.1));
            let o = assign_optimal(&edges);
            let g = assign_greedy(&edges);
            prop_assert!(is_matching(&o));
            prop_assert!(is_matching(&g));
            let (bn, bc) = brute_force(n_tail, &edges);
            prop_assert_eq!(o.len(), bn);
            prop_assert!((total(&o) - bc).abs() < 1e-9, "optimal {} brute {}", total(&o), bc);
            // Greedy is maximal (no edge can be added) but never better than optimal.
            prop_assert!(g.len() <= o.len());
            if g.len() == o.len() {
                prop_assert!(total(&g) >= total(&o) - 1e-9);
            }
            for e in &edges {
                prop_assert!(g.iter().any(|c| c.0 == e.0 || c.1 == e.1));
            }
        }
    }
}
