// The flux over two-toned print by edge integrals of tabulated kernels, one invocation
// per pose: the GPU's copy of coincide-sensor's FastFlux (fast.rs), in f32.
//
//   Φ = U(h) · [ρ_paper + (ρ_ink − ρ_paper) · f],   f = (∮_∂ink G dv) / M,
//
// G(u, v) = ∫_{−∞}^{u} K du′ tabulated per height in the package frame (the tables are
// FastFlux's own, uploaded once per sensor configuration), f interpolated in ln h through
// four tables (Lagrange), U(h) Catmull-Rom in ln h on the reference's uniform flux. The
// host finds each pose's tables and abscissae in f64 (so that the band a pose reads is the
// band uploaded for it) and moves an edge scene into the edge's frame.
//
// Layout of `tables` (f32):
//   rule: nodes (x, w) pairs from 0; uniform flux from offsets.x (offsets.y values);
//   table k from offsets.z + k · offsets.w: [u0, u1, v0, v1, du, dv, 1/du, 1/dv, M, cells
//   (bits), 0, 0], then G ((n + 2) rows of n + 1 nodes), then R (n + 2), then C (n + 2).

struct Globals {
    // ρ ink, ρ paper, 0, 0
    print: vec4<f32>,
    // poses in this dispatch, workgroups along x, rule nodes (= NODES), mode (0: uniform, 1: the
    // edges edge_range for every pose, 2: tiled ink, per pose its band's tiles)
    work: vec4<u32>,
    // uniform flux base, its length, first table's base, floats per table
    offsets: vec4<u32>,
    // mode 1: edges [x, y)
    edge_range: vec4<u32>,
}

struct Pose {
    // face centre x, y (world mm; the edge's frame for an edge), sin and cos of −baseline
    place: vec4<f32>,
    // abscissa among the four tables (in [1, 2]), the uniform table's abscissa, the first
    // table (bits), the band's slot in `bands` (bits)
    at: vec4<f32>,
}

struct Band {
    // tile (0, 0)'s lower-left corner (world mm), 1 / tile side, 0
    origin: vec4<f32>,
    // columns, rows, first tile in `tiles`, 0
    grid: vec4<u32>,
}

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var<storage, read> poses: array<Pose>;
@group(0) @binding(2) var<storage, read> tables: array<f32>;
@group(0) @binding(3) var<storage, read> bands: array<Band>;
// (start, end) into `edges`; (0, 0) paper, (1, 0) ink.
@group(0) @binding(4) var<storage, read> tiles: array<vec2<u32>>;
// (ax, ay, bx, by), world mm, ink on the left.
@group(0) @binding(5) var<storage, read> edges: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> flux_out: array<f32>;

const HEADER: u32 = 12u;
// Gauss-Legendre nodes along an edge's piece inside a box (FastFlux's rule; the host
// refuses tables with another).
const NODES: u32 = 12u;

// One table as the loops read it.
struct Table {
    base: u32,
    n: u32,
    u0: f32,
    u1: f32,
    v0: f32,
    v1: f32,
    dv: f32,
    inv_du: f32,
    inv_dv: f32,
    mass: f32,
}

fn table(k: u32) -> Table {
    let b = g.offsets.z + k * g.offsets.w;
    return Table(
        b,
        bitcast<u32>(tables[b + 9u]),
        tables[b],
        tables[b + 1u],
        tables[b + 2u],
        tables[b + 3u],
        tables[b + 5u],
        tables[b + 6u],
        tables[b + 7u],
        tables[b + 8u],
    );
}

// C(v): the mass right of the box in the rows below v (R linear between rows).
fn table_c(t: Table, v: f32) -> f32 {
    let n = t.n;
    let x = clamp((v - t.v0) * t.inv_dv + 0.5, 0.0, f32(n + 1u));
    let k = min(u32(x), n);
    let f = x - f32(k);
    let rows = t.base + HEADER + (n + 2u) * (n + 1u);
    let cumulative = rows + n + 2u;
    let r0 = tables[rows + k];
    let r1 = tables[rows + k + 1u];
    return tables[cumulative + k] + (r0 * f + 0.5 * (r1 - r0) * f * f) * t.dv;
}

