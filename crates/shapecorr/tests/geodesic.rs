//! Fast marching and Dijkstra against exact distances on generated meshes.

use shapecorr::geodesic::{dijkstra, fast_marching, FastMarching, Source};
use shapecorr::{shapes, Mesh};

/// Flat grid sheared by `shear` cells per row: with a positive shear, half of its triangles
/// are obtuse. Distances in it are Euclidean.
fn sheared_grid(n: usize, shear: f64) -> Mesh {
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
    assert!(da[c] <= da[b] + db[c] + 0.02 * da[c]);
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
