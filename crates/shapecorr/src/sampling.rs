//! Farthest point sampling with geodesic (fast-marching) distances.
//!
//! Convention: the first sample is the vertex farthest from vertex 0 (ties go to the smallest
//! index), so the sampling is deterministic; each next sample is the vertex farthest from all
//! previous ones. Samples are 0-based vertex indices, in sampling order.

use crate::error::{Error, Result};
use crate::geodesic::{FastMarching, Source};
use rayon::prelude::*;

/// Options of [`farthest_point_sampling`].
#[derive(Clone, Debug)]
pub struct FpsOptions {
    /// After the greedy pass, re-place each sample at the vertex farthest from the other
    /// samples while that increases its distance to them ("two-optimal" refinement).
    pub two_optimal: bool,
    /// Most refinement rounds (each visits every sample once).
    pub max_rounds: usize,
}

impl Default for FpsOptions {
    fn default() -> Self {
        FpsOptions { two_optimal: false, max_rounds: 10 }
    }
}

/// Result of a sampling.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampling {
    /// Sample vertices (0-based), in sampling order.
    pub samples: Vec<usize>,
    /// Covering radius: the largest distance from a vertex to its nearest sample.
    pub covering_radius: f64,
    /// Refinement rounds run (0 without `two_optimal`).
    pub rounds: usize,
    /// Samples moved by the refinement.
    pub moves: usize,
}

fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for i in 1..v.len() {
        if v[i] > v[best] {
            best = i;
        }
    }
    best
}

/// `count` farthest points of the mesh behind `fm`. Each new sample updates the running
/// distance-to-samples with a front that stops where it no longer improves it.
pub fn farthest_point_sampling(fm: &FastMarching, count: usize, opts: &FpsOptions) -> Result<Sampling> {
    let n = fm.num_vertices();
    if count == 0 || count > n {
        return Err(Error::InvalidArgument(format!("cannot take {count} samples from a mesh of {n} vertices")));
    }
    let d0 = fm.distances(&[Source::Vertex(0)], f64::INFINITY)?;
    let mut samples = vec![argmax(&d0)];
    let mut dmin = fm.distances(&[Source::Vertex(samples[0])], f64::INFINITY)?;
    while samples.len() < count {
        let next = argmax(&dmin);
        if dmin[next] == 0.0 {
            return Err(Error::InvalidArgument(format!(
                "only {} distinct samples exist (the remaining vertices coincide with samples)",
                samples.len()
            )));
        }
        samples.push(next);
        let d = fm.distances_below(&[Source::Vertex(next)], &dmin)?;
        for (m, x) in dmin.iter_mut().zip(&d) {
            *m = m.min(*x);
        }
    }
    let (mut rounds, mut moves) = (0, 0);
    if opts.two_optimal && count > 1 {
        (rounds, moves) = two_optimal(fm, &mut samples, opts.max_rounds)?;
        dmin = vec![f64::INFINITY; n];
        for f in fm.distances_each(&samples)? {
            for (m, x) in dmin.iter_mut().zip(&f) {
                *m = m.min(*x);
            }
        }
    }
    let covering_radius = dmin.iter().cloned().fold(0.0, f64::max);
    Ok(Sampling { samples, covering_radius, rounds, moves })
}

/// Moves each sample to the vertex farthest from the other samples while that increases its
/// distance to them. Keeps, per vertex, the nearest and second-nearest sample.
fn two_optimal(fm: &FastMarching, samples: &mut [usize], max_rounds: usize) -> Result<(usize, usize)> {
    let n = fm.num_vertices();
    let s = samples.len();
    let mut fields = fm.distances_each(samples)?;
    let nearest_two = |fields: &[Vec<f64>], v: usize| -> (usize, usize) {
        let (mut a, mut b) = (usize::MAX, usize::MAX);
        for j in 0..fields.len() {
            if a == usize::MAX || fields[j][v] < fields[a][v] {
                b = a;
                a = j;
            } else if b == usize::MAX || fields[j][v] < fields[b][v] {
                b = j;
            }
        }
        (a, b)
    };
    let mut near: Vec<(usize, usize)> = (0..n).into_par_iter().map(|v| nearest_two(&fields, v)).collect();
    let (mut rounds, mut moves) = (0, 0);
    while rounds < max_rounds {
        rounds += 1;
        let mut moved = false;
        for i in 0..s {
            // Distance to the nearest other sample, at every vertex.
            let others = |v: usize| {
                let (a, b) = near[v];
                let j = if a == i { b } else { a };
                fields[j][v]
            };
            let current = others(samples[i]);
            let (mut best, mut best_v) = (current, samples[i]);
            for v in 0..n {
                let o = others(v);
                if o > best {
                    best = o;
                    best_v = v;
                }
            }
            if best > current * (1.0 + 1e-9) && !samples.contains(&best_v) {
                samples[i] = best_v;
                fields[i] = fm.distances(&[Source::Vertex(best_v)], f64::INFINITY)?;
                near = (0..n).into_par_iter().map(|v| nearest_two(&fields, v)).collect();
                moved = true;
                moves += 1;
            }
        }
        if !moved {
            break;
        }
    }
    Ok((rounds, moves))
}
