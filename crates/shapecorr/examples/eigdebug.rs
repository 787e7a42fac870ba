use shapecorr::laplacian::{LaplaceBeltrami, MassKind};
use shapecorr::spectral::*;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let lvl: usize = a[1].parse().unwrap();
    let k: usize = a[2].parse().unwrap();
    let m = shapecorr::shapes::icosphere(lvl, 1.0);
    let lb = LaplaceBeltrami::new(&m, MassKind::Voronoi).unwrap();
    let r = smallest_eigenpairs(&lb, k, &EigenOptions { dense_threshold: 0, max_restarts: 12, ..Default::default() });
    match r { Ok((p, i)) => println!("krylov {:?} {:?}", &p.values[..5], i), Err(e) => println!("{e}") }
}