// G(u, v), bilinear; zero a row beyond the box, clamped in u.
fn table_g(t: Table, u: f32, v: f32) -> f32 {
    let n = t.n;
    let y = (v - t.v0) * t.inv_dv + 0.5;
    if !(y > 0.0 && y < f32(n + 1u)) {
        return 0.0;
    }
    let s = clamp((u - t.u0) * t.inv_du, 0.0, f32(n));
    let i = min(u32(s), n - 1u);
    let j = min(u32(y), n);
    let fs = s - f32(i);
    let ft = y - f32(j);
    let w = n + 1u;
    let at = t.base + HEADER + j * w + i;
    let lo = mix(tables[at], tables[at + 1u], fs);
    let hi = mix(tables[at + w], tables[at + w + 1u], fs);
    return mix(lo, hi, ft);
}

// ∫ G dv along one package-frame edge a → b (FastFlux's HeightTable::mass_over, per
// edge), with few branches (a SIMD lane's branches cost its neighbours too): within the
// strip of rows, x(t) is monotone, so the piece right of the box is one interval
// [r0, r1] (C answers there) and the piece inside it one interval [ca, cb] (quadrature).
fn edge_mass(t: Table, a: vec2<f32>, b: vec2<f32>) -> f32 {
    let half = 0.5 / t.inv_dv;
    let s0 = t.v0 - half;
    let s1 = t.v1 + half;
    let dv = b.y - a.y;
    if dv == 0.0 || max(a.y, b.y) <= s0 || min(a.y, b.y) >= s1 || max(a.x, b.x) <= t.u0 {
        return 0.0;
    }
    let du = b.x - a.x;
    let p0 = (s0 - a.y) / dv;
    let p1 = (s1 - a.y) / dv;
    let t0 = max(min(p0, p1), 0.0);
    let t1 = min(max(p0, p1), 1.0);
    // Where x crosses u0 and u1 (for du = 0, wholly on one side or inside).
    var c0 = select(t1, t0, a.x >= t.u0);
    var c1 = select(t1, t0, a.x >= t.u1);
    if du != 0.0 {
        c0 = clamp((t.u0 - a.x) / du, t0, t1);
        c1 = clamp((t.u1 - a.x) / du, t0, t1);
    }
    // Rightward (du > 0), right of u1 is [c1, t1]; leftward, [t0, c1]; du = 0: [c1, t1],
    // all of it or nothing as c1 says (t0 right of u1, t1 not).
    let rightward = du >= 0.0;
    let r0 = select(t0, c1, rightward);
    let r1 = select(c1, t1, rightward);
    var total = 0.0;
    if r1 > r0 {
        total = table_c(t, a.y + r1 * dv) - table_c(t, a.y + r0 * dv);
    }
    let ca = min(c0, c1);
    var cb = max(c0, c1);
    if du == 0.0 {
        // Inside the box: [t0, t1]; beyond it: nothing.
        cb = select(ca, t1, a.x > t.u0 && a.x < t.u1);
    }
    if cb > ca {
        var sum = 0.0;
        for (var q = 0u; q < NODES; q++) {
            let x = tables[2u * q];
            let w = tables[2u * q + 1u];
            let p = ca + (cb - ca) * x;
            sum += w * table_g(t, a.x + p * du, a.y + p * dv);
        }
        total += sum * (cb - ca) * dv;
    }
    return total;
}

fn lagrange4(y: vec4<f32>, x: f32) -> f32 {
    let l0 = -(x - 1.0) * (x - 2.0) * (x - 3.0) / 6.0;
    let l1 = x * (x - 2.0) * (x - 3.0) / 2.0;
    let l2 = -x * (x - 1.0) * (x - 3.0) / 2.0;
    let l3 = x * (x - 1.0) * (x - 2.0) / 6.0;
    return dot(y, vec4<f32>(l0, l1, l2, l3));
}

