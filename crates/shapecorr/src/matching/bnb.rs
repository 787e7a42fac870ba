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
    /// `finite[m * ny + z]`: whether Y point `z` is a candidate of X point `m` with a finite
    /// linear cost.
    finite: Vec<bool>,
    /// Per Y point `y`, the Y points `z` whose `dy[y][z]` is not NaN, by ascending `dy[y][z]`:
    /// the best pair term of the bound is then found by bisection.
    order_dy: Vec<Vec<u32>>,
    /// `split[(i * n + m) * ny + y]`: how many entries of `order_dy[y]` are below
    /// `dx[i][m]` (fixed for the whole search, so found once).
    split: Vec<u32>,
    nodes: usize,
    best: Vec<(f64, Vec<usize>)>,
    aborted: bool,
}

impl<'a> Search<'a> {
    /// The tables of a search of `qap` (nothing searched yet).
    fn new(qap: &'a Qap, opts: &'a BnbOptions) -> Search<'a> {
        let mut lin = vec![f64::INFINITY; qap.n * qap.ny];
        for i in 0..qap.n {
            for y in 0..qap.ny {
                lin[i * qap.ny + y] = qap.linear(i, y);
            }
        }
        let mut finite = vec![false; qap.n * qap.ny];
        for m in 0..qap.n {
            for &z in &qap.cand[m] {
                finite[m * qap.ny + z] = lin[m * qap.ny + z].is_finite();
            }
        }
        let ny = qap.ny;
        let order_dy = (0..ny)
            .map(|y| {
                let d = &qap.dy[y * ny..(y + 1) * ny];
                // NaN terms never lower a minimum, so they are left out.
                let mut row: Vec<u32> = (0..ny as u32).filter(|&z| !d[z as usize].is_nan()).collect();
                row.sort_by(|&a, &b| d[a as usize].total_cmp(&d[b as usize]).then(a.cmp(&b)));
                row
            })
            .collect::<Vec<_>>();
        let mut split = vec![0u32; qap.n * qap.n * qap.ny];
        for i in 0..qap.n {
            for m in 0..qap.n {
                let dxm = qap.dx[i * qap.n + m];
                for (y, row) in order_dy.iter().enumerate() {
                    split[(i * qap.n + m) * ny + y] = row.partition_point(|&z| qap.dy[y * ny + z as usize] < dxm) as u32;
                }
            }
        }
        Search { qap, opts, lin, finite, order_dy, split, nodes: 0, best: Vec::new(), aborted: false }
    }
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
                    let best = self.best_pair_term(i, m, y, &used);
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

    /// `min |dx[i][m] - dy[y][z]|` over the Y points `z` that are candidates of `m` with a finite
    /// linear cost (and, for a bijection, `z != y` and `z` not used); infinite when there is
    /// none. The nearest admissible values below and above `dx[i][m]` in `order_dy[y]` decide, so
    /// this equals the minimum over every `z` (each difference is computed the same way).
    #[inline]
    fn best_pair_term(&self, i: usize, m: usize, y: usize, used: &[bool]) -> f64 {
        let q = self.qap;
        let dxm = q.dx[i * q.n + m];
        let row = &self.order_dy[y];
        let d = &q.dy[y * q.ny..(y + 1) * q.ny];
        let fin = &self.finite[m * q.ny..(m + 1) * q.ny];
        let bij = q.constraint == Constraint::Bijective;
        let ok = |z: &&u32| {
            let z = **z as usize;
            fin[z] && !(bij && (z == y || used[z]))
        };
        let p = self.split[(i * q.n + m) * q.ny + y] as usize;
        let mut best = f64::INFINITY;
        if let Some(&z) = row[..p].iter().rev().find(ok) {
            best = best.min((dxm - d[z as usize]).abs());
        }
        if let Some(&z) = row[p..].iter().find(ok) {
            best = best.min((dxm - d[z as usize]).abs());
        }
        best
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
    let mut s = Search::new(qap, opts);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The bound's best pair term by bisection equals the plain minimum over every admissible
    /// Y point, bit for bit: ties, zeros, infinite and NaN distances, candidate subsets, used
    /// points, both constraints.
    #[test]
    fn best_pair_term_equals_the_plain_scan() {
        let mut rng = crate::util::Rng::new(987654321);
        let mut next = || rng.next_u64();
        for trial in 0..200 {
            let (n, ny) = (2 + (next() % 5) as usize, 2 + (next() % 9) as usize);
            // Coarse values so that ties are common.
            let mut val = |k: u64| -> f64 {
                match next() % k {
                    0 => f64::INFINITY,
                    1 => 0.0,
                    2 if trial % 3 == 0 => f64::NAN,
                    r => (r % 6) as f64 * 0.25,
                }
            };
            let dx: Vec<f64> = (0..n * n).map(|_| val(12)).collect();
            let dy: Vec<f64> = (0..ny * ny).map(|_| val(12)).collect();
            let cand: Vec<Vec<usize>> = (0..n).map(|_| (0..ny).filter(|_| next() % 4 != 0).collect()).collect();
            let b: Vec<Vec<f64>> = cand.iter().map(|c| c.iter().map(|_| if next() % 7 == 0 { f64::INFINITY } else { 0.5 }).collect()).collect();
            for constraint in [Constraint::Bijective, Constraint::Surjective] {
                let qap = Qap { n, ny, dx: dx.clone(), dy: dy.clone(), cand: cand.clone(), b: b.clone(), alpha: 1.0, constraint };
                let opts = BnbOptions::default();
                let lin: Vec<f64> = (0..n * ny).map(|k| qap.linear(k / ny, k % ny)).collect();
                let s = Search::new(&qap, &opts);
                let used: Vec<bool> = (0..ny).map(|_| next() % 3 == 0).collect();
                for i in 0..n {
                    for m in 0..n {
                        for y in 0..ny {
                            let mut plain = f64::INFINITY;
                            for &z in &qap.cand[m] {
                                if !lin[m * ny + z].is_finite() || (constraint == Constraint::Bijective && (z == y || used[z])) {
                                    continue;
                                }
                                plain = plain.min((qap.dx[i * n + m] - qap.dy[y * ny + z]).abs());
                            }
                            let got = s.best_pair_term(i, m, y, &used);
                            assert_eq!(got.to_bits(), plain.to_bits(), "trial {trial} {constraint:?} i={i} m={m} y={y}: {got} vs {plain}");
                        }
                    }
                }
            }
        }
    }
}
