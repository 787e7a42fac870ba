//! Symmetry-aware eigenfunction descriptors: the sign sequences relating the eigenfunctions of
//! two shapes.
//!
//! For eigenfunctions `phi_i^X`, `phi_i^Y` with simple (non-repeated) eigenvalues, an isometry
//! `T: X -> Y` gives `phi_i^Y o T = s_i phi_i^X` with `s_i = +-1`. The descriptor of a point is
//! then `f_X = [phi_1 .. phi_d]` on X and `f_Y = [s_1 phi_1 .. s_d phi_d]` on Y.
//!
//! The signs are found as follows:
//! 1. Eigenvalues that repeat within a shape (relative gap below `repeat_tol`) are skipped.
//! 2. The sign of each function whose value distribution is asymmetric is fixed by comparing
//!    the distribution of `phi_i^X` with those of `+phi_i^Y` and `-phi_i^Y`.
//! 3. The remaining functions are anti-symmetric under an intrinsic symmetry. Their relative
//!    signs come from the products `phi_i phi_j`, which are symmetric and whose distributions
//!    tell `s_i s_j`. Distributions are area-weighted and compared by the 1-D Wasserstein
//!    distance.
//! 4. Each group of functions tied together this way keeps one free sign, so the candidates are
//!    the sign choices of the groups.
//! 5. Each candidate gets a distribution cost. It is also labelled orientation-preserving or
//!    -reversing by the triple products `I(a, b, c) = int <n, grad phi_a x grad phi_b> phi_c`:
//!    they keep their sign under an orientation-preserving map and flip under a reversing one.
//!    Candidates close to the best cost come first, orientation-preserving
//!    before reversing; for a bilaterally symmetric shape that is the direct map, then the
//!    reflected one.
//!
//! Signs are indexed like the eigenpairs (index 0 is the constant); unused indices get 0.
//! Both meshes must be consistently oriented (outward normals) for the orientation labels.

use crate::error::{Error, Result};
use crate::mesh::{cross, dot, norm, sub, Mesh};
use crate::spectral::Eigenpairs;

/// Options of [`sign_sequences`].
#[derive(Clone, Debug)]
pub struct SignOptions {
    /// Number of non-constant eigenfunctions examined (indices `1..=count`).
    pub count: usize,
    /// Eigenvalue `i` counts as repeated when `|lambda_i - lambda_j| < repeat_tol * lambda_i`
    /// for a neighbour `j`, in either shape.
    pub repeat_tol: f64,
    /// A sign is decided when `|d+ - d-| >= decide * max(d+, d-)` and
    /// `max(d+, d-) >= min_asymmetry` (distances of distributions scaled to unit RMS).
    pub decide: f64,
    pub min_asymmetry: f64,
    /// Candidates with cost at most `plausible_ratio * best + min_asymmetry / 1000` are the
    /// plausible ones.
    pub plausible_ratio: f64,
    /// Most candidates returned.
    pub max_candidates: usize,
}

impl Default for SignOptions {
    fn default() -> Self {
        SignOptions { count: 8, repeat_tol: 0.05, decide: 0.5, min_asymmetry: 0.05, plausible_ratio: 1.5, max_candidates: 4 }
    }
}

/// One candidate sign sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SignCandidate {
    /// `+1`, `-1`, or 0 for indices not used (constant, repeated, beyond `count`).
    pub signs: Vec<i8>,
    /// Distribution mismatch (lower is better).
    pub cost: f64,
    /// Triple-product agreement in `[-1, 1]`: positive for an orientation-preserving map.
    pub orientation_score: f64,
    pub preserving: bool,
}

/// Result of [`sign_sequences`].
#[derive(Clone, Debug)]
pub struct SignAnalysis {
    /// Eigenfunction indices used (simple eigenvalues among `1..=count`).
    pub used: Vec<usize>,
    /// Those whose sign was fixed by their own distribution.
    pub fixed: Vec<usize>,
    /// Those whose sign needed the products (anti-symmetric functions).
    pub ambiguous: Vec<usize>,
    /// Ranked candidates (best first).
    pub candidates: Vec<SignCandidate>,
}

