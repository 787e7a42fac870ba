use shapecorr::laplacian::{LaplaceBeltrami, MassKind};
use shapecorr::spectral::*;
fn main() {
    let m = shapecorr::shapes::icosphere(3, 1.0);
    let lb = LaplaceBeltrami::new(&m, MassKind::Voronoi).unwrap();
    let (d, _) = smallest_eigenpairs(&lb, 20, &EigenOptions { dense_threshold: 100000, ..Default::default() }).unwrap();
    println!("dense {:?}", &d.values[..20]);
    let r = smallest_eigenpairs(&lb, 20, &EigenOptions { dense_threshold: 0, block_size: 4, max_restarts: 20, ..Default::default() });
    match r { Ok((p, i)) => println!("krylov {:?} {:?}", p.values, i), Err(e) => println!("{e}") }
}
