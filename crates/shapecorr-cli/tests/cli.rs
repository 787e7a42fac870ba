//! The `shapecorr` binary end to end: outputs, JSON keys, exit codes.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shapecorr"))
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("shapecorr-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn info_json_has_exactly_the_documented_keys() {
    let d = tmpdir("info");
    let mesh = d.join("g.off");
    let st = bin().args(["generate", "grid", "-r", "4", "--out"]).arg(&mesh).status().unwrap();
    assert!(st.success());
    let out = bin().arg("info").arg(&mesh).arg("--json").output().unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|s| s.as_str()).collect();
    keys.sort();
    assert_eq!(
        keys,
        ["area", "boundary_edges", "components", "degenerate_faces", "duplicate_vertices", "faces", "non_manifold_edges", "vertices"]
    );
    assert_eq!(v["vertices"], 25);
    assert_eq!(v["faces"], 32);
    assert_eq!(v["boundary_edges"], 16);
    assert!((v["area"].as_f64().unwrap() - 1.0).abs() < 1e-12);
}

#[test]
fn spectrum_writes_json_and_npy() {
    let d = tmpdir("spec");
    let mesh = d.join("s.off");
    assert!(bin().args(["generate", "sphere", "-r", "3", "--out"]).arg(&mesh).status().unwrap().success());
    let json = d.join("s.json");
    let npy = d.join("s.npy");
    let st = bin().arg("spectrum").arg(&mesh).args(["-k", "16", "--out"]).arg(&json).arg("--vectors").arg(&npy).status().unwrap();
    assert!(st.success());
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let ev: Vec<f64> = v["eigenvalues"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(ev.len(), 16);
    assert!(ev.windows(2).all(|w| w[0] <= w[1]));
    assert!((ev[1] - 2.0).abs() < 0.05 && (ev[4] - 6.0).abs() < 0.15, "{ev:?}");
    assert!(v["max_residual"].as_f64().unwrap() < 1e-6);
    assert!(v["seconds"].as_f64().unwrap() >= 0.0);
    let (r, c, data) = shapecorr::io::read_npy_f64(&npy).unwrap();
    assert_eq!((r, c), (642, 16));
    assert_eq!(data.len(), 642 * 16);
    // --normalize-area multiplies the eigenvalues by the area (4 pi here).
    let json2 = d.join("s2.json");
    assert!(bin().arg("spectrum").arg(&mesh).args(["-k", "4", "--normalize-area", "--out"]).arg(&json2).status().unwrap().success());
    let v2: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json2).unwrap()).unwrap();
    let area = shapecorr::io::read_mesh(&mesh).unwrap().area();
    let e2 = v2["eigenvalues"][1].as_f64().unwrap();
    assert!((e2 - ev[1] * area).abs() < 1e-6 * e2, "{e2} vs {}", ev[1] * area);
}

