//! Mesh readers and writers: round trips, awkward but valid input, and every kind of bad input.

use shapecorr::io::{read_mesh, write_mesh, write_ply, read_npy_f64, write_npy_f64};
use shapecorr::{shapes, Mesh};
use std::path::PathBuf;

fn tmpdir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("shapecorr-io-{}-{}", std::process::id(), rand_suffix()));
    std::fs::create_dir_all(&d).unwrap();
    d
}
fn rand_suffix() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static C: AtomicU64 = AtomicU64::new(0);
    C.fetch_add(1, Ordering::SeqCst)
}

fn write(dir: &PathBuf, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// The error message for reading `bytes` as file `name`; panics if it parses.
fn err(name: &str, bytes: &[u8]) -> String {
    let d = tmpdir();
    let p = write(&d, name, bytes);
    let e = read_mesh(&p).expect_err("should fail").to_string();
    assert!(e.contains(name), "error does not name the file: {e}");
    e
}

#[test]
fn off_round_trip_is_exact() {
    let d = tmpdir();
    let m = shapes::torus(12, 6, 1.0, 0.3);
    let p = d.join("t.off");
    write_mesh(&p, &m).unwrap();
    assert_eq!(read_mesh(&p).unwrap(), m);
}

#[test]
fn ply_round_trip_is_exact_with_and_without_colours() {
    let d = tmpdir();
    let m = shapes::icosphere(2, 1.5);
    let p = d.join("s.ply");
    write_mesh(&p, &m).unwrap();
    assert_eq!(read_mesh(&p).unwrap(), m);
    let colours: Vec<[u8; 3]> = (0..m.num_vertices()).map(|i| [i as u8, 0, 255]).collect();
    write_ply(&p, &m, Some(&colours)).unwrap();
    assert_eq!(read_mesh(&p).unwrap(), m);
}

#[test]
fn off_variants_parse() {
    let d = tmpdir();
    // Comments, counts on the keyword line, non-zero edge count, trailing spaces, a quad.
    let text = "# header comment\nOFF 5 2 7   \n0 0 0  \n1 0 0\n1 1 0 # trailing comment\n0 1 0\n0.5 0.5 1\n4 0 1 2 3  \n3 0 1 4 255 0 0\n";
    let m = read_mesh(write(&d, "a.off", text.as_bytes())).unwrap();
    assert_eq!(m.num_vertices(), 5);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
    let coff = "COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n";
    let m = read_mesh(write(&d, "c.off", coff.as_bytes())).unwrap();
    assert_eq!(m.positions[1], [1.0, 0.0, 0.0]);
}

#[test]
fn obj_parses_polygons_slashes_and_negative_indices() {
    let d = tmpdir();
    let text = "o thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -1//1\n";
    let m = read_mesh(write(&d, "q.obj", text.as_bytes())).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [0, 1, 3]]);
}

#[test]
fn ply_ascii_and_big_endian_parse() {
    let d = tmpdir();
    let ascii = "ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 9\n1 0 0 9\n0 1 0 9\n3 0 1 2\n";
    let m = read_mesh(write(&d, "a.ply", ascii.as_bytes())).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2]]);
    let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n".to_vec();
    for p in [[0.0f64, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.5]] {
        for c in p {
            be.extend_from_slice(&c.to_be_bytes());
        }
    }
    be.push(3);
    for i in [0u32, 1, 2] {
        be.extend_from_slice(&i.to_be_bytes());
    }
    let m = read_mesh(write(&d, "b.ply", &be)).unwrap();
    assert_eq!(m.positions[2], [0.0, 2.0, 0.5]);
    assert_eq!(m.faces, vec![[0, 1, 2]]);
}

