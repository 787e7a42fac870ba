//! A mutation fuzzer for every parser, on stable Rust (cargo-fuzz needs a nightly toolchain,
//! which this project's machines do not have; the same targets exist for it under `fuzz/`).
//!
//! `cargo run --release --example fuzz_parsers -- [SECONDS_PER_TARGET] [OUT_DIR]`
//!
//! For each target (OFF, OBJ, PLY ascii, PLY binary, .vts, map files) it mutates a corpus of
//! valid and invalid seeds (bit flips, byte insertions and deletions, splices, numbers replaced
//! by extreme ones), calls the parser under `catch_unwind`, and grows the corpus with inputs
//! that parse. A panic is a finding: the input is saved in OUT_DIR and counted. Prints one line
//! per target: executions, seconds, corpus size, parsed share, findings.

use shapecorr::eval::{parse_map, parse_vts};
use shapecorr::io::{parse_obj, parse_off, parse_ply};
use shapecorr::util::Rng;
use std::path::Path;
use std::time::Instant;

type Target = fn(&[u8]) -> bool;

fn off(b: &[u8]) -> bool {
    parse_off(Path::new("fuzz.off"), b).is_ok()
}
fn obj(b: &[u8]) -> bool {
    parse_obj(Path::new("fuzz.obj"), b).is_ok()
}
fn ply(b: &[u8]) -> bool {
    parse_ply(Path::new("fuzz.ply"), b).is_ok()
}
fn vts(b: &[u8]) -> bool {
    parse_vts(Path::new("fuzz.vts"), b, 1000).is_ok()
}
fn map(b: &[u8]) -> bool {
    parse_map(Path::new("fuzz.txt"), b, Some(4), 1000).is_ok() | parse_map(Path::new("fuzz.txt"), b, None, 1000).is_ok()
}

fn binary_ply() -> Vec<u8> {
    let mut v = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for p in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for x in p {
            v.extend_from_slice(&x.to_le_bytes());
        }
    }
    v.push(3);
    for i in [0i32, 1, 2] {
        v.extend_from_slice(&i.to_le_bytes());
    }
    v
}

fn seeds(name: &str) -> Vec<Vec<u8>> {
    let s: Vec<&[u8]> = match name {
        "off" => vec![b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", b"OFF 4 2 0 0 0 0 1 0 0 0 1 0 1 1 0 3 0 1 2 4 0 1 3 2\n", b"COFF\n3 1 0\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n0 1 0 1 1 1 1\n3 0 1 2\n", b"OFF\n"],
        "obj" => vec![b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1/1/1 2/2/2 4/4/4 3/3/3\nf -1 -2 -3\n"],
        "ply" => vec![b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"],
        "vts" => vec![b"1\n2\n3\n", b"5 0.2 0.3\n7\n"],
        "map" => vec![b"0\n1\n2\n3\n", b"0 5\n3 7\n", b"# c\n0 1\n"],
        _ => vec![],
    };
    let mut v: Vec<Vec<u8>> = s.into_iter().map(|x| x.to_vec()).collect();
    if name == "plybin" {
        v.push(binary_ply());
    }
    v
}

fn mutate(rng: &mut Rng, corpus: &[Vec<u8>], x: &[u8]) -> Vec<u8> {
    let mut v = x.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(7) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(v.len() + 1);
                v.insert(i, rng.below(256) as u8);
            }
            2 if !v.is_empty() => {
                let i = rng.below(v.len());
                let n = 1 + rng.below(8.min(v.len() - i));
                v.drain(i..i + n);
            }
            3 => {
                // Replace a run of digits by an extreme number.
                let extremes: [&[u8]; 8] = [b"1000000000000", b"-1", b"0", b"4294967296", b"nan", b"inf", b"1e308", b"18446744073709551615"];
                if let Some(start) = (0..v.len()).filter(|&i| v[i].is_ascii_digit()).nth(rng.below(8)) {
                    let mut end = start;
                    while end < v.len() && v[end].is_ascii_digit() {
                        end += 1;
                    }
                    let e = extremes[rng.below(extremes.len())];
                    v.splice(start..end, e.iter().copied());
                }
            }
            4 if !corpus.is_empty() => {
                // Splice with another corpus entry.
                let o = &corpus[rng.below(corpus.len())];
                let (i, j) = (rng.below(v.len() + 1), rng.below(o.len() + 1));
                v.truncate(i);
                v.extend_from_slice(&o[j..]);
            }
            5 if !v.is_empty() => {
                let i = rng.below(v.len());
                v.truncate(i);
            }
            _ => {
                let i = rng.below(v.len() + 1);
                let tok: [&[u8]; 6] = [b" ", b"\n", b"-", b".", b"e", b"/"];
                let t = tok[rng.below(tok.len())];
                v.splice(i..i, t.iter().copied());
            }
        }
        if v.len() > 1 << 16 {
            v.truncate(1 << 16);
        }
    }
    v
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let secs: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(30.0);
    let out = std::path::PathBuf::from(args.get(2).cloned().unwrap_or_else(|| "fuzz-findings".into()));
    std::panic::set_hook(Box::new(|_| {}));
    let targets: [(&str, &str, Target); 6] = [("off", "off", off), ("obj", "obj", obj), ("ply", "ply", ply), ("plybin", "ply", ply), ("vts", "vts", vts), ("map", "txt", map)];
    let mut total_findings = 0;
    for (name, ext, f) in targets {
        let mut rng = Rng::new(0x5eed ^ name.len() as u64);
        let mut corpus = seeds(name);
        let t = Instant::now();
        let (mut execs, mut parsed, mut findings) = (0u64, 0u64, 0usize);
        while t.elapsed().as_secs_f64() < secs {
            let base = corpus[rng.below(corpus.len())].clone();
            let input = mutate(&mut rng, &corpus, &base);
            execs += 1;
            match std::panic::catch_unwind(|| f(&input)) {
                Ok(true) => {
                    parsed += 1;
                    if corpus.len() < 4096 && rng.below(8) == 0 {
                        corpus.push(input);
                    }
                }
                Ok(false) => {
                    if corpus.len() < 4096 && rng.below(64) == 0 {
                        corpus.push(input);
                    }
                }
                Err(_) => {
                    findings += 1;
                    std::fs::create_dir_all(&out).ok();
                    std::fs::write(out.join(format!("{name}-{findings}.{ext}")), &input).ok();
                }
            }
        }
        total_findings += findings;
        println!(
            "{name}: {execs} executions in {:.1} s, corpus {}, parsed {:.1}%, findings {findings}",
            t.elapsed().as_secs_f64(),
            corpus.len(),
            100.0 * parsed as f64 / execs.max(1) as f64
        );
    }
    if total_findings > 0 {
        eprintln!("{total_findings} inputs made a parser panic; saved in {}", out.display());
        std::process::exit(1);
    }
}