#[test]
fn errors_exit_2_with_a_message_naming_the_file() {
    let d = tmpdir("err");
    let bad = d.join("bad.off");
    std::fs::write(&bad, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n").unwrap();
    let out = bin().arg("info").arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(msg.contains("bad.off") && msg.contains("out of range"), "{msg}");
    let out = bin().arg("info").arg(d.join("missing.off")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(msg.contains("missing.off"), "{msg}");
    // The operating system's reason is said once (it was printed twice: as the error's text
    // and again as its source in the printed chain).
    let os = std::fs::File::open(d.join("missing.off")).unwrap_err().to_string();
    assert_eq!(msg.matches(os.as_str()).count(), 1, "{msg}");
    // k larger than the mesh.
    let mesh = d.join("g.off");
    assert!(bin().args(["generate", "grid", "-r", "2", "--out"]).arg(&mesh).status().unwrap().success());
    let out = bin().arg("spectrum").arg(&mesh).args(["-k", "50", "--out"]).arg(d.join("x.json")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("only 9 vertices"));
    assert!(!d.join("x.json").exists());
    // A number that is not one, or a negative weight, is refused before any work.
    for (flag, value) in [("--retry-screen-ratio", "nan"), ("--alpha", "-1"), ("--mu-orient", "NaN"), ("--transport-relax", "nan"), ("--transport-epsilon", "-0.1"), ("--final-seam-power", "nan"), ("--final-seam-floor", "-0.5"), ("--retry-seam", "nan"), ("--retry-residual-ratio", "-1"), ("--repair-anchor-weight", "-30"), ("--repair-anchor-trigger", "nan"), ("--retry-turned", "nan"), ("--second-look-ratio", "nan"), ("--second-look-ratio", "-0.9"), ("--loose-screen-ratio", "-1"), ("--loose-time", "nan"), ("--repair-residual-ratio", "nan"), ("--repair-residual-ratio", "-1.25"), ("--reverse-residual", "nan"), ("--finish-all-seam", "nan"), ("--finish-all-seam", "-0.5"), ("--finish-all-orientation", "nan"), ("--finish-all-slack", "-1"), ("--reverse-seam", "nan"), ("--reverse-seam", "-0.5")] {
        let out = bin().arg("match").arg(&mesh).arg(&mesh).args(["--out"]).arg(d.join("m")).arg(format!("{flag}={value}")).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        let msg = String::from_utf8_lossy(&out.stderr);
        assert!(msg.contains(flag) && msg.contains("must be a number"), "{msg}");
    }
    for flag in ["--loose-time", "--second-look-loose-time"] {
        let out = bin().arg("match").arg(&mesh).arg(&mesh).args(["--out"]).arg(d.join("m")).arg(format!("{flag}=0")).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{flag}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("{flag} must be a positive heat time")));
    }
    let out = bin().arg("match").arg(&mesh).arg(&mesh).args(["--out"]).arg(d.join("m")).args(["--repair-start", "nearest"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--repair-start 'nearest'"));
    assert!(!d.join("m").join("summary.json").exists());
}

#[test]
fn geodesic_and_sample_commands() {
    let d = tmpdir("geo");
    let mesh = d.join("g.off");
    assert!(bin().args(["generate", "grid", "-r", "10", "--out"]).arg(&mesh).status().unwrap().success());
    // Text output: one distance per vertex; vertex 0 is the source; the far corner at sqrt(2).
    let out = d.join("d.txt");
    assert!(bin().arg("geodesic").arg(&mesh).args(["--source", "0", "--out"]).arg(&out).status().unwrap().success());
    let vals: Vec<f64> = std::fs::read_to_string(&out).unwrap().lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(vals.len(), 121);
    assert_eq!(vals[0], 0.0);
    assert!((vals[120] - 2f64.sqrt()).abs() < 1e-9, "{}", vals[120]);
    for method in ["fmm", "heat", "dijkstra"] {
        let npy = d.join(format!("{method}.npy"));
        let st = bin().arg("geodesic").arg(&mesh).args(["--source", "0,60,120", "--each", "--method", method, "--out"]).arg(&npy).status().unwrap();
        assert!(st.success(), "{method}");
        let (r, c, data) = shapecorr::io::read_npy_f64(&npy).unwrap();
        assert_eq!((r, c), (3, 121));
        assert!(data[0].abs() < 1e-9, "{method}: distance of source 0 to itself");
        assert!((data[121 + 60]).abs() < 1e-6, "{method}: distance of source 60 to itself");
    }
    let out = bin().arg("geodesic").arg(&mesh).args(["--source", "500", "--out"]).arg(d.join("x.txt")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("out of range"));
    // Sampling: n distinct vertices, the matrix n x n.
    let samples = d.join("s.txt");
    let matrix = d.join("m.npy");
    let st = bin().arg("sample").arg(&mesh).args(["-n", "6", "--out"]).arg(&samples).arg("--matrix").arg(&matrix).status().unwrap();
    assert!(st.success());
    let s: Vec<usize> = std::fs::read_to_string(&samples).unwrap().lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(s.len(), 6);
    assert_eq!(s[0], 120, "the first sample is the vertex farthest from vertex 0");
    let (r, c, _) = shapecorr::io::read_npy_f64(&matrix).unwrap();
    assert_eq!((r, c), (6, 6));
}

#[test]
fn descriptors_and_signs_commands() {
    let d = tmpdir("desc");
    let mesh = d.join("t.off");
    assert!(bin().args(["generate", "torus", "-r", "24", "--out"]).arg(&mesh).status().unwrap().success());
    let n = 24 * 12;
    for (kind, extra, cols) in [
        ("hks", vec!["--count", "5"], 5),
        ("wks", vec!["--count", "7"], 7),
        ("hkm", vec!["--count", "3", "--sources", "0,5"], 6),
        ("hist-geodesic", vec!["--bins", "10"], 10),
        ("hist-diffusion", vec!["--bins", "12"], 12),
    ] {
        let out = d.join(format!("{kind}.npy"));
        let st = bin().arg("descriptors").arg(&mesh).args(["--kind", kind, "-k", "20"]).args(&extra).arg("--out").arg(&out).status().unwrap();
        assert!(st.success(), "{kind}");
        let (r, c, data) = shapecorr::io::read_npy_f64(&out).unwrap();
        assert_eq!((r, c), (n, cols), "{kind}");
        assert!(data.iter().all(|x| x.is_finite()), "{kind}");
        if kind.starts_with("hist") {
            let s: f64 = data[..c].iter().sum();
            assert!((s - 1.0).abs() < 1e-12, "{kind}: histogram sums to {s}");
        }
    }
    // --samples: rows are the FPS samples.
    let out = d.join("s.npy");
    assert!(bin().arg("descriptors").arg(&mesh).args(["--kind", "hks", "-k", "20", "--samples", "9", "--out"]).arg(&out).status().unwrap().success());
    assert_eq!(shapecorr::io::read_npy_f64(&out).unwrap().0, 9);
    let bad = bin().arg("descriptors").arg(&mesh).args(["--kind", "nope", "--out"]).arg(&out).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    // signs of a shape against itself: the identity (+1 everywhere) is a preserving candidate.
    let blob = d.join("e.off");
    assert!(bin().args(["generate", "sphere", "-r", "3", "--out"]).arg(&blob).status().unwrap().success());
    let mut m = shapecorr::io::read_mesh(&blob).unwrap();
    m.positions.iter_mut().for_each(|p| *p = [1.6 * p[0] + 0.3 * p[2] * p[2], p[1], 0.6 * p[2] + 0.25 * p[0] * p[0]]);
    shapecorr::io::write_mesh(&blob, &m).unwrap();
    let out = bin().arg("signs").arg(&blob).arg(&blob).arg("--json").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let c = &v["candidates"][0];
    assert_eq!(c["orientation"], "preserving");
    assert!(c["signs"].as_array().unwrap().iter().all(|s| s == 1), "{v}");
}

#[test]
fn match_writes_its_files_and_protects_existing_output() {
    let d = tmpdir("match");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    assert!(bin().args(["generate", "strip", "-r", "8", "--out"]).arg(&a).status().unwrap().success());
    assert!(bin().args(["generate", "bent-strip", "-r", "8", "--out"]).arg(&b).status().unwrap().success());
    let out = d.join("out");
    let st = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out).args(["--sparse", "--fine", "20", "--quiet"]).status().unwrap();
    assert!(st.success());
    let sparse = std::fs::read_to_string(out.join("sparse.txt")).unwrap();
    assert_eq!(sparse.lines().count(), 20);
    let n = shapecorr::io::read_mesh(&b).unwrap().num_vertices();
    for l in sparse.lines() {
        let v: Vec<usize> = l.split(' ').map(|x| x.parse().unwrap()).collect();
        assert!(v.len() == 2 && v[1] < n);
    }
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("candidates.json")).unwrap()).unwrap();
    assert_eq!(c[0]["rank"], 1);
    assert!(c[0]["orientation"] == "preserving" || c[0]["orientation"] == "reversing");
    assert_eq!(c[0]["pairs"].as_array().unwrap().len(), 20);
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["branch_and_bound"]["proven_optimal"].is_boolean());
    assert!(s["seconds"]["total"].as_f64().unwrap() > 0.0);
    // --sparse finishes the matches through the light dense stage by default: the first
    // candidate is its map at the 20 points, the hierarchy stopped at 20 (at most 32), and no
    // dense map is written.
    assert_eq!(c[0]["dense_refined"], true, "{c}");
    assert_eq!(s["parameters"]["sparse_refine"], "dense", "{s}");
    assert_eq!(s["parameters"]["hierarchy_points"], 20, "{s}");
    assert!(!out.join("map.txt").exists() && !out.join("fmap.npy").exists());
    assert!(s["dense"].is_null(), "{s}");
    assert_eq!(s["parameters"]["second_look_ratio"].as_f64(), Some(0.0), "{s}");
    // Its light dense stage leaves out the transport polish, the reverse check and the kept
    // map's further repair round by default, and finishes at most 2 more starts for a torn
    // map (the default of the whole pipeline too), when its seam is above 0.5 (0.25 in the
    // whole pipeline); given explicitly, they are honoured.
    assert_eq!((s["parameters"]["transport_iterations"].as_u64(), s["parameters"]["kept_repair_rounds"].as_u64()), (Some(0), Some(0)), "{s}");
    assert_eq!(s["parameters"]["finish_all_starts"].as_u64(), Some(2), "{s}");
    assert_eq!(s["parameters"]["finish_all_seam"].as_f64(), Some(0.5), "{s}");
    assert_eq!(s["parameters"]["finish_all_earlier"].as_bool(), Some(false), "{s}");
    assert!(s["parameters"]["reverse_residual"].is_null() && s["parameters"]["reverse_seam"].is_null(), "{s}");
    let given = d.join("given");
    let st = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&given).args(["--sparse", "--fine", "20", "--quiet", "--transport-iterations", "5", "--kept-repair-rounds", "1", "--reverse-seam", "0.5", "--finish-all-starts", "0", "--finish-all-seam", "0.25"]).status().unwrap();
    assert!(st.success());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(given.join("summary.json")).unwrap()).unwrap();
    assert_eq!((s["parameters"]["transport_iterations"].as_u64(), s["parameters"]["kept_repair_rounds"].as_u64()), (Some(5), Some(1)), "{s}");
    assert_eq!(s["parameters"]["finish_all_starts"].as_u64(), Some(0), "{s}");
    assert_eq!(s["parameters"]["finish_all_seam"].as_f64(), Some(0.25), "{s}");
    assert_eq!(s["parameters"]["reverse_seam"].as_f64(), Some(0.5), "{s}");
    let refused = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(d.join("refused")).args(["--sparse", "--no-refined-sparse", "--quiet"]).output().unwrap();
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--no-refined-sparse"));
    // The sparse stage alone (--sparse-refine spectral): its own polish, the second look on.
    let alone = d.join("alone");
    let st = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&alone).args(["--sparse", "--sparse-refine", "spectral", "--fine", "20", "--quiet"]).status().unwrap();
    assert!(st.success());
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(alone.join("candidates.json")).unwrap()).unwrap();
    assert_eq!(c[0]["dense_refined"], false, "{c}");
    assert_eq!(c[0]["pairs"].as_array().unwrap().len(), 20);
    assert!(!alone.join("map.txt").exists());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(alone.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["parameters"]["second_look_ratio"].as_f64(), Some(0.9), "{s}");
    let bad = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(d.join("bad")).args(["--sparse", "--sparse-refine", "metric", "--quiet"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--sparse-refine"));
    assert!(!d.join("bad").join("sparse.txt").exists());
    // The directory is now non-empty: refused without --force, accepted with it.
    let again = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out).args(["--fine", "20", "--quiet"]).output().unwrap();
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let forced = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out).args(["--fine", "20", "--quiet", "--force"]).status().unwrap();
    assert!(forced.success());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["parameters"]["second_look_ratio"].as_f64(), Some(0.0), "{s}");
    assert_eq!(s["second_look"], false);
}

