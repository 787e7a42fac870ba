//! Relaxed solve of the correspondence problem for the finer levels.
//!
//! Each X point `i` gets a probability vector `p_i` over its candidates, parametrised as
//! `p_i = softmax(z_i)` so that every iterate lies in the row simplices; for the bijective
//! constraint a quadratic penalty `mu * sum_y max(0, sum p(., y) - 1)^2` keeps the columns
//! within capacity. The smooth objective `b.p + alpha p^T Q p (+ penalty)` is minimised by
//! L-BFGS (written here: two-loop recursion with a backtracking Armijo line search) and
//! projected to an integer correspondence by linear assignment on `-p` (bijective) or the
//! row-wise maximum (surjective). Relax-and-project rounds repeat from the new integer
//! solution while the integer objective decreases; the returned history is non-increasing.

use super::lap::assign;
use super::qap::{Constraint, Qap};
use crate::util::dot as dotp;

/// Options of [`relaxed_refine`].
#[derive(Clone, Debug)]
pub struct RelaxedOptions {
    /// Most relax-and-project rounds.
    pub rounds: usize,
    /// L-BFGS iterations per round.
    pub iterations: usize,
    /// L-BFGS history length.
    pub memory: usize,
    /// Column-capacity penalty weight (bijective only), relative to the mean linear cost.
    pub penalty: f64,
}

impl Default for RelaxedOptions {
    fn default() -> Self {
        RelaxedOptions { rounds: 8, iterations: 60, memory: 8, penalty: 10.0 }
    }
}

/// Result of [`relaxed_refine`].
#[derive(Clone, Debug)]
pub struct RelaxedResult {
    pub assignment: Vec<usize>,
    /// Integer objective after each accepted round, starting with the initial one.
    pub history: Vec<f64>,
    pub rounds: usize,
}

struct Flat {
    /// Offsets of each X point's candidates in the flat variable vector.
    start: Vec<usize>,
    /// Y point of each flat variable.
    y: Vec<usize>,
    owner: Vec<usize>,
    /// Dense `Q` restricted to the candidate pairs (`nv x nv`, zero within a point's row).
    q: Vec<f64>,
}

fn flatten(q: &Qap) -> Flat {
    let mut start = vec![0];
    let mut y = Vec::new();
    let mut owner = Vec::new();
    for i in 0..q.n {
        y.extend_from_slice(&q.cand[i]);
        owner.extend(std::iter::repeat_n(i, q.cand[i].len()));
        start.push(y.len());
    }
    let nv = y.len();
    let mut qm = vec![0.0; nv * nv];
    for k in 0..nv {
        for l in 0..nv {
            if owner[k] != owner[l] {
                qm[k * nv + l] = q.q(owner[k], owner[l], y[k], y[l]);
            }
        }
    }
    Flat { start, y, owner, q: qm }
}

/// Objective and gradient (w.r.t. z) of the relaxation.
fn eval(q: &Qap, f: &Flat, z: &[f64], mu: f64, grad: &mut [f64]) -> f64 {
    let nv = f.y.len();
    let mut p = vec![0.0; nv];
    for i in 0..q.n {
        let r = f.start[i]..f.start[i + 1];
        let mx = z[r.clone()].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = z[r.clone()].iter().map(|x| (x - mx).exp()).sum();
        for k in r {
            p[k] = (z[k] - mx).exp() / s;
        }
    }
    // g = d f / d p.
    let mut g = vec![0.0; nv];
    let mut val = 0.0;
    for k in 0..nv {
        let i = f.owner[k];
        let acc = dotp(&f.q[k * nv..(k + 1) * nv], &p);
        let bk = q.b[i][k - f.start[i]];
        val += bk * p[k] + q.alpha * acc * p[k];
        g[k] = bk + 2.0 * q.alpha * acc;
    }
    if q.constraint == Constraint::Bijective && mu > 0.0 {
        let mut load = vec![0.0; q.ny];
        for k in 0..nv {
            load[f.y[k]] += p[k];
        }
        for y in 0..q.ny {
            let e = (load[y] - 1.0).max(0.0);
            val += mu * e * e;
        }
        for k in 0..nv {
            g[k] += 2.0 * mu * (load[f.y[k]] - 1.0).max(0.0);
        }
    }
    // Chain rule through the softmax of each row.
    for i in 0..q.n {
        let r = f.start[i]..f.start[i + 1];
        let dot: f64 = r.clone().map(|k| p[k] * g[k]).sum();
        for k in r {
            grad[k] = p[k] * (g[k] - dot);
        }
    }
    val
}