/// A shape's data for the sign analysis.
pub struct SignInput<'a> {
    pub mesh: &'a Mesh,
    pub pairs: &'a Eigenpairs,
    /// Lumped mass, length `V`.
    pub mass: &'a [f64],
}

const QUANTILES: usize = 256;

/// Area-weighted quantile function of `values` sampled at `QUANTILES` mid-points.
fn quantiles(values: &[f64], mass: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let total: f64 = mass.iter().sum();
    let mut out = Vec::with_capacity(QUANTILES);
    let mut acc = 0.0;
    let mut k = 0;
    for q in 0..QUANTILES {
        let p = (q as f64 + 0.5) / QUANTILES as f64 * total;
        while k + 1 < idx.len() && acc + mass[idx[k]] < p {
            acc += mass[idx[k]];
            k += 1;
        }
        out.push(values[idx[k]]);
    }
    out
}

/// 1-D Wasserstein distance between two quantile functions (`neg`: of the negated second).
fn w1(a: &[f64], b: &[f64], neg: bool) -> f64 {
    let n = a.len();
    let s: f64 = if neg {
        (0..n).map(|i| (a[i] + b[n - 1 - i]).abs()).sum()
    } else {
        (0..n).map(|i| (a[i] - b[i]).abs()).sum()
    };
    s / n as f64
}

fn simple_indices(values: &[f64], upto: usize, tol: f64) -> Vec<bool> {
    (0..values.len())
        .map(|i| {
            i >= 1
                && i <= upto
                && values[i] > 0.0
                && (i < 2 || values[i] - values[i - 1] >= tol * values[i])
                && (i + 1 >= values.len() || values[i + 1] - values[i] >= tol * values[i])
        })
        .collect()
}

/// Per-face `area * <n, grad f x grad g>` for all pairs of the used functions, and face means.
struct TripleData {
    /// `cross[(a, b)][f]` for `a < b` positions in `used`.
    cross: Vec<Vec<f64>>,
    /// `mean[c][f]`: mean of function `used[c]` on face f.
    mean: Vec<Vec<f64>>,
}

fn triple_data(input: &SignInput<'_>, used: &[usize], scale: f64) -> TripleData {
    let m = input.mesh;
    let p = &m.positions;
    let grads: Vec<Vec<[f64; 3]>> = used
        .iter()
        .map(|&i| {
            m.faces
                .iter()
                .map(|t| {
                    let nrm = cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]));
                    let a2 = norm(nrm);
                    let nn = [nrm[0] / a2, nrm[1] / a2, nrm[2] / a2];
                    let mut g = [0.0; 3];
                    for k in 0..3 {
                        let e = sub(p[t[(k + 2) % 3]], p[t[(k + 1) % 3]]);
                        let ne = cross(nn, e);
                        let u = input.pairs.vectors[(t[k], i)] * scale;
                        for c in 0..3 {
                            g[c] += u * ne[c] / a2;
                        }
                    }
                    g
                })
                .collect()
        })
        .collect();
    let normals: Vec<([f64; 3], f64)> = m
        .faces
        .iter()
        .map(|t| {
            let nrm = cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]));
            let a2 = norm(nrm);
            ([nrm[0] / a2, nrm[1] / a2, nrm[2] / a2], 0.5 * a2)
        })
        .collect();
    let d = used.len();
    let mut crossv = Vec::new();
    for a in 0..d {
        for b in a + 1..d {
            crossv.push(
                (0..m.faces.len())
                    .map(|f| normals[f].1 * dot(normals[f].0, cross(grads[a][f], grads[b][f])))
                    .collect(),
            );
        }
    }
    let mean = used
        .iter()
        .map(|&i| m.faces.iter().map(|t| scale * t.iter().map(|&v| input.pairs.vectors[(v, i)]).sum::<f64>() / 3.0).collect())
        .collect();
    TripleData { cross: crossv, mean }
}