/// A two-shape dataset in `d/data`: the strip `flat` and its bending `bent` (meshes in the
/// folder, ground truth in `corres`). Same vertex order, so the truth is the identity; the half
/// turn, the rectangle's other direct isometry, is given as the "symmetric" ground truth.
/// Returns the folder, the two meshes and their vertex count.
fn strip_dataset(d: &std::path::Path) -> (PathBuf, PathBuf, PathBuf, usize) {
    let data = d.join("data");
    std::fs::create_dir_all(data.join("corres")).unwrap();
    let (a, b) = (data.join("flat.off"), data.join("bent.off"));
    assert!(bin().args(["generate", "strip", "-r", "40", "--out"]).arg(&a).status().unwrap().success());
    assert!(bin().args(["generate", "bent-strip", "-r", "40", "--out"]).arg(&b).status().unwrap().success());
    let n = shapecorr::io::read_mesh(&a).unwrap().num_vertices();
    let ids: String = (1..=n).map(|i| format!("{i}\n")).collect();
    let half: String = (1..=n).map(|i| format!("{}\n", n + 1 - i)).collect();
    for name in ["flat", "bent"] {
        std::fs::write(data.join("corres").join(format!("{name}.vts")), &ids).unwrap();
        std::fs::write(data.join("corres").join(format!("{name}.sym.vts")), &half).unwrap();
    }
    (data, a, b, n)
}

