//! Exact branch and bound for small instances (the coarse level), with a Gilmore-Lawler-type
//! lower bound, depth-first search and an incumbent; keeps the best few distinct solutions.

use super::lap::{assign, assignment_cost};
use super::qap::{Constraint, Qap};

/// Options of [`branch_and_bound`].
#[derive(Clone, Debug)]
pub struct BnbOptions {
    /// Stop after this many nodes; the result then says optimality was not proven.
    pub node_limit: usize,
    /// Keep this many best complete solutions (the search prunes against the worst kept).
    pub keep: usize,
    /// When positive, kept solutions must differ pairwise by at least this mean distance
    /// between the images of the same point (in the unit of `Qap::dy`); a solution close to a
    /// better kept one is dropped (and replaces worse close ones).
    pub distinct: f64,
    /// Solutions within `distinct` of any of these are rejected: the search then finds the best
    /// correspondence different from them (use `keep = 1` for an efficient search).
    pub exclude: Vec<Vec<usize>>,
}

impl Default for BnbOptions {
    fn default() -> Self {
        BnbOptions { node_limit: 200_000, keep: 1, distinct: 0.0, exclude: Vec::new() }
    }
}

/// Result of [`branch_and_bound`].
#[derive(Clone, Debug)]
pub struct BnbResult {
    /// Best solutions found, ascending cost: `(cost, assignment)`.
    pub solutions: Vec<(f64, Vec<usize>)>,
    pub nodes: usize,
    /// True when the search finished under the node limit: the kept solutions are then the
    /// `keep` best of the instance.
    pub proven_optimal: bool,
}

struct Search<'a> {
    qap: &'a Qap,
    opts: &'a BnbOptions,
    /// `lin[i * ny + y]`: [`Qap::linear`] as a table.
    lin: Vec<f64>,
    /// Per X point, its candidates with a finite linear cost.
    finite_cand: Vec<Vec<usize>>,
    nodes: usize,
    best: Vec<(f64, Vec<usize>)>,
    aborted: bool,
}

