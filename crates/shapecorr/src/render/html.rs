//! `report.html`: one self-contained page (no network access) with an interactive view of both
//! shapes (drag to rotate, wheel to zoom, click a point of A to see its image on B), the ranked
//! candidates, the timings and, when ground truth was given, the error curve.

use crate::mesh::Mesh;

/// What the report shows besides the meshes.
pub struct ReportData<'a> {
    pub title: &'a str,
    pub a: &'a Mesh,
    pub b: &'a Mesh,
    pub colors_a: &'a [[u8; 3]],
    pub colors_b: &'a [[u8; 3]],
    /// The dense map from A to B (`images[i]` is the vertex of B for vertex i of A), if any.
    pub map: Option<&'a [usize]>,
    /// JSON array of the ranked candidates (rank, cost, orientation, ...), as written to
    /// candidates.json but without the pairs.
    pub candidates_json: String,
    /// JSON object of timings (stage: seconds).
    pub timings_json: String,
    /// Cumulative error curves `(label, points)` when ground truth was given.
    pub curves: Vec<(String, Vec<(f64, f64)>)>,
}

fn mesh_json(m: &Mesh, colors: &[[u8; 3]]) -> String {
    let mut s = String::with_capacity(40 * m.num_vertices());
    s.push_str("{\"p\":[");
    for (i, p) in m.positions.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("{:.5},{:.5},{:.5}", p[0], p[1], p[2]));
    }
    s.push_str("],\"f\":[");
    for (i, t) in m.faces.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("{},{},{}", t[0], t[1], t[2]));
    }
    s.push_str("],\"c\":[");
    for (i, c) in colors.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("{},{},{}", c[0], c[1], c[2]));
    }
    s.push_str("]}");
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The page as a string.
pub fn report_html(d: &ReportData<'_>) -> String {
    let map = d.map.map(|m| format!("[{}]", m.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(","))).unwrap_or_else(|| "null".into());
    let curves = format!(
        "[{}]",
        d.curves
            .iter()
            .map(|(l, pts)| format!("{{\"label\":{:?},\"pts\":[{}]}}", l, pts.iter().map(|(x, y)| format!("[{x:.4},{y:.4}]")).collect::<Vec<_>>().join(",")))
            .collect::<Vec<_>>()
            .join(",")
    );
    let data = format!(
        "{{\"a\":{},\"b\":{},\"map\":{},\"candidates\":{},\"timings\":{},\"curves\":{}}}",
        mesh_json(d.a, d.colors_a),
        mesh_json(d.b, d.colors_b),
        map,
        d.candidates_json,
        d.timings_json,
        curves
    );
    TEMPLATE.replace("__TITLE__", &escape(d.title)).replace("__DATA__", &data)
}

