//! Fast marching and Dijkstra against exact distances on generated meshes.

use shapecorr::geodesic::{dijkstra, fast_marching, CachedRows, DistanceRows, FastMarching, Source};
use shapecorr::{shapes, Mesh};

/// Flat grid sheared by `shear` cells per row: with a positive shear, half of its triangles
/// are obtuse. Distances in it are Euclidean.
pub(crate) fn sheared_grid(n: usize, shear: f64) -> Mesh {
    let mut m = shapes::grid(n, n, 1.0, 1.0);
    for p in &mut m.positions {
        p[0] += shear * p[1];
    }
    m
}

fn mean_rel_error(mesh: &Mesh, d: &[f64], src: usize) -> f64 {
    let s = mesh.positions[src];
    let mut err = 0.0;
    let mut cnt = 0;
    for (v, p) in mesh.positions.iter().enumerate() {
        let e = ((p[0] - s[0]).powi(2) + (p[1] - s[1]).powi(2) + (p[2] - s[2]).powi(2)).sqrt();
        if e > 0.2 {
            err += (d[v] - e).abs() / e;
            cnt += 1;
        }
    }
    err / cnt as f64
}

#[test]
fn flat_grid_distances_converge_to_euclidean_including_obtuse_triangles() {
    for shear in [0.0, 0.8] {
        let mut prev = f64::INFINITY;
        for n in [10, 20, 40] {
            let m = sheared_grid(n, shear);
            let src = (n / 2) * (n + 1) + n / 3;
            let d = fast_marching(&m, &[Source::Vertex(src)]).unwrap();
            let e = mean_rel_error(&m, &d, src);
            assert!(e < prev, "shear {shear}: error did not shrink ({prev} -> {e})");
            prev = e;
        }
        // First-order scheme: near a point source its error decays slowly (measured 2.2% at n = 40).
        assert!(prev < 0.03, "shear {shear}: error {prev} at the finest grid");
    }
}

#[test]
fn sphere_distance_is_radius_times_angle() {
    let r = 2.0;
    let m = shapes::icosphere(4, r);
    let d = fast_marching(&m, &[Source::Vertex(0)]).unwrap();
    let s = m.positions[0];
    let (mut sum, mut cnt) = (0.0, 0);
    for (v, p) in m.positions.iter().enumerate() {
        let c = (p[0] * s[0] + p[1] * s[1] + p[2] * s[2]) / (r * r);
        let exact = r * c.clamp(-1.0, 1.0).acos();
        if exact > 0.5 {
            sum += (d[v] - exact).abs() / exact;
            cnt += 1;
        }
    }
    let mean = sum / cnt as f64;
    assert!(mean < 0.02, "mean relative error {mean}");
}

#[test]
fn cylinder_distance_along_the_axis_is_exact_and_fmm_beats_dijkstra() {
    let m = shapes::cylinder(48, 40, 1.0, 4.0);
    let d = fast_marching(&m, &[Source::Vertex(0)]).unwrap();
    let dj = dijkstra(&m, &[0], f64::INFINITY).unwrap();
    // Straight up the generator line: vertex (0, j).
    for j in 0..=40 {
        let v = j * 48;
        assert!((d[v] - 0.1 * j as f64).abs() < 1e-9, "{} vs {}", d[v], 0.1 * j as f64);
    }
    let (mut efm, mut edj) = (0.0, 0.0);
    for (v, p) in m.positions.iter().enumerate() {
        let ang = p[1].atan2(p[0]).abs();
        let exact = (ang * ang + p[2] * p[2]).sqrt();
        if exact > 0.3 {
            efm += (d[v] - exact).abs() / exact;
            edj += (dj[v] - exact).abs() / exact;
        }
        assert!(dj[v] >= d[v] - 1e-9, "Dijkstra must not be shorter than fast marching");
    }
    assert!(efm < 0.5 * edj, "fast marching {efm} vs dijkstra {edj}");
}