impl Search<'_> {
    fn threshold(&self) -> f64 {
        if self.best.len() < self.opts.keep { f64::INFINITY } else { self.best.last().unwrap().0 }
    }

    fn offer(&mut self, cost: f64, a: &[usize]) {
        if cost >= self.threshold() {
            return;
        }
        let q = self.qap;
        let close = |b: &[usize]| {
            a.iter().zip(b).map(|(&x, &y)| q.dy[x * q.ny + y]).sum::<f64>() / (a.len().max(1) as f64) < self.opts.distinct
        };
        if self.opts.exclude.iter().any(|b| close(b)) {
            return;
        }
        if self.opts.distinct > 0.0 {
            if self.best.iter().any(|(c, b)| *c <= cost && close(b)) {
                return;
            }
            self.best.retain(|(_, b)| !close(b));
        }
        let pos = self.best.partition_point(|(c, _)| *c <= cost);
        self.best.insert(pos, (cost, a.to_vec()));
        self.best.truncate(self.opts.keep);
    }

    /// Lower bound for completing the partial assignment `a[..depth]` (X points in order).
    fn bound(&self, a: &[usize], depth: usize, fixed: f64) -> f64 {
        let q = self.qap;
        let n = q.n;
        let unassigned: Vec<usize> = (depth..n).collect();
        let used: Vec<bool> = {
            let mut u = vec![false; q.ny];
            if q.constraint == Constraint::Bijective {
                for &y in &a[..depth] {
                    u[y] = true;
                }
            }
            u
        };
        let free: Vec<usize> = (0..q.ny).filter(|&y| !used[y]).collect();
        if unassigned.is_empty() {
            return fixed;
        }
        // l[i][j]: linear cost + cross terms with the assigned points (both orders) + the best
        // possible pair term with every other unassigned point.
        let cols = free.len();
        let mut l = vec![f64::INFINITY; unassigned.len() * cols];
        for (r, &i) in unassigned.iter().enumerate() {
            for (c, &y) in free.iter().enumerate() {
                let lin = self.lin[i * q.ny + y];
                if !lin.is_finite() {
                    continue;
                }
                let mut s = lin;
                for m in 0..depth {
                    s += 2.0 * q.alpha * q.q(i, m, y, a[m]);
                }
                for &m in &unassigned {
                    if m == i {
                        continue;
                    }
                    let mut best = f64::INFINITY;
                    let dxm = q.dx[i * n + m];
                    let dyy = &q.dy[y * q.ny..(y + 1) * q.ny];
                    for &z in &self.finite_cand[m] {
                        if q.constraint == Constraint::Bijective && (z == y || used[z]) {
                            continue;
                        }
                        best = best.min((dxm - dyy[z]).abs());
                    }
                    if best.is_finite() {
                        s += q.alpha * best;
                    }
                }
                l[r * cols + c] = s;
            }
        }
        let big = 1e30;
        let lfin: Vec<f64> = l.iter().map(|&x| if x.is_finite() { x } else { big }).collect();
        let lb = match q.constraint {
            Constraint::Bijective if unassigned.len() <= cols => assignment_cost(&lfin, cols, &assign(&lfin, unassigned.len(), cols)),
            Constraint::Bijective => f64::INFINITY,
            Constraint::Surjective => (0..unassigned.len()).map(|r| lfin[r * cols..(r + 1) * cols].iter().cloned().fold(big, f64::min)).sum(),
        };
        fixed + lb
    }

    fn dfs(&mut self, a: &mut Vec<usize>, depth: usize, fixed: f64) {
        if self.aborted {
            return;
        }
        self.nodes += 1;
        if self.nodes > self.opts.node_limit {
            self.aborted = true;
            return;
        }
        let q = self.qap;
        if depth == q.n {
            self.offer(fixed, a);
            return;
        }
        if self.bound(a, depth, fixed) >= self.threshold() {
            return;
        }
        let i = depth;
        let mut children: Vec<(f64, usize)> = Vec::new();
        for &y in &q.cand[i] {
            if q.constraint == Constraint::Bijective && a[..depth].contains(&y) {
                continue;
            }
            let mut add = self.lin[i * q.ny + y];
            for m in 0..depth {
                add += 2.0 * q.alpha * q.q(i, m, y, a[m]);
            }
            children.push((add, y));
        }
        children.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        for (add, y) in children {
            if fixed + add >= self.threshold() {
                continue;
            }
            a.push(y);
            self.dfs(a, depth + 1, fixed + add);
            a.pop();
        }
    }
}

/// Exact minimisation of `dis` over all feasible assignments (X points assigned in index
/// order). Cost grows quickly with `n`: meant for about 10 points.
pub fn branch_and_bound(qap: &Qap, opts: &BnbOptions) -> BnbResult {
    let mut lin = vec![f64::INFINITY; qap.n * qap.ny];
    for i in 0..qap.n {
        for y in 0..qap.ny {
            lin[i * qap.ny + y] = qap.linear(i, y);
        }
    }
    let finite_cand = (0..qap.n).map(|m| qap.cand[m].iter().copied().filter(|&z| lin[m * qap.ny + z].is_finite()).collect()).collect();
    let mut s = Search { qap, opts, lin, finite_cand, nodes: 0, best: Vec::new(), aborted: false };
    let mut a = Vec::with_capacity(qap.n);
    s.dfs(&mut a, 0, 0.0);
    BnbResult { solutions: s.best, nodes: s.nodes, proven_optimal: !s.aborted }
}

/// Exhaustive search (for tests): the optimum over all feasible assignments.
pub fn brute_force(qap: &Qap) -> (f64, Vec<usize>) {
    fn rec(q: &Qap, a: &mut Vec<usize>, best: &mut (f64, Vec<usize>)) {
        if a.len() == q.n {
            let c = q.objective(a);
            if c < best.0 {
                *best = (c, a.clone());
            }
            return;
        }
        let i = a.len();
        for &y in &q.cand[i] {
            if q.constraint == Constraint::Bijective && a.contains(&y) {
                continue;
            }
            a.push(y);
            rec(q, a, best);
            a.pop();
        }
    }
    let mut best = (f64::INFINITY, Vec::new());
    rec(qap, &mut Vec::new(), &mut best);
    best
}
