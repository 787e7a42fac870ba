//! Pictures: the rasteriser, colour fields and their transfer, PNG output.

use shapecorr::dense::VertexMap;
use shapecorr::render::colors::{coordinate_colors, palette, transfer_colors, voronoi_labels};
use shapecorr::render::raster::{render_mesh, View};
use shapecorr::render::Canvas;
use shapecorr::{shapes, Mesh};

#[test]
fn renderer_draws_a_known_triangle_into_the_expected_pixels() {
    // A right triangle in the view plane, legs along +x and +y from the origin. The camera
    // frames the bounding sphere (centre (0.5, 0.5, 0), radius sqrt(0.5)) into a 101 x 101
    // rectangle with scale 0.48 * 101 / sqrt(0.5).
    let m = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).unwrap();
    let red = vec![[255, 0, 0]; 3];
    let mut c = Canvas::new(101, 101, [255, 255, 255]).unwrap();
    let (proj, z) = render_mesh(&mut c, (0, 0, 101, 101), &m, &red, View::FRONT);
    let s = 0.48 * 101.0 / 0.5f64.sqrt();
    let at = |x: f64, y: f64| (50.5 + s * (x - 0.5), 50.5 - s * (y - 0.5));
    for (v, p) in m.positions.iter().enumerate() {
        let (ex, ey) = at(p[0], p[1]);
        assert!((proj.screen[v][0] - ex).abs() < 1e-9 && (proj.screen[v][1] - ey).abs() < 1e-9);
    }
    // Inside (near the right-angle corner): lit red (facing the light, so bright but not pure
    // white); outside (beyond the hypotenuse, and the image corners): background.
    let (ix, iy) = at(0.2, 0.2);
    let inside = c.get(ix as usize, iy as usize);
    assert!(inside[0] > 150 && inside[1] == 0 && inside[2] == 0, "{inside:?}");
    let (ox, oy) = at(0.8, 0.8);
    assert_eq!(c.get(ox as usize, oy as usize), [255, 255, 255]);
    assert_eq!(c.get(0, 0), [255, 255, 255]);
    assert_eq!(c.get(100, 100), [255, 255, 255]);
    // Pixel coverage matches the triangle's area in pixels (half of s^2), within the boundary.
    let covered = (0..101 * 101).filter(|&k| z[k].is_finite()).count() as f64;
    let expect = 0.5 * s * s;
    assert!((covered - expect).abs() < 2.5 * s, "{covered} vs {expect}");
    // Depth test: a second triangle behind the first (z = -1) does not overwrite it.
    let m2 = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]], vec![[0, 1, 2], [3, 4, 5]]).unwrap();
    let cols = vec![[255, 0, 0], [255, 0, 0], [255, 0, 0], [0, 0, 255], [0, 0, 255], [0, 0, 255]];
    let mut c2 = Canvas::new(101, 101, [255, 255, 255]).unwrap();
    render_mesh(&mut c2, (0, 0, 101, 101), &m2, &cols, View::FRONT);
    let mid = c2.get(50, 60);
    assert!(mid[0] > 0 && mid[2] == 0, "the nearer red triangle must win: {mid:?}");
}

#[test]
fn png_round_trip_header_and_size() {
    let mut c = Canvas::new(7, 5, [1, 2, 3]).unwrap();
    c.put(3, 2, [200, 100, 50]);
    let png = c.to_png();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height, big endian.
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 7);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 5);
    assert!(Canvas::new(0, 5, [0; 3]).is_err());
}

#[test]
fn color_transfer_through_the_identity_is_the_identity() {
    for m in [shapes::icosphere(2, 1.0), shapes::torus(16, 8, 1.0, 0.4), shapes::bent_strip(20, 5, 4.0, 1.0, 1.0)] {
        let ca = coordinate_colors(&m);
        let id = VertexMap { images: (0..m.num_vertices()).collect() };
        assert_eq!(transfer_colors(&id, &ca, &m), ca);
        // Distinct colours across the shape.
        assert!(ca.iter().any(|c| *c != ca[0]));
    }
}

#[test]
fn transfer_fills_vertices_nothing_maps_to() {
    // Everything maps to vertex 0 of B: the whole of B takes vertex 0's colour.
    let a = shapes::grid(4, 4, 1.0, 1.0);
    let b = shapes::grid(6, 6, 1.0, 1.0);
    let ca = vec![[10, 20, 30]; a.num_vertices()];
    let map = VertexMap { images: vec![0; a.num_vertices()] };
    assert!(transfer_colors(&map, &ca, &b).iter().all(|c| *c == [10, 20, 30]));
}

#[test]
fn voronoi_labels_are_nearest_seeds() {
    let m = shapes::grid(10, 1, 10.0, 1.0);
    let seeds = [0, 10];
    let l = voronoi_labels(&m, &seeds);
    // Bottom row vertices 0..=10 along x: the first half goes to seed 0, the rest to seed 1.
    for v in 0..=10 {
        assert_eq!(l[v], if v <= 4 { 0 } else if v >= 6 { 1 } else { l[v] });
    }
    assert_eq!(palette(5).len(), 5);
    let p = palette(12);
    for i in 0..12 {
        for j in 0..i {
            assert_ne!(p[i], p[j]);
        }
    }
}