#[test]
fn symmetry_triangle_inequality_radius_and_unreachable() {
    let m = shapes::torus(40, 20, 1.0, 0.4);
    let fm = FastMarching::new(&m);
    let (a, b, c) = (0, 333, 611);
    let da = fm.distances(&[Source::Vertex(a)], f64::INFINITY).unwrap();
    let db = fm.distances(&[Source::Vertex(b)], f64::INFINITY).unwrap();
    let dc = fm.distances(&[Source::Vertex(c)], f64::INFINITY).unwrap();
    assert!((da[b] - db[a]).abs() < 0.02 * da[b], "{} vs {}", da[b], db[a]);
    assert!((da[c] - dc[a]).abs() < 0.02 * da[c], "{} vs {}", da[c], dc[a]);
    assert!(da[c] <= da[b] + db[c] + 0.02 * da[c]);
    assert!(db[c] <= db[a] + da[c] + 0.02 * db[c] && dc[b] <= dc[a] + da[b] + 0.02 * dc[b]);
    assert!(da.iter().all(|&x| x >= 0.0 && x.is_finite()));
    assert_eq!(da.iter().filter(|&&x| x == 0.0).count(), 1);
    let local = fm.distances(&[Source::Vertex(a)], 0.5).unwrap();
    for v in 0..m.num_vertices() {
        if da[v] <= 0.45 {
            assert_eq!(local[v], da[v]);
        }
        if local[v].is_finite() {
            assert!(local[v] <= 0.5 + 1e-12);
        }
    }
    // Two components: the second is unreachable.
    let mut two = shapes::grid(4, 4, 1.0, 1.0);
    let off = two.positions.len();
    let g = shapes::grid(4, 4, 1.0, 1.0);
    two.positions.extend(g.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    two.faces.extend(g.faces.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    let d = fast_marching(&two, &[Source::Vertex(0)]).unwrap();
    assert!(d[off..].iter().all(|x| x.is_infinite()));
    assert!(d[..off].iter().all(|x| x.is_finite()));
}

#[test]
fn face_sources_and_multiple_sources() {
    let m = shapes::grid(20, 20, 1.0, 1.0);
    let d = fast_marching(&m, &[Source::Face { face: 0, bary: [1.0 / 3.0; 3] }]).unwrap();
    let x = [1.0 / 60.0 * 2.0, 1.0 / 60.0, 0.0];
    for (v, p) in m.positions.iter().enumerate().step_by(7) {
        let e = ((p[0] - x[0]).powi(2) + (p[1] - x[1]).powi(2)).sqrt();
        if e > 0.5 {
            assert!((d[v] - e).abs() < 0.05 * e, "{} vs {e}", d[v]);
        }
    }
    // A face source at a corner is that vertex.
    let corner = fast_marching(&m, &[Source::Face { face: 0, bary: [1.0, 0.0, 0.0] }]).unwrap();
    assert_eq!(corner, fast_marching(&m, &[Source::Vertex(m.faces[0][0])]).unwrap());
    let both = fast_marching(&m, &[Source::Vertex(0), Source::Vertex(440)]).unwrap();
    let d0 = fast_marching(&m, &[Source::Vertex(0)]).unwrap();
    let d1 = fast_marching(&m, &[Source::Vertex(440)]).unwrap();
    for v in 0..m.num_vertices() {
        // Equal up to the first-order mixing of the two fronts where they meet.
        let m01 = d0[v].min(d1[v]);
        assert!((both[v] - m01).abs() <= 0.05 * m01 + 1e-12, "{} vs {m01}", both[v]);
    }
    assert!(fast_marching(&m, &[Source::Vertex(10_000)]).is_err());
    assert!(fast_marching(&m, &[Source::Face { face: 0, bary: [0.5, 0.6, -0.1] }]).is_err());
}

mod heat_and_sampling {
    use super::sheared_grid;
    use shapecorr::geodesic::{FastMarching, Source};
    use shapecorr::heat::{HeatDistanceSolver, HeatOptions};
    use shapecorr::intrinsic::IntrinsicTriangulation;
    use shapecorr::sampling::{farthest_point_sampling, FpsOptions};
    use shapecorr::shapes;

    fn heat_error(mesh: &shapecorr::Mesh, src: usize, opts: &HeatOptions) -> f64 {
        let d = HeatDistanceSolver::new(mesh, opts).unwrap().distance(&[src]).unwrap();
        let s = mesh.positions[src];
        let (mut e, mut c) = (0.0, 0);
        for (v, p) in mesh.positions.iter().enumerate() {
            let ex = ((p[0] - s[0]).powi(2) + (p[1] - s[1]).powi(2)).sqrt();
            if ex > 0.2 {
                e += (d[v] - ex).abs() / ex;
                c += 1;
            }
        }
        e / c as f64
    }

    #[test]
    fn heat_method_error_shrinks_with_the_time_step() {
        let m = shapes::grid(60, 60, 1.0, 1.0);
        let src = 30 * 61 + 30;
        // The smoothing error shrinks with t until the spatial error (t ~ h^2) dominates.
        let errs: Vec<f64> = [64.0, 16.0, 4.0, 1.0]
            .iter()
            .map(|&tf| heat_error(&m, src, &HeatOptions { time_factor: tf, ..Default::default() }))
            .collect();
        assert!(errs[0] > errs[1] && errs[1] > errs[2], "{errs:?}");
        assert!(errs[3] < 0.02, "{errs:?}");
    }

    #[test]
    fn intrinsic_delaunay_flips_obtuse_grids_and_helps_the_heat_method() {
        let m = sheared_grid(40, 1.5);
        let mut tri = IntrinsicTriangulation::from_mesh(&m);
        assert!(!tri.is_delaunay(1e-12));
        tri.make_delaunay();
        assert!(tri.flips > 0 && tri.is_delaunay(1e-9));
        let src = 20 * 41 + 20;
        let plain = heat_error(&m, src, &HeatOptions { intrinsic_delaunay: false, ..Default::default() });
        let idt = heat_error(&m, src, &HeatOptions::default());
        assert!(idt < plain, "intrinsic {idt} vs plain {plain}");
        assert!(idt < 0.05, "{idt}");
        // The heat distance on a sphere is close to R * angle too.
        let s = shapes::icosphere(4, 1.0);
        let d = HeatDistanceSolver::new(&s, &HeatOptions::default()).unwrap().distance(&[0]).unwrap();
        let far = (0..s.num_vertices()).max_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap();
        assert!((d[far] - std::f64::consts::PI).abs() < 0.1, "antipode at {}", d[far]);
    }

    /// Heat-method rows (the solver's `DistanceRows`, solved in blocks of 16 sources, the last
    /// of 11, which the face loop's lanes of 8 pad): each row is its source's own distance
    /// (clamped at 0), 0 at the source, and close to fast marching away from it; rows cached
    /// over the solver are the same rows.
    #[test]
    fn heat_rows_are_single_source_distances_near_fast_marching() {
        use shapecorr::geodesic::{CachedRows, DistanceRows};
        let m = shapes::bumpy_sphere(3, 0.25);
        let n = m.num_vertices();
        let h = HeatDistanceSolver::new(&m, &HeatOptions::default()).unwrap();
        let sources: Vec<usize> = (0..43).map(|i| (i * 37) % n).collect();
        let rows = h.rows_each(&sources).unwrap();
        assert_eq!(rows.len(), sources.len());
        let marched = FastMarching::new(&m).distances_each(&sources).unwrap();
        for (k, &s) in sources.iter().enumerate() {
            let single = h.distance(&[s]).unwrap();
            assert!(rows[k].iter().zip(&single).all(|(r, d)| (r - d.max(0.0)).abs() < 1e-9), "row {k} differs from the single-source solve");
            assert_eq!(rows[k][s], 0.0);
            assert!(rows[k].iter().all(|&d| d >= 0.0));
            let far = marched[k].iter().cloned().fold(0.0, f64::max);
            let (e, c) = (0..n).filter(|&v| marched[k][v] > 0.3 * far).fold((0.0, 0), |(e, c), v| (e + (rows[k][v] - marched[k][v]).abs() / marched[k][v], c + 1));
            assert!(e / (c as f64) < 0.05, "source {s}: mean relative difference from fast marching {}", e / c as f64);
        }
        let cache = CachedRows::new(&h, 10 * n);
        assert_eq!(cache.rows_each(&sources[..5]).unwrap(), rows[..5].to_vec());
        assert!(h.rows_each(&[n]).is_err());
    }

    #[test]
    fn farthest_point_sampling_is_deterministic_and_covers() {
        let m = shapes::torus(48, 24, 1.0, 0.4);
        let fm = FastMarching::new(&m);
        let mut prev = f64::INFINITY;
        for n in [4, 8, 16, 32] {
            let s = farthest_point_sampling(&fm, n, &FpsOptions::default()).unwrap();
            assert_eq!(s.samples.len(), n);
            let mut u = s.samples.clone();
            u.sort();
            u.dedup();
            assert_eq!(u.len(), n, "repeated samples");
            assert!(s.covering_radius < prev, "covering radius must decrease: {prev} -> {}", s.covering_radius);
            prev = s.covering_radius;
            // The covering radius is what a full computation gives.
            let mut dmin = vec![f64::INFINITY; m.num_vertices()];
            for f in fm.distances_each(&s.samples).unwrap() {
                for (a, b) in dmin.iter_mut().zip(f) {
                    *a = a.min(b);
                }
            }
            let full = dmin.iter().cloned().fold(0.0, f64::max);
            assert!((full - s.covering_radius).abs() < 1e-9 * full, "{full} vs {}", s.covering_radius);
            assert_eq!(s, farthest_point_sampling(&fm, n, &FpsOptions::default()).unwrap());
        }
        // The first sample is the vertex farthest from vertex 0.
        let d0 = fm.distances(&[Source::Vertex(0)], f64::INFINITY).unwrap();
        let first = farthest_point_sampling(&fm, 1, &FpsOptions::default()).unwrap().samples[0];
        assert!(d0.iter().all(|&x| x <= d0[first]));
        assert!(farthest_point_sampling(&fm, 0, &FpsOptions::default()).is_err());
        assert!(farthest_point_sampling(&fm, 100_000, &FpsOptions::default()).is_err());
    }

    #[test]
    fn two_optimal_does_not_shrink_the_separation() {
        let m = shapes::torus(40, 20, 1.0, 0.4);
        let fm = FastMarching::new(&m);
        let sep = |s: &[usize]| {
            let d = fm.distance_matrix(s).unwrap();
            let k = s.len();
            (0..k).flat_map(|i| (0..k).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| d[i * k + j]).fold(f64::INFINITY, f64::min)
        };
        let greedy = farthest_point_sampling(&fm, 12, &FpsOptions::default()).unwrap();
        let opt = farthest_point_sampling(&fm, 12, &FpsOptions { two_optimal: true, ..Default::default() }).unwrap();
        assert!(opt.rounds >= 1);
        assert!(sep(&opt.samples) >= sep(&greedy.samples) - 1e-9, "{} vs {}", sep(&opt.samples), sep(&greedy.samples));
    }

    #[test]
    fn distance_matrix_is_symmetric_with_zero_diagonal() {
        let m = shapes::icosphere(3, 1.0);
        let fm = FastMarching::new(&m);
        let s = [0, 10, 100, 300, 641];
        let d = fm.distance_matrix(&s).unwrap();
        for i in 0..5 {
            assert_eq!(d[i * 5 + i], 0.0);
            for j in 0..5 {
                assert_eq!(d[i * 5 + j], d[j * 5 + i]);
                if i != j {
                    assert!(d[i * 5 + j] > 0.0 && d[i * 5 + j] < 3.3);
                }
            }
        }
    }
}

#[test]
fn cached_rows_equal_fresh_marches_and_respect_their_limit() {
    let m = shapes::icosphere(2, 1.0);
    let fm = FastMarching::new(&m);
    let n = m.num_vertices();
    // Room for 3 rows: the rest are marched and not kept.
    let cache = CachedRows::new(&fm, 3 * n);
    let sources = [5, 17, 5, 40, 17, 99, 3];
    let fresh = fm.distances_each(&sources).unwrap();
    assert_eq!(cache.rows_each(&sources).unwrap(), fresh);
    assert_eq!(cache.len(), 3);
    // Again, half from the cache: the same rows.
    assert_eq!(cache.rows_each(&[99, 5, 17]).unwrap(), fm.distances_each(&[99, 5, 17]).unwrap());
    assert_eq!(cache.len(), 3);
    assert!(cache.rows_each(&[n]).is_err());
    assert!(cache.rows_each(&[]).unwrap().is_empty());
}

/// The stopped march of the evaluation (buffers reused per thread, reset where the front went)
/// gives exactly the full march's distance to the nearest target, call after call, on meshes
/// of different sizes; unreachable targets give infinity.
#[test]
fn distance_to_nearest_equals_the_full_march() {
    let m = shapes::bumpy_sphere(3, 0.25);
    let fm = FastMarching::new(&m);
    let n = m.num_vertices();
    let mut rng = shapecorr::util::Rng::new(9);
    for _ in 0..60 {
        let s = rng.below(n);
        let targets: Vec<usize> = (0..1 + rng.below(3)).map(|_| rng.below(n)).collect();
        let full = fm.distances(&[Source::Vertex(s)], f64::INFINITY).unwrap();
        let expect = targets.iter().map(|&t| full[t]).fold(f64::INFINITY, f64::min);
        assert_eq!(fm.distance_to_nearest(s, &targets).unwrap().to_bits(), expect.to_bits(), "source {s}, targets {targets:?}");
    }
    // Another mesh on the same thread (other buffer sizes), with two components.
    let mut two = shapes::grid(6, 6, 1.0, 1.0);
    let off = two.positions.len();
    let g = shapes::grid(6, 6, 1.0, 1.0);
    two.positions.extend(g.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    two.faces.extend(g.faces.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    let fm2 = FastMarching::new(&two);
    assert_eq!(fm2.distance_to_nearest(0, &[off + 3]).unwrap(), f64::INFINITY);
    let full = fm2.distances(&[Source::Vertex(0)], f64::INFINITY).unwrap();
    assert_eq!(fm2.distance_to_nearest(0, &[off + 3, 20]).unwrap(), full[20]);
    assert_eq!(fm2.distance_to_nearest(7, &[7]).unwrap(), 0.0);
    assert!(fm2.distance_to_nearest(2 * off, &[1]).is_err());
    assert_eq!(fm.distance_to_nearest(3, &[]).unwrap(), f64::INFINITY);
    // Back on the first mesh: the buffers were rebuilt and reset.
    let full = fm.distances(&[Source::Vertex(11)], f64::INFINITY).unwrap();
    assert_eq!(fm.distance_to_nearest(11, &[200]).unwrap(), full[200]);
}

/// The march numbers vertices its own way (breadth first, for memory locality), so a mesh and
/// a vertex-permuted copy of it must give the same distances, vertex for vertex: full
/// marches, bounded ones (farthest point sampling's), stopped ones and face sources, also on a
/// mesh of two components.
#[test]
fn distances_do_not_depend_on_the_vertex_numbering() {
    let mut rng = shapecorr::util::Rng::new(21);
    let mut two = shapes::bumpy_sphere(2, 0.2);
    let off = two.positions.len();
    let g = shapes::grid(7, 5, 1.0, 1.0);
    two.positions.extend(g.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    two.faces.extend(g.faces.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    for m in [shapes::bumpy_sphere(3, 0.25), sheared_grid(12, 0.7), two] {
        let n = m.num_vertices();
        // perm[v]: the copy's index of vertex v.
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            perm.swap(i, rng.below(i + 1));
        }
        let mut positions = vec![[0.0; 3]; n];
        for v in 0..n {
            positions[perm[v]] = m.positions[v];
        }
        let faces: Vec<[usize; 3]> = m.faces.iter().map(|t| t.map(|v| perm[v])).collect();
        let copy = Mesh::new(positions, faces).unwrap();
        let (fa, fb) = (FastMarching::new(&m), FastMarching::new(&copy));
        let close = |x: f64, y: f64| (x == y) || (x - y).abs() <= 1e-12 * x.abs().max(1.0);
        for _ in 0..8 {
            let s = rng.below(n);
            let da = fa.distances(&[Source::Vertex(s)], f64::INFINITY).unwrap();
            let db = fb.distances(&[Source::Vertex(perm[s])], f64::INFINITY).unwrap();
            assert!((0..n).all(|v| close(da[v], db[perm[v]])), "source {s}");
            // A bounded march: the bound is indexed by each mesh's own vertices.
            let bound: Vec<f64> = (0..n).map(|v| 0.3 + 0.1 * (v % 3) as f64).collect();
            let bound_b: Vec<f64> = {
                let mut b = vec![0.0; n];
                for v in 0..n {
                    b[perm[v]] = bound[v];
                }
                b
            };
            let ba = fa.distances_below(&[Source::Vertex(s)], &bound).unwrap();
            let bb = fb.distances_below(&[Source::Vertex(perm[s])], &bound_b).unwrap();
            assert!((0..n).all(|v| close(ba[v], bb[perm[v]])), "bounded, source {s}");
            let t = [rng.below(n), rng.below(n)];
            let (na, nb) = (fa.distance_to_nearest(s, &t).unwrap(), fb.distance_to_nearest(perm[s], &[perm[t[0]], perm[t[1]]]).unwrap());
            assert!(close(na, nb), "nearest of {t:?} from {s}: {na} against {nb}");
        }
        let f = rng.below(m.faces.len());
        let bary = [0.2, 0.3, 0.5];
        let da = fa.distances(&[Source::Face { face: f, bary }], f64::INFINITY).unwrap();
        let db = fb.distances(&[Source::Face { face: f, bary }], f64::INFINITY).unwrap();
        assert!((0..n).all(|v| close(da[v], db[perm[v]])), "face source {f}");
    }
}