/// L-BFGS from `z`; returns the final `z` and the objective values (non-increasing).
fn lbfgs(q: &Qap, f: &Flat, mut z: Vec<f64>, mu: f64, opts: &RelaxedOptions) -> (Vec<f64>, Vec<f64>) {
    let nv = z.len();
    let mut g = vec![0.0; nv];
    let mut fz = eval(q, f, &z, mu, &mut g);
    let mut hist = vec![fz];
    let mut s_hist: Vec<Vec<f64>> = Vec::new();
    let mut y_hist: Vec<Vec<f64>> = Vec::new();
    let mut gn = vec![0.0; nv];
    for _ in 0..opts.iterations {
        // Two-loop recursion: d = -H g.
        let mut d: Vec<f64> = g.iter().map(|x| -x).collect();
        let mut alphas = Vec::with_capacity(s_hist.len());
        for (s, y) in s_hist.iter().zip(&y_hist).rev() {
            let rho = 1.0 / dotp(y, s);
            let a = rho * dotp(s, &d);
            d.iter_mut().zip(y).for_each(|(di, yi)| *di -= a * yi);
            alphas.push((a, rho));
        }
        if let (Some(s), Some(y)) = (s_hist.last(), y_hist.last()) {
            let gamma = dotp(s, y) / dotp(y, y);
            d.iter_mut().for_each(|x| *x *= gamma);
        }
        for ((s, y), (a, rho)) in s_hist.iter().zip(&y_hist).zip(alphas.into_iter().rev()) {
            let bta = rho * dotp(y, &d);
            d.iter_mut().zip(s).for_each(|(di, si)| *di += (a - bta) * si);
        }
        let mut slope = dotp(&g, &d);
        if !(slope < 0.0) {
            d = g.iter().map(|x| -x).collect();
            slope = dotp(&g, &d);
            s_hist.clear();
            y_hist.clear();
        }
        if slope.abs() < 1e-14 {
            break;
        }
        // Backtracking Armijo line search.
        let mut step = 1.0;
        let mut accepted = None;
        for _ in 0..30 {
            let zn: Vec<f64> = z.iter().zip(&d).map(|(a, b)| a + step * b).collect();
            let fnew = eval(q, f, &zn, mu, &mut gn);
            if fnew <= fz + 1e-4 * step * slope {
                accepted = Some((zn, fnew));
                break;
            }
            step *= 0.5;
        }
        let Some((zn, fnew)) = accepted else { break };
        let s: Vec<f64> = zn.iter().zip(&z).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = gn.iter().zip(&g).map(|(a, b)| a - b).collect();
        if dotp(&s, &y) > 1e-12 {
            s_hist.push(s);
            y_hist.push(y);
            if s_hist.len() > opts.memory {
                s_hist.remove(0);
                y_hist.remove(0);
            }
        }
        let done = (fz - fnew).abs() <= 1e-10 * fz.abs().max(1.0);
        z = zn;
        fz = fnew;
        g.copy_from_slice(&gn);
        hist.push(fz);
        if done {
            break;
        }
    }
    (z, hist)
}


/// Integer correspondence closest to the relaxed `p` (given by `z`).
fn project(q: &Qap, f: &Flat, z: &[f64]) -> Vec<usize> {
    match q.constraint {
        Constraint::Surjective => (0..q.n)
            .map(|i| {
                let r = f.start[i]..f.start[i + 1];
                let k = r.clone().max_by(|&a, &b| z[a].total_cmp(&z[b]).then(b.cmp(&a))).unwrap();
                f.y[k]
            })
            .collect(),
        Constraint::Bijective => {
            // Maximise the total log-probability: cost = -(z - logsumexp(z_i)); non-candidates
            // get a prohibitive cost.
            let big = 1e9;
            let mut cost = vec![big; q.n * q.ny];
            for i in 0..q.n {
                let r = f.start[i]..f.start[i + 1];
                let mx = z[r.clone()].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let lse = mx + z[r.clone()].iter().map(|x| (x - mx).exp()).sum::<f64>().ln();
                for k in r {
                    cost[i * q.ny + f.y[k]] = (lse - z[k]).min(big / 2.0);
                }
            }
            assign(&cost, q.n, q.ny)
        }
    }
}

/// Refines the feasible assignment `initial` by relax-and-project rounds.
pub fn relaxed_refine(q: &Qap, initial: &[usize], opts: &RelaxedOptions) -> RelaxedResult {
    let f = flatten(q);
    let mean_b = {
        let all: Vec<f64> = q.b.iter().flatten().cloned().collect();
        (all.iter().sum::<f64>() / all.len().max(1) as f64).max(1e-12)
    };
    let mu = opts.penalty * mean_b;
    let mut a = initial.to_vec();
    let mut best = q.objective(&a);
    let mut history = vec![best];
    let mut rounds = 0;
    for _ in 0..opts.rounds {
        rounds += 1;
        // Start near the current integer solution.
        let z0: Vec<f64> = (0..f.y.len()).map(|k| if f.y[k] == a[f.owner[k]] { 2.0 } else { 0.0 }).collect();
        let (z, _) = lbfgs(q, &f, z0, mu, opts);
        let next = project(q, &f, &z);
        if !q.feasible(&next) || next == a {
            break;
        }
        let c = q.objective(&next);
        if c >= best {
            break;
        }
        a = next;
        best = c;
        history.push(c);
    }
    RelaxedResult { assignment: a, history, rounds }
}

/// L-BFGS on the relaxation from `z0`, exposed for tests: the objective values per iteration.
pub fn relaxation_trace(q: &Qap, initial: &[usize], opts: &RelaxedOptions) -> Vec<f64> {
    let f = flatten(q);
    let z0: Vec<f64> = (0..f.y.len()).map(|k| if f.y[k] == initial[f.owner[k]] { 2.0 } else { 0.0 }).collect();
    lbfgs(q, &f, z0, 0.0, opts).1
}