#[test]
fn bad_input_gets_clear_errors() {
    assert!(err("empty.off", b"").contains("empty"));
    assert!(err("blank.off", b"  \n\n").contains("empty"));
    assert!(err("magic.off", b"FOO\n3 1 0\n").contains("expected 'OFF'"));
    assert!(err("trunc.off", b"# a comment that pads the file\nOFF\n3 1 0\n0 0 0\n1 0 0\n0 1").contains("truncated"));
    assert!(err("truncf.off", b"# a comment that pads the file\nOFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1").contains("truncated"));
    assert!(err("nan.off", b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n").contains("not finite"));
    assert!(err("inf.off", b"OFF\n3 1 0\n0 0 0\ninf 0 0\n0 1 0\n3 0 1 2\n").contains("not finite"));
    assert!(err("word.off", b"OFF\n3 1 0\n0 0 0\nabc 0 0\n0 1 0\n3 0 1 2\n").contains("not a number"));
    let e = err("range.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    assert!(e.contains("out of range") && e.contains("line 6"), "{e}");
    assert!(err("neg.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n").contains("out of range"));
    assert!(err("small.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n").contains("at least 3"));
    let e = err("huge.off", b"OFF\n1000000000000 1000000000000 0\n0 0 0\n");
    assert!(e.contains("impossible"), "{e}");
    assert!(err("negcount.off", b"OFF\n-3 1 0\n").contains("not a non-negative integer"));
    assert!(err("unknown.xyz", b"hello world\n").contains("unknown mesh format"));
    assert!(err("bin.off", &[b'O', b'F', b'F', b'\n', 0xff, 0xfe]).contains("not text"));
    // OBJ
    assert!(err("r.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").contains("out of range"));
    assert!(err("z.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").contains("invalid"));
    assert!(err("n.obj", b"v 0 nan 0\n").contains("not finite"));
    assert!(err("e.obj", b"# nothing\n").contains("no vertex"));
    // PLY
    assert!(err("nohdr.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n").contains("end_header"));
    let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    assert!(err("huge.ply", huge).contains("more data than the file holds"));
    let short = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0";
    let mut trunc = short.to_vec();
    trunc.truncate(short.len() - 4);
    assert!(err("trunc.ply", &trunc).contains("more data"), "{}", err("trunc.ply", &trunc));
    let badidx = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
    assert!(err("idx.ply", badidx.as_bytes()).contains("out of range"));
    let noxyz = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n";
    assert!(err("noxyz.ply", noxyz.as_bytes()).contains("lacks an x, y or z"));
    assert!(err("magic.ply", b"plyx").contains("format") || err("magic.ply", b"plyx").contains("end_header"));
}

#[test]
fn awkward_but_valid_meshes_load_and_are_reported() {
    let d = tmpdir();
    // Two triangles sharing an edge with a third (non-manifold edge), a duplicate vertex,
    // an isolated vertex, a zero-area face and a second component.
    let text = "OFF\n9 5 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n0 0 0\n7 7 7\n5 5 5\n6 5 5\n3 0 1 2\n3 0 1 3\n3 0 1 4\n3 0 0 2\n3 7 8 6\n";
    let m = read_mesh(write(&d, "awk.off", text.as_bytes())).unwrap();
    let s = m.stats();
    assert_eq!(s.vertices, 9);
    assert_eq!(s.non_manifold_edges, 1);
    assert_eq!(s.duplicate_vertices, 1);
    assert_eq!(s.degenerate_faces, 1);
    // {0,1,2,3,4}, {5}, {6,7,8}
    assert_eq!(s.components, 3);
    let grid = shapes::grid(3, 2, 1.0, 1.0).stats();
    assert_eq!(grid.boundary_edges, 10);
    assert!((grid.area - 1.0).abs() < 1e-12);
    assert_eq!(shapes::icosphere(2, 1.0).stats().boundary_edges, 0);
}

#[test]
fn writes_are_atomic_and_leave_no_temporaries() {
    let d = tmpdir();
    let p = d.join("x.off");
    write_mesh(&p, &shapes::grid(2, 2, 1.0, 1.0)).unwrap();
    let names: Vec<_> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    // Writing into a missing directory fails cleanly.
    assert!(write_mesh(d.join("missing/x.off"), &shapes::grid(2, 2, 1.0, 1.0)).is_err());
    assert!(write_mesh(d.join("x.stl"), &Mesh { positions: vec![], faces: vec![] }).is_err());
}

#[test]
fn npy_round_trip() {
    let d = tmpdir();
    let p = d.join("a.npy");
    let data: Vec<f64> = (0..12).map(|i| i as f64 * 0.5).collect();
    write_npy_f64(&p, 3, 4, &data).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!((bytes.len() - 12 * 8) % 64, 0, "header not 64-byte aligned");
    assert_eq!(read_npy_f64(&p).unwrap(), (3, 4, data));
}