#[test]
fn dense_match_eval_and_bench() {
    let d = tmpdir("dense");
    let (data, a, b, n) = strip_dataset(&d);
    let out = d.join("out");
    let r = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out).args(["--fine", "20", "--quiet"]).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let map = std::fs::read_to_string(out.join("map.txt")).unwrap();
    assert_eq!(map.lines().count(), n);
    assert!(map.lines().all(|l| l.parse::<usize>().unwrap() < n));
    let (rows, cols, _) = shapecorr::io::read_npy_f64(&out.join("fmap.npy")).unwrap();
    assert_eq!((rows, cols), (100, 100));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["dense"]["orientation_agreement"].as_f64().unwrap() > 0.9, "{s}");
    // The whole pipeline keeps its last steps on and, like --sparse, finishes at most 2 more
    // starts for a torn map by default, from a seam of 0.25 (0.5 with --sparse), and keeps
    // the least torn of all its finished maps (not with --sparse).
    assert_eq!(s["parameters"]["finish_all_starts"].as_u64(), Some(2), "{s}");
    assert_eq!(s["parameters"]["finish_all_seam"].as_f64(), Some(0.25), "{s}");
    assert_eq!(s["parameters"]["finish_all_earlier"].as_bool(), Some(true), "{s}");
    assert!(s["parameters"]["transport_iterations"].as_u64().unwrap() > 0, "{s}");
    // The snap and its one re-projection by default.
    assert_eq!(s["parameters"]["snap_rounds"].as_u64(), Some(8), "{s}");
    assert_eq!(s["parameters"]["snap_reprojections"].as_u64(), Some(1), "{s}");
    assert_eq!(s["dense"]["snap"]["reprojected"].as_array().map(|r| r.len()), Some(1), "{s}");
    // The ARAP step before each of the two snaps.
    assert_eq!(s["parameters"]["arap_rounds"].as_u64(), Some(2), "{s}");
    assert_eq!(s["dense"]["snap"]["arap_changed"].as_array().map(|r| r.len()), Some(2), "{s}");
    let ev = |m: &str, extra: &[&str]| -> serde_json::Value {
        let o = bin()
            .args(["eval", "--map"])
            .arg(out.join(m))
            .arg("--target")
            .arg(&b)
            .arg("--source-vts")
            .arg(data.join("corres/flat.vts"))
            .arg("--target-vts")
            .arg(data.join("corres/bent.vts"))
            .arg("--target-sym")
            .arg(data.join("corres/bent.sym.vts"))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    // A dense map shorter than the ground truth's source shape: the error names the map and
    // both counts instead of blaming the .vts file.
    let short = d.join("short.txt");
    std::fs::write(&short, "0\n1\n2\n").unwrap();
    let o = bin().args(["eval", "--map"]).arg(&short).arg("--target").arg(&b).arg("--source-vts").arg(data.join("corres/flat.vts")).arg("--target-vts").arg(data.join("corres/bent.vts")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(msg.contains("short.txt") && msg.contains("the map has 3 lines") && msg.contains("names vertex 4 (1-based)"), "{msg}");
    let v = ev("map.txt", &[]);
    assert_eq!(v["kind"], "dense");
    assert_eq!(v["direct"]["count"], n);
    assert!(v["symmetric"]["mean"].as_f64().unwrap() < 0.03, "{v}");
    assert_eq!(v["direct"]["curve"].as_array().unwrap().len(), 101);
    let srcmesh = a.to_str().unwrap().to_string();
    // sparse.txt holds the dense map at the 64 repair samples (farthest points of A), as good
    // as the map; without the refinement, the sparse stage's 20 points.
    let v = ev("sparse.txt", &["--source", &srcmesh]);
    assert_eq!(v["kind"], "sparse");
    assert_eq!(v["direct"]["count"], 64);
    assert!(v["symmetric"]["mean"].as_f64().unwrap() < 0.03, "{v}");
    let out2 = d.join("out2");
    let r = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out2).args(["--fine", "20", "--quiet", "--no-refined-sparse"]).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read_to_string(out2.join("sparse.txt")).unwrap().lines().count(), 20);
    assert_eq!(std::fs::read_to_string(out2.join("map.txt")).unwrap(), map);
    // Plot.
    let png = d.join("curve.png");
    let o = bin().args(["eval", "--map"]).arg(out.join("map.txt")).arg("--target").arg(&b).arg("--source-vts").arg(data.join("corres/flat.vts")).arg("--target-vts").arg(data.join("corres/bent.vts")).arg("--json").arg(d.join("e.json")).arg("--plot").arg(&png).output().unwrap();
    assert!(o.status.success());
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    // Bench over the two-shape dataset: both directions, each pair's JSON, the table and the
    // plot; two jobs give the same matches as one.
    std::fs::write(data.join("pairs.txt"), "flat bent\nbent flat\n").unwrap();
    let bench = |out: &std::path::Path, jobs: &str| {
        let o = bin().arg("bench").arg("--dataset").arg(&data).arg("--pairs").arg(data.join("pairs.txt")).arg("--out").arg(out).args(["--fine", "20", "--quiet", "--jobs", jobs]).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let pair = |name: &str| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(out.join("pairs").join(name)).unwrap()).unwrap() };
        (pair("flat-bent.json"), pair("bent-flat.json"))
    };
    let bo = d.join("bench");
    let one = bench(&bo, "1");
    assert!(bo.join("curve.png").is_file());
    let table = std::fs::read_to_string(bo.join("summary.md")).unwrap();
    assert!(table.contains("| all | 2 |"), "{table}");
    // The issue's targets per class: pairs above 5 (none: the strip is matched almost
    // exactly), the median pair and the end-to-end times.
    assert!(table.contains("| pairs > 5 | median pair x100 | median s end to end | max s end to end | pairs > 2 s end to end |"), "{table}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(bo.join("summary.json")).unwrap()).unwrap();
    let all = summary["table"].as_array().unwrap().iter().find(|r| r["class"] == "all").unwrap().clone();
    assert_eq!(all["pairs_above_5"].as_u64(), Some(0), "{all}");
    let times = [one.0["end_to_end_seconds"].as_f64().unwrap(), one.1["end_to_end_seconds"].as_f64().unwrap()];
    assert_eq!(all["max_end_to_end_seconds"].as_f64().unwrap(), times[0].max(times[1]), "{all}");
    assert!((all["median_end_to_end_seconds"].as_f64().unwrap() - 0.5 * (times[0] + times[1])).abs() < 1e-12, "{all}");
    assert_eq!(all["pairs_above_2s"].as_u64().unwrap() as usize, times.iter().filter(|&&t| t > 2.0).count(), "{all}");
    // Each candidate's errors: direct, and with symmetric credit (never above the direct one);
    // the first candidate's are the sparse evaluation's.
    let cands = one.0["candidates"].as_array().unwrap();
    assert!(!cands.is_empty());
    assert_eq!(cands[0]["direct_mean"], one.0["sparse"]["direct"]["mean"]);
    assert_eq!(cands[0]["symmetric_mean"], one.0["sparse"]["symmetric"]["mean"]);
    for c in cands {
        let (e, s) = (c["direct_mean"].as_f64().unwrap(), c["symmetric_mean"].as_f64().unwrap());
        assert!(s <= e + 1e-12, "{c}");
    }
    let two = bench(&d.join("bench2"), "2");
    for (x, y) in [(&one.0, &two.0), (&one.1, &two.1)] {
        assert_eq!(x["dense"], y["dense"]);
        assert_eq!(x["candidates"], y["candidates"]);
    }
    // The spectra again for every pair (timed as `match` computes them): the same matches, and
    // an end-to-end time above the match alone.
    let o = bin().arg("bench").arg("--dataset").arg(&data).arg("--pairs").arg(data.join("pairs.txt")).arg("--out").arg(d.join("bench3")).args(["--fine", "20", "--quiet", "--spectra-per-pair", "--save-maps"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let three: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("bench3/pairs/flat-bent.json")).unwrap()).unwrap();
    assert_eq!(three["dense"], one.0["dense"]);
    assert_eq!(three["candidates"], one.0["candidates"]);
    assert!(three["end_to_end_seconds"].as_f64().unwrap() > three["seconds"].as_f64().unwrap(), "{three}");
    // --save-maps: each pair's map in map.txt's format, the same map as `match` wrote.
    assert_eq!(std::fs::read_to_string(d.join("bench3/maps/flat-bent.txt")).unwrap(), map);
    assert_eq!(std::fs::read_to_string(d.join("bench3/maps/bent-flat.txt")).unwrap().lines().count(), n);
    assert!(!d.join("bench/maps").exists());
    // With --sparse, the first candidate's "i j" lines (as many as its points).
    let o = bin().arg("bench").arg("--dataset").arg(&data).arg("--pairs").arg(data.join("pairs.txt")).arg("--out").arg(d.join("bench4")).args(["--sparse", "--fine", "20", "--quiet", "--save-maps"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let four: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("bench4/pairs/flat-bent.json")).unwrap()).unwrap();
    let lines: Vec<Vec<usize>> = std::fs::read_to_string(d.join("bench4/maps/flat-bent.txt")).unwrap().lines().map(|l| l.split(' ').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(lines.len() as u64, four["candidates"][0]["points"].as_u64().unwrap());
    assert!(lines.iter().all(|l| l.len() == 2 && l[0] < n && l[1] < n));
    let o = bin().arg("bench").arg("--dataset").arg(&data).arg("--out").arg(d.join("b0")).args(["--jobs", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jobs"));
    // A missing dataset is a clear error.
    let o = bin().arg("bench").arg("--dataset").arg(d.join("nope")).arg("--out").arg(d.join("b2")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("absent"));
}

#[test]
fn demo_runs_end_to_end_within_its_bound_and_render_writes_png() {
    let d = tmpdir("demo");
    let out = d.join("demo");
    let o = bin().arg("demo").arg("--out").arg(&out).arg("--quiet").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("within the demo's bound"), "{text}");
    for f in ["map.txt", "sparse.txt", "candidates.json", "fmap.npy", "a_colored.ply", "b_colored.ply", "match.png", "candidates.png", "report.html", "summary.json"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["evaluation"]["dense"]["direct"]["mean"].as_f64().unwrap() <= 0.02);
    // A second run reuses its own directory.
    assert!(bin().arg("demo").arg("--out").arg(&out).arg("--quiet").output().unwrap().status.success());
    // The colour PLY reads back as a mesh.
    let m = shapecorr::io::read_mesh(out.join("b_colored.ply")).unwrap();
    assert!(m.num_vertices() > 1000);
    // render: a mesh and a colour file.
    let mesh = d.join("s.off");
    assert!(bin().args(["generate", "sphere", "-r", "2", "--out"]).arg(&mesh).status().unwrap().success());
    let n = shapecorr::io::read_mesh(&mesh).unwrap().num_vertices();
    std::fs::write(d.join("c.txt"), "255 0 0\n".repeat(n)).unwrap();
    let png = d.join("s.png");
    let o = bin().arg("render").arg(&mesh).arg("--colors").arg(d.join("c.txt")).arg("--out").arg(&png).args(["--size", "64"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
    std::fs::write(d.join("bad.txt"), "255 0\n").unwrap();
    let o = bin().arg("render").arg(&mesh).arg("--colors").arg(d.join("bad.txt")).arg("--out").arg(d.join("x.png")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.txt"));
}

/// The report page in headless Chromium: it must run its script without errors and draw both
/// shapes. Skipped (with a message) where Chromium is not installed (Debian: `chromium`).
#[test]
fn report_html_loads_in_headless_chromium() {
    let browser = ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find(|b| Command::new(b).arg("--version").output().map(|o| o.status.success()).unwrap_or(false));
    let Some(browser) = browser else {
        eprintln!("SKIPPED report_html_loads_in_headless_chromium: no chromium on PATH (Debian package `chromium`)");
        return;
    };
    let d = tmpdir("html");
    let (a, b) = (d.join("a.off"), d.join("b.off"));
    assert!(bin().args(["generate", "strip", "-r", "24", "--out"]).arg(&a).status().unwrap().success());
    assert!(bin().args(["generate", "bent-strip", "-r", "24", "--out"]).arg(&b).status().unwrap().success());
    let out = d.join("out");
    assert!(bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out).args(["--fine", "20", "--quiet"]).status().unwrap().success());
    let page = out.join("report.html");
    let o = Command::new(browser)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0", "--dump-dom"])
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    assert!(dom.contains("ready: A "), "the page did not finish: {}", &dom[dom.find("id=\"status\"").unwrap_or(0)..].chars().take(300).collect::<String>());
    assert!(!dom.contains("data-error="), "the page's error handler fired");
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(!log.contains("Uncaught"), "console errors: {log}");
    // Both canvases report the faces they drew.
    assert_eq!(dom.matches("data-faces=").count(), 2, "both shapes drawn");
}

/// The corpus of hostile inputs of the reliability issue, through `match`: each gets exit code 2
/// and a message naming the file, the inputs are left untouched, and no output is written.
#[test]
fn hostile_inputs_get_exit_code_2_naming_the_file() {
    let d = tmpdir("hostile");
    let good = d.join("good.off");
    assert!(bin().args(["generate", "sphere", "-r", "3", "--out"]).arg(&good).status().unwrap().success());
    let mut binply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    binply.extend_from_slice(&[0u8; 30]); // 36 bytes of vertices needed, then a face
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.off", vec![], "empty"),
        ("truncated.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1".to_vec(), "truncated"),
        ("magic.off", b"OFX\n3 1 0\n".to_vec(), "OFF"),
        ("nan.off", b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n".to_vec(), "not finite"),
        ("negative.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n".to_vec(), "out of range"),
        ("range.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n".to_vec(), "out of range"),
        ("huge.off", b"OFF\n1000000000000 1000000000000 0\n0 0 0\n".to_vec(), "impossible"),
        ("short.ply", binply, "more data"),
        ("repeated.off", b"OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 1 3\n".to_vec(), "good.off"),
        ("isolated.off", b"OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n5 5 5\n3 0 1 2\n".to_vec(), "isolated"),
        ("flat.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n".to_vec(), "degenerate"),
        ("triangle.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n".to_vec(), "only 3 vertices"),
    ];
    for (name, bytes, needle) in &cases {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        let out = d.join(format!("out-{name}"));
        let o = bin().arg("match").arg(&p).arg(&good).arg("--out").arg(&out).arg("--quiet").output().unwrap();
        let msg = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {msg}");
        assert!(msg.contains(name.split('.').next().unwrap()) || msg.contains(needle), "{name}: {msg}");
        assert!(msg.contains(needle) || *needle == "good.off", "{name}: expected '{needle}' in: {msg}");
        assert!(!msg.contains("panicked"), "{name}: {msg}");
        assert_eq!(&std::fs::read(&p).unwrap(), bytes, "{name} was modified");
        assert!(!out.join("map.txt").exists());
    }
}

#[test]
fn symmetry_writes_a_reflection_of_the_strip() {
    let d = tmpdir("sym");
    let mesh = d.join("strip.off");
    assert!(bin().args(["generate", "strip", "-r", "24", "--out"]).arg(&mesh).status().unwrap().success());
    let out_map = d.join("sym.txt");
    let out = bin().arg("symmetry").arg(&mesh).arg("--out").arg(&out_map).args(["-k", "30"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let m = shapecorr::io::read_mesh(&mesh).unwrap();
    let images: Vec<usize> = std::fs::read_to_string(&out_map).unwrap().lines().map(|l| l.trim().parse().unwrap()).collect();
    assert_eq!(images.len(), m.num_vertices());
    assert!(images.iter().all(|&v| v < m.num_vertices()));
    // The flat strip's reflections are x -> -x and y -> -y about its centre; the map must be
    // close to one of them (in units of the strip's width 1).
    let (lo, hi) = m.bounding_box().unwrap();
    let c = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let p = &m.positions;
    let off = |flip_x: bool| -> f64 {
        (0..images.len())
            .map(|v| {
                let want = if flip_x { [2.0 * c[0] - p[v][0], p[v][1]] } else { [p[v][0], 2.0 * c[1] - p[v][1]] };
                ((p[images[v]][0] - want[0]).powi(2) + (p[images[v]][1] - want[1]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / images.len() as f64
    };
    let best = off(true).min(off(false));
    assert!(best < 0.1, "mean distance to the nearest reflection {best}; {err}");
    assert!(err.contains("orientation agreement"), "{err}");
    // A missing mesh is an error naming the file.
    let out = bin().arg("symmetry").arg(d.join("absent.off")).arg("--out").arg(d.join("x.txt")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("absent.off"));
}

/// `match --landmarks`: the given matches (the strip's half turn, the rectangle's other direct
/// isometry) are the start, so the map is the half turn; the summary records them. Bad files
/// and conflicting options exit 2 naming the problem. `bench --landmarks-dir` needs a file per
/// pair.
#[test]
fn match_starts_from_given_landmarks() {
    let d = tmpdir("landmarks");
    let (data, a, b, n) = strip_dataset(&d);
    let given = d.join("half.txt");
    let lines: String = (0..n).step_by(n / 12).map(|v| format!("{v} {}\n", n - 1 - v)).collect();
    std::fs::write(&given, format!("# the half turn\n{lines}")).unwrap();
    let out = d.join("out");
    let r = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(&out).arg("--landmarks").arg(&given).arg("--quiet").output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let images: Vec<usize> = std::fs::read_to_string(out.join("map.txt")).unwrap().lines().map(|l| l.parse().unwrap()).collect();
    let m = shapecorr::io::read_mesh(&b).unwrap();
    let off = |want: &dyn Fn(usize) -> usize| -> f64 {
        (0..n).map(|v| { let (p, q) = (m.positions[images[v]], m.positions[want(v)]); (0..3).map(|c| (p[c] - q[c]).powi(2)).sum::<f64>().sqrt() }).sum::<f64>() / n as f64
    };
    let (to_half, to_id) = (off(&|v| n - 1 - v), off(&|v| v));
    assert!(to_half < 0.02 && to_id > 0.2, "mean distance to the half turn {to_half}, to the identity {to_id}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["landmarks"]["matches"].as_u64(), Some(lines.lines().count() as u64), "{s}");
    assert_eq!(s["dense"]["screening"].as_array().map(|x| x.len()), Some(1), "{s}");
    // Bad files and options.
    let bad = |name: &str, text: &str| -> PathBuf {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let cases = [
        (bad("range.txt", &format!("0 0\n{n} 1\n")), "out of range"),
        (bad("dense.txt", "1\n2\n"), "dense.txt"),
        (bad("empty.txt", "# nothing\n"), "empty.txt"),
        (bad("word.txt", "0 x\n"), "not a non-negative integer"),
        (d.join("absent.txt"), "absent.txt"),
    ];
    for (file, says) in &cases {
        let r = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(d.join("x")).arg("--force").arg("--landmarks").arg(file).arg("--quiet").output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{file:?}: {err}");
        assert!(err.contains(says) && err.contains(file.file_name().unwrap().to_str().unwrap()), "{file:?}: {err}");
    }
    let r = bin().arg("match").arg(&a).arg(&b).arg("--out").arg(d.join("y")).arg("--landmarks").arg(&given).args(["--start", "free", "--quiet"]).output().unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--start"));
    // bench: one file per pair, checked before any work.
    let pairs = d.join("pairs.txt");
    std::fs::write(&pairs, "flat bent\n").unwrap();
    let lmdir = d.join("lm");
    std::fs::create_dir_all(&lmdir).unwrap();
    let run = |out: &str| bin().arg("bench").arg("--dataset").arg(&data).arg("--pairs").arg(&pairs).arg("--landmarks-dir").arg(&lmdir).arg("--out").arg(d.join(out)).arg("--quiet").output().unwrap();
    let r = run("b1");
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("flat-bent.txt"), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(!d.join("b1").exists(), "nothing written before the check");
    std::fs::copy(&given, lmdir.join("flat-bent.txt")).unwrap();
    let r = run("b2");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let p: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("b2").join("pairs").join("flat-bent.json")).unwrap()).unwrap();
    // Against the identity truth, the half turn's map is far off.
    assert!(p["dense"]["direct"]["mean"].as_f64().unwrap() > 0.2, "{p}");
}