const TEMPLATE: &str = r##"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>
body{font-family:sans-serif;margin:16px;color:#222}
.views{display:flex;gap:12px;flex-wrap:wrap}
canvas{border:1px solid #ccc;background:#fff;cursor:grab}
table{border-collapse:collapse;margin-top:8px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
#status{color:#555;font-size:90%}
</style></head><body>
<h2>__TITLE__</h2>
<p>Left: shape A; right: shape B coloured through the map (A to B). Drag to rotate, wheel to zoom;
click a point of A to mark it (red) and its image on B.</p>
<div class="views"><canvas id="ca" width="480" height="480"></canvas><canvas id="cb" width="480" height="480"></canvas></div>
<div id="status">loading</div>
<h3>Candidates</h3><div id="cands"></div>
<h3>Timings (seconds)</h3><div id="times"></div>
<div id="curvebox"><h3>Error curve</h3><p>Share of points (y) within a normalised geodesic error (x, 0 to 0.25).</p><canvas id="curve" width="480" height="300"></canvas></div>
<script>
"use strict";
const DATA = __DATA__;
const status = document.getElementById("status");
window.onerror = function (m) { status.textContent = "error: " + m; status.dataset.error = "1"; };
function View(canvas, mesh) {
  this.c = canvas; this.g = canvas.getContext("2d"); this.m = mesh;
  this.yaw = 0; this.pitch = -0.25; this.zoom = 1; this.mark = -1;
  const p = mesh.p, n = p.length / 3;
  let lo = [1e300, 1e300, 1e300], hi = [-1e300, -1e300, -1e300];
  for (let i = 0; i < n; i++) for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[3*i+k]); hi[k] = Math.max(hi[k], p[3*i+k]); }
  this.center = [0, 1, 2].map(k => (lo[k] + hi[k]) / 2);
  let r = 0;
  for (let i = 0; i < n; i++) { let d = 0; for (let k = 0; k < 3; k++) d += (p[3*i+k] - this.center[k]) ** 2; r = Math.max(r, d); }
  this.radius = Math.sqrt(r) || 1;
  this.sx = new Float64Array(n); this.sy = new Float64Array(n); this.sz = new Float64Array(n);
  this.order = []; this.drawn = 0;
  let drag = null;
  canvas.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY, false]; });
  window.addEventListener("mouseup", e => { if (drag && !drag[2] && this.onpick) this.onpick(this.pick(e)); drag = null; });
  window.addEventListener("mousemove", e => { if (!drag) return; const dx = e.clientX - drag[0], dy = e.clientY - drag[1];
    if (Math.abs(dx) + Math.abs(dy) > 2) { drag[2] = true; this.yaw += dx * 0.01; this.pitch += dy * 0.01; drag[0] = e.clientX; drag[1] = e.clientY; this.draw(); } });
  canvas.addEventListener("wheel", e => { e.preventDefault(); this.zoom *= Math.exp(-e.deltaY * 0.001); this.draw(); });
}
View.prototype.project = function () {
  const p = this.m.p, n = p.length / 3, W = this.c.width, H = this.c.height;
  const s = 0.48 * Math.min(W, H) / this.radius * this.zoom;
  const cy = Math.cos(this.yaw), sy = Math.sin(this.yaw), cp = Math.cos(this.pitch), sp = Math.sin(this.pitch);
  for (let i = 0; i < n; i++) {
    const x0 = p[3*i] - this.center[0], y0 = p[3*i+1] - this.center[1], z0 = p[3*i+2] - this.center[2];
    const x = cy * x0 + sy * z0, z1 = -sy * x0 + cy * z0, y = cp * y0 - sp * z1, z = sp * y0 + cp * z1;
    this.sx[i] = W / 2 + s * x; this.sy[i] = H / 2 - s * y; this.sz[i] = z;
  }
};
View.prototype.draw = function () {
  this.project();
  const f = this.m.f, col = this.m.c, g = this.g, nf = f.length / 3;
  g.fillStyle = "#fff"; g.fillRect(0, 0, this.c.width, this.c.height);
  const order = new Array(nf);
  for (let t = 0; t < nf; t++) order[t] = t;
  const depth = new Float64Array(nf);
  for (let t = 0; t < nf; t++) depth[t] = this.sz[f[3*t]] + this.sz[f[3*t+1]] + this.sz[f[3*t+2]];
  order.sort((a, b) => depth[a] - depth[b]);
  for (const t of order) {
    const a = f[3*t], b = f[3*t+1], c = f[3*t+2];
    const ux = this.sx[b] - this.sx[a], uy = this.sy[b] - this.sy[a], vx = this.sx[c] - this.sx[a], vy = this.sy[c] - this.sy[a];
    const area = ux * vy - uy * vx, len = Math.hypot(ux, uy) * Math.hypot(vx, vy) || 1;
    const shade = 0.35 + 0.65 * Math.min(1, Math.abs(area) / len * 1.2);
    const rgb = [0, 1, 2].map(k => Math.round(shade * (col[3*a+k] + col[3*b+k] + col[3*c+k]) / 3));
    g.fillStyle = "rgb(" + rgb.join(",") + ")"; g.strokeStyle = g.fillStyle;
    g.beginPath(); g.moveTo(this.sx[a], this.sy[a]); g.lineTo(this.sx[b], this.sy[b]); g.lineTo(this.sx[c], this.sy[c]); g.closePath(); g.fill(); g.stroke();
  }
  this.order = order; this.drawn = nf;
  if (this.mark >= 0) { g.fillStyle = "#e00"; g.strokeStyle = "#000"; g.beginPath(); g.arc(this.sx[this.mark], this.sy[this.mark], 7, 0, 7); g.fill(); g.stroke(); }
  this.c.dataset.faces = String(nf);
};
View.prototype.pick = function (e) {
  const r = this.c.getBoundingClientRect(), x = e.clientX - r.left, y = e.clientY - r.top, f = this.m.f;
  for (let k = this.order.length - 1; k >= 0; k--) {
    const t = this.order[k], a = f[3*t], b = f[3*t+1], c = f[3*t+2];
    const d = (px, py, qx, qy) => (px - x) * (qy - y) - (py - y) * (qx - x);
    const s1 = d(this.sx[a], this.sy[a], this.sx[b], this.sy[b]), s2 = d(this.sx[b], this.sy[b], this.sx[c], this.sy[c]), s3 = d(this.sx[c], this.sy[c], this.sx[a], this.sy[a]);
    if ((s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0)) {
      let best = a, bd = 1e300;
      for (const v of [a, b, c]) { const dd = (this.sx[v] - x) ** 2 + (this.sy[v] - y) ** 2; if (dd < bd) { bd = dd; best = v; } }
      return best;
    }
  }
  return -1;
};
const va = new View(document.getElementById("ca"), DATA.a), vb = new View(document.getElementById("cb"), DATA.b);
va.onpick = function (i) {
  va.mark = i; vb.mark = (i >= 0 && DATA.map) ? DATA.map[i] : -1; va.draw(); vb.draw();
  status.textContent = i < 0 ? "nothing picked" : "vertex " + i + " of A -> vertex " + vb.mark + " of B";
};
va.draw(); vb.draw();
function table(rows, keys) {
  let h = "<table><tr>" + keys.map(k => "<th>" + k + "</th>").join("") + "</tr>";
  for (const r of rows) h += "<tr>" + keys.map(k => "<td>" + (typeof r[k] === "number" ? (Number.isInteger(r[k]) ? String(r[k]) : r[k].toFixed(4)) : (r[k] === undefined || r[k] === null ? "" : String(r[k]))) + "</td>").join("") + "</tr>";
  return h + "</table>";
}
const pref = ["rank", "cost", "orientation", "orientation_agreement", "points"];
const ck = DATA.candidates.length ? pref.filter(k => k in DATA.candidates[0]).concat(Object.keys(DATA.candidates[0]).filter(k => !pref.includes(k))) : [];
document.getElementById("cands").innerHTML = table(DATA.candidates, ck);
document.getElementById("times").innerHTML = table(Object.entries(DATA.timings).map(([k, v]) => ({stage: k, seconds: v})), ["stage", "seconds"]);
if (DATA.curves.length) {
  const c = document.getElementById("curve"), g = c.getContext("2d"), W = c.width, H = c.height, L = 40, B = H - 30;
  g.strokeStyle = "#ddd";
  for (let i = 0; i <= 5; i++) { const x = L + i * (W - L - 10) / 5; g.beginPath(); g.moveTo(x, 10); g.lineTo(x, B); g.stroke(); g.fillText((0.05 * i).toFixed(2), x - 10, H - 12); }
  for (let i = 0; i <= 4; i++) { const y = B - i * (B - 10) / 4; g.beginPath(); g.moveTo(L, y); g.lineTo(W - 10, y); g.stroke(); g.fillText((0.25 * i).toFixed(2), 5, y + 3); }
  const colors = ["#1f77b4", "#ff7f0e", "#2ca02c"];
  DATA.curves.forEach((cv, k) => { g.strokeStyle = colors[k % 3]; g.lineWidth = 2; g.beginPath();
    cv.pts.forEach(([x, y], i) => { const px = L + x / 0.25 * (W - L - 10), py = B - y * (B - 10); if (i) g.lineTo(px, py); else g.moveTo(px, py); }); g.stroke();
    g.fillStyle = colors[k % 3]; g.fillText(cv.label, W - 150, 20 + 14 * k); });
} else { document.getElementById("curvebox").style.display = "none"; }
if (!status.dataset.error) status.textContent = "ready: A " + DATA.a.p.length / 3 + " vertices, B " + DATA.b.p.length / 3 + " vertices, drawn " + va.drawn + " + " + vb.drawn + " faces";
</script></body></html>
"##;