/// The ranked sign sequences relating the eigenfunctions of `x` and `y`.
pub fn sign_sequences(x: &SignInput<'_>, y: &SignInput<'_>, opts: &SignOptions) -> Result<SignAnalysis> {
    let k = x.pairs.values.len().min(y.pairs.values.len());
    if k < 2 {
        return Err(Error::InvalidArgument("sign sequences need at least 2 eigenpairs per shape".into()));
    }
    let upto = opts.count.min(k - 1);
    let (sx, sy) = (simple_indices(&x.pairs.values[..k], upto, opts.repeat_tol), simple_indices(&y.pairs.values[..k], upto, opts.repeat_tol));
    let used: Vec<usize> = (1..=upto).filter(|&i| sx[i] && sy[i]).collect();
    let d = used.len();
    if d == 0 {
        return Err(Error::InvalidArgument(format!(
            "no simple eigenvalue among the first {upto}: the shapes are too symmetric for sign sequences (raise count or lower repeat_tol)"
        )));
    }
    // Values scaled to unit RMS (phi is M-normalised, so phi * sqrt(area) has RMS 1).
    let (ax, ay) = (x.mass.iter().sum::<f64>().sqrt(), y.mass.iter().sum::<f64>().sqrt());
    let col = |inp: &SignInput<'_>, i: usize, s: f64| -> Vec<f64> { (0..inp.pairs.vectors.nrows()).map(|v| inp.pairs.vectors[(v, i)] * s).collect() };
    let fx: Vec<Vec<f64>> = used.iter().map(|&i| col(x, i, ax)).collect();
    let fy: Vec<Vec<f64>> = used.iter().map(|&i| col(y, i, ay)).collect();
    let qx: Vec<Vec<f64>> = fx.iter().map(|f| quantiles(f, x.mass)).collect();
    let qy: Vec<Vec<f64>> = fy.iter().map(|f| quantiles(f, y.mass)).collect();
    // Single functions: (d+, d-).
    let single: Vec<(f64, f64)> = (0..d).map(|a| (w1(&qx[a], &qy[a], false), w1(&qx[a], &qy[a], true))).collect();
    let decided = |(dp, dm): (f64, f64)| (dp - dm).abs() >= opts.decide * dp.max(dm) && dp.max(dm) >= opts.min_asymmetry;
    let mut sign = vec![0i8; d];
    let (mut fixed, mut ambiguous) = (Vec::new(), Vec::new());
    for a in 0..d {
        if decided(single[a]) {
            sign[a] = if single[a].0 <= single[a].1 { 1 } else { -1 };
            fixed.push(a);
        } else {
            ambiguous.push(a);
        }
    }
    // Products of pairs: (d+, d-) for s_a s_b = +1 / -1.
    let mut pair = vec![vec![(0.0, 0.0); d]; d];
    for a in 0..d {
        for b in a + 1..d {
            let px: Vec<f64> = fx[a].iter().zip(&fx[b]).map(|(u, v)| u * v).collect();
            let py: Vec<f64> = fy[a].iter().zip(&fy[b]).map(|(u, v)| u * v).collect();
            let (qa, qb) = (quantiles(&px, x.mass), quantiles(&py, y.mass));
            pair[a][b] = (w1(&qa, &qb, false), w1(&qa, &qb, true));
            pair[b][a] = pair[a][b];
        }
    }
    // Tie the ambiguous functions together by their most confident products (Kruskal).
    let mut edges: Vec<(f64, usize, usize, i8)> = Vec::new();
    for (ia, &a) in ambiguous.iter().enumerate() {
        for &b in &ambiguous[ia + 1..] {
            let (dp, dm) = pair[a][b];
            if decided((dp, dm)) {
                edges.push(((dp - dm).abs() / dp.max(dm), a, b, if dp <= dm { 1 } else { -1 }));
            }
        }
    }
    edges.sort_by(|p, q| q.0.total_cmp(&p.0));
    let mut group: Vec<usize> = (0..d).collect();
    let mut parity = vec![1i8; d]; // sign relative to the group's root
    fn root(g: &mut [usize], par: &mut [i8], a: usize) -> (usize, i8) {
        let mut r = a;
        let mut s = 1i8;
        while g[r] != r {
            s *= par[r];
            r = g[r];
        }
        (r, s)
    }
    for &(_, a, b, rel) in &edges {
        let (ra, pa) = root(&mut group, &mut parity, a);
        let (rb, pb) = root(&mut group, &mut parity, b);
        if ra != rb {
            group[rb] = ra;
            parity[rb] = pa * pb * rel;
        }
    }
    let mut roots: Vec<usize> = ambiguous.iter().map(|&a| root(&mut group, &mut parity, a).0).collect();
    roots.sort_unstable();
    roots.dedup();
    if roots.len() > 12 {
        return Err(Error::InvalidArgument(format!("{} independent sign groups: too many candidates", roots.len())));
    }
    let tx = triple_data(x, &used, ax);
    let ty = triple_data(y, &used, ay);
    let mut candidates = Vec::new();
    for bits in 0..(1u32 << roots.len()) {
        let mut s = sign.clone();
        for &a in &ambiguous {
            let (r, p) = root(&mut group, &mut parity, a);
            let ri = roots.iter().position(|&q| q == r).unwrap();
            s[a] = p * if bits >> ri & 1 == 1 { -1 } else { 1 };
        }
        let mut cost: f64 = (0..d).map(|a| if s[a] > 0 { single[a].0 } else { single[a].1 }).sum();
        for a in 0..d {
            for b in a + 1..d {
                cost += if s[a] * s[b] > 0 { pair[a][b].0 } else { pair[a][b].1 };
            }
        }
        // Orientation: sum over triples of s_a s_b s_c I_X I_Y, normalised.
        let (mut agree, mut total) = (0.0, 0.0);
        let mut idx = 0;
        for a in 0..d {
            for b in a + 1..d {
                for c in 0..d {
                    let ix: f64 = tx.cross[idx].iter().zip(&tx.mean[c]).map(|(u, v)| u * v).sum();
                    let iy: f64 = ty.cross[idx].iter().zip(&ty.mean[c]).map(|(u, v)| u * v).sum();
                    agree += (s[a] * s[b] * s[c]) as f64 * ix * iy;
                    total += (ix * iy).abs();
                }
                idx += 1;
            }
        }
        let score = if total > 0.0 { agree / total } else { 0.0 };
        let mut full = vec![0i8; k];
        for (a, &i) in used.iter().enumerate() {
            full[i] = s[a];
        }
        candidates.push(SignCandidate { signs: full, cost, orientation_score: score, preserving: score >= 0.0 });
    }
    let best = candidates.iter().map(|c| c.cost).fold(f64::INFINITY, f64::min);
    // The absolute slack keeps exact ties (costs near zero) together.
    let plausible = |c: &SignCandidate| c.cost <= opts.plausible_ratio * best + 1e-3 * opts.min_asymmetry;
    candidates.sort_by(|p, q| {
        plausible(q)
            .cmp(&plausible(p))
            .then(if plausible(p) { q.preserving.cmp(&p.preserving) } else { std::cmp::Ordering::Equal })
            .then(p.cost.total_cmp(&q.cost))
    });
    candidates.truncate(opts.max_candidates.max(1));
    Ok(SignAnalysis {
        used: used.clone(),
        fixed: fixed.iter().map(|&a| used[a]).collect(),
        ambiguous: ambiguous.iter().map(|&a| used[a]).collect(),
        candidates,
    })
}
