//! Micro-benchmark of the exact nearest-neighbour searches of the dense stage: the plain
//! blocked search (`dense::nn::nearest_rows`) against the search pruned by clusters of B's
//! vertices (`dense::nn_clustered`), on the pointwise maps of ZoomOut: points `phi_B C^T`,
//! queries `phi_A` (the first `k` area-normalised eigenfunctions), with `C` the functional map
//! of a given vertex map from A to B (`map.txt` of `shapecorr match A B`); the intermediate
//! maps have 1000 queries, the final one every vertex of A. Checks that both give the same
//! answers and prints the best of 5 times of each (`RAYON_NUM_THREADS=1` for one thread).
//!
//! Usage: `cargo run --release --example nn_bench -- A B MAP [CLUSTER_SIZE]` (run from the
//! project's root).

use shapecorr::dense::nn::nearest_rows;
use shapecorr::dense::nn_clustered::{nearest_rows_clustered, Clusters, CLUSTER_SIZE};
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: nn_bench A B MAP [CLUSTER_SIZE] (MAP: map.txt of `shapecorr match A B`, one vertex of B per line)".into());
    }
    for f in &args[..3] {
        if !PathBuf::from(f).is_file() {
            return Err(format!("{f}: no such file (the benchmark data is in ../shared/data)").into());
        }
    }
    let size: usize = match args.get(3) {
        Some(s) => s.parse().map_err(|_| format!("cluster size {s:?} is not a number"))?,
        None => CLUSTER_SIZE,
    };
    let a = shapecorr::correspond::Prepared::new(shapecorr::io::read_mesh(&args[0])?, 100)?;
    let b = shapecorr::correspond::Prepared::new(shapecorr::io::read_mesh(&args[1])?, 100)?;
    let map: Vec<usize> = std::fs::read_to_string(&args[2])?.lines().map(|l| l.trim().parse::<usize>()).collect::<Result<_, _>>()?;
    if map.len() != a.mesh.num_vertices() || map.iter().any(|&j| j >= b.mesh.num_vertices()) {
        return Err(format!("{}: not a map from {} to {}", args[2], args[0], args[1]).into());
    }
    let (ea, eb) = (a.pairs.area_normalized(a.area()), b.pairs.area_normalized(b.area()));
    let mass_a: Vec<f64> = a.lb.mass.iter().map(|m| m / a.area()).collect();
    let (na, nb) = (a.mesh.num_vertices(), b.mesh.num_vertices());
    let t = Instant::now();
    let clusters = Clusters::of_positions(&b.mesh.positions, size);
    println!("{} -> {}: {} clusters of B in {:.4} s", args[0], args[1], clusters.num_clusters(), t.elapsed().as_secs_f64());
    for &k in &[30usize, 60, 100] {
        let c = shapecorr::dense::zoomout::fmap_from_pointwise(ea.vectors.as_ref(), &mass_a, eb.vectors.as_ref(), &map, k, k);
        let points = faer::Mat::from_fn(nb, k, |i, j| (0..k).map(|l| eb.vectors[(i, l)] * c[(j, l)]).sum::<f64>());
        for &nq in &[1000usize, na] {
            let queries = faer::Mat::from_fn(nq, k, |i, j| ea.vectors[((i * 7) % na, j)]);
            let (mut plain, mut fast, mut same) = (f64::INFINITY, f64::INFINITY, true);
            for _ in 0..5 {
                let t = Instant::now();
                let x = nearest_rows(points.as_ref(), queries.as_ref());
                plain = plain.min(t.elapsed().as_secs_f64());
                let t = Instant::now();
                let y = nearest_rows_clustered(points.as_ref(), queries.as_ref(), &clusters);
                fast = fast.min(t.elapsed().as_secs_f64());
                same &= x == y;
            }
            println!("k {k:3} queries {nq:5}: plain {plain:.4} s, clustered {fast:.4} s, ratio {:.2}, same answers: {same}", fast / plain);
            if !same {
                return Err("the clustered search disagrees with the plain one".into());
            }
        }
    }
    Ok(())
}