// The uniform flux at ρ = 1: Catmull-Rom at abscissa x, ends clamped.
fn uniform_w(x: f32) -> f32 {
    let len = i32(g.offsets.y);
    let i = clamp(i32(floor(x)), 0, len - 2);
    let f = x - f32(i);
    let base = i32(g.offsets.x);
    let p0 = tables[base + clamp(i - 1, 0, len - 1)];
    let p1 = tables[base + i];
    let p2 = tables[base + i + 1];
    let p3 = tables[base + clamp(i + 2, 0, len - 1)];
    return p1 + 0.5 * f * (p2 - p0 + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0)));
}

@compute @workgroup_size(64)
fn edge_flux_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let item = id.x + id.y * g.work.y * 64u;
    if item >= g.work.x {
        return;
    }
    let pose = poses[item];
    let xy = pose.place.xy;
    let s = pose.place.z;
    let c = pose.place.w;
    let first = bitcast<u32>(pose.at.z);

    // The pose's edges: [e0, e1), or a window wholly paper (f = 0) or ink (f = 1).
    var e0 = 0u;
    var e1 = 0u;
    var whole = 0.0;
    if g.work.w == 1u {
        e0 = g.edge_range.x;
        e1 = g.edge_range.y;
    } else if g.work.w == 2u {
        let band = bands[bitcast<u32>(pose.at.w)];
        let cell = floor((xy - band.origin.xy) * band.origin.z);
        if cell.x >= 0.0 && cell.y >= 0.0 && cell.x < f32(band.grid.x) && cell.y < f32(band.grid.y) {
            let tile = tiles[band.grid.z + u32(cell.y) * band.grid.x + u32(cell.x)];
            if tile.x > tile.y {
                whole = 1.0;
            } else {
                e0 = tile.x;
                e1 = tile.y;
            }
        }
    }

    var f = vec4<f32>(whole);
    if e1 > e0 {
        let t0 = table(first);
        let t1 = table(first + 1u);
        let t2 = table(first + 2u);
        let t3 = table(first + 3u);
        // The strip of rows any of the four tables has (edges beyond it add nothing).
        let lo = min(min(t0.v0, t1.v0), min(t2.v0, t3.v0)) - 2.0 / min(min(t0.inv_dv, t1.inv_dv), min(t2.inv_dv, t3.inv_dv));
        let hi = max(max(t0.v1, t1.v1), max(t2.v1, t3.v1)) + 2.0 / min(min(t0.inv_dv, t1.inv_dv), min(t2.inv_dv, t3.inv_dv));
        var m = vec4<f32>(0.0);
        for (var e = e0; e < e1; e++) {
            let ed = edges[e];
            // Into the package frame: rotation by −baseline about the face centre.
            let da = ed.xy - xy;
            let db = ed.zw - xy;
            let a = vec2<f32>(c * da.x - s * da.y, s * da.x + c * da.y);
            let b = vec2<f32>(c * db.x - s * db.y, s * db.x + c * db.y);
            if max(a.y, b.y) <= lo || min(a.y, b.y) >= hi {
                continue;
            }
            m.x += edge_mass(t0, a, b);
            m.y += edge_mass(t1, a, b);
            m.z += edge_mass(t2, a, b);
            m.w += edge_mass(t3, a, b);
        }
        let masses = vec4<f32>(t0.mass, t1.mass, t2.mass, t3.mass);
        f = select(vec4<f32>(0.0), m / masses, masses > vec4<f32>(0.0));
    }
    let fraction = lagrange4(f, pose.at.x);
    let u = uniform_w(pose.at.y);
    flux_out[item] = u * (g.print.y + (g.print.x - g.print.y) * fraction);
}
