// The sensor's single-bounce flux over printed artwork, one workgroup per (pose, tile).
//
// The same integrand as the CPU reference (coincide-sensor, integrate.rs), in f32:
//   Φ = ∬ E_e(x) · Σ_apertures w_i A [ρ(x)/π + f_s] · cos^k θ_R · cos θ_R · cos i_R / r_R² dA,
//   E_e = I0 cos^m θ_E · cos i_E / r_E²,
// over the emitter's footprint box, split into n × n cells. The kernel (everything but
// ρ) is taken at each cell's centre; ρ is the cell's exact mean over the artwork's
// texels (nearest-texel artwork, as the CPU's raster surface reads it), so an edge
// anywhere inside a cell is weighed by the area it covers, not by where a node falls.
//
// Positions are relative to the pose's face centre (x, y) and absolute in z, so f32
// keeps them to ~1e-6 mm. The host prepares each pose (package, aperture points,
// footprint) with coincide-sensor's PreparedPose: the geometry has one definition.

struct Globals {
    // cos(emitter cutoff), cos(receiver acceptance), emitter exponent m, receiver exponent k
    cones: vec4<f32>,
    // specular reflectance, specular exponent, I0 (W/sr), aperture area (mm²)
    optics: vec4<f32>,
    // ink ρ (grey 0), paper ρ (grey 255), ρ beyond the artwork, mm per texel
    surface: vec4<f32>,
    // cells per side n, aperture points, texture width, texture height (texels)
    grid: vec4<u32>,
    // (pose, tile) pairs in this dispatch, tiles per pose, workgroups along x, 0
    work: vec4<u32>,
}

struct Pose {
    // emitter position (x, y relative to the face centre; z absolute), box x0
    emitter: vec4<f32>,
    // emitter axis, box y0
    emitter_axis: vec4<f32>,
    // receiver axis, cell width (x)
    receiver_axis: vec4<f32>,
    // face centre in artwork millimetres: (x − left edge), (top edge − y); cell height (y); 0
    origin: vec4<f32>,
    // aperture points (relative like the emitter) and weights
    apertures: array<vec4<f32>, 7>,
}

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var<storage, read> poses: array<Pose>;
@group(0) @binding(2) var<storage, read_write> partial_flux: array<f32>;
@group(0) @binding(3) var artwork: texture_2d<f32>;

const WORKGROUP: u32 = 64u;
const PI: f32 = 3.14159265358979;
const TAU: f32 = 6.28318530717959;
// A cell never reads more than this many texels a side (a coarse cell over fine
// artwork): beyond it the mean is taken over an evenly spaced subset.
const MAX_TEXELS: i32 = 24;

var<workgroup> sums: array<f32, WORKGROUP>;

// The reflectance of one texel, or of the surface beyond the artwork.
fn texel_rho(col: i32, row: i32) -> f32 {
    if col < 0 || row < 0 || col >= i32(g.grid.z) || row >= i32(g.grid.w) {
        return g.surface.z;
    }
    let grey = textureLoad(artwork, vec2<i32>(col, row), 0).r;
    return g.surface.x + (g.surface.y - g.surface.x) * grey;
}

// The mean reflectance over [u0, u1] × [v0, v1] in texel units (columns, rows).
fn mean_rho(u0: f32, u1: f32, v0: f32, v1: f32) -> f32 {
    let c0 = i32(floor(u0));
    let c1 = i32(floor(u1));
    let r0 = i32(floor(v0));
    let r1 = i32(floor(v1));
    if c0 == c1 && r0 == r1 {
        return texel_rho(c0, r0);
    }
    let nc = min(c1 - c0 + 1, MAX_TEXELS);
    let nr = min(r1 - r0 + 1, MAX_TEXELS);
    let sc = max((c1 - c0 + 1 + MAX_TEXELS - 1) / MAX_TEXELS, 1);
    let sr = max((r1 - r0 + 1 + MAX_TEXELS - 1) / MAX_TEXELS, 1);
    var sum = 0.0;
    var weight = 0.0;
    for (var j = 0; j < nr; j++) {
        let row = r0 + j * sr;
        let wv = min(v1, f32(row + sr)) - max(v0, f32(row));
        for (var i = 0; i < nc; i++) {
            let col = c0 + i * sc;
            let wu = min(u1, f32(col + sc)) - max(u0, f32(col));
            let w = max(wu, 0.0) * max(wv, 0.0);
            sum += w * texel_rho(col, row);
            weight += w;
        }
    }
    if weight <= 0.0 {
        return texel_rho(c0, r0);
    }
    return sum / weight;
}

@compute @workgroup_size(64)
fn flux_main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let item = wg.x + wg.y * g.work.z;
    if item >= g.work.x {
        return;
    }
    let tiles = g.work.y;
    let pose = poses[item / tiles];
    let tile = item % tiles;
    let n = g.grid.x;
    let rows_per_tile = (n + tiles - 1u) / tiles;
    let row_begin = tile * rows_per_tile;
    let row_end = min(row_begin + rows_per_tile, n);

    let e = pose.emitter.xyz;
    let ea = pose.emitter_axis.xyz;
    let ra = pose.receiver_axis.xyz;
    let x0 = pose.emitter.w;
    let y0 = pose.emitter_axis.w;
    let dx = pose.receiver_axis.w;
    let dy = pose.origin.z;
    let texel = g.surface.w;

    var sum = 0.0;
    let cells = (row_end - row_begin) * n;
    for (var c = lid; c < cells; c += WORKGROUP) {
        let i = c % n;
        let j = row_begin + c / n;
        let p = vec3<f32>(x0 + (f32(i) + 0.5) * dx, y0 + (f32(j) + 0.5) * dy, 0.0);
        let to_p = p - e;
        let r_e2 = dot(to_p, to_p);
        let r_e = sqrt(r_e2);
        let cos_te = dot(to_p, ea) / r_e;
        if cos_te < g.cones.x || e.z <= 0.0 {
            continue;
        }
        let irradiance = g.optics.z * pow(cos_te, g.cones.z) * (e.z / r_e) / r_e2;
        let incoming = -to_p / r_e;
        let mirror = vec3<f32>(-incoming.x, -incoming.y, incoming.z);
        var diffuse = 0.0;
        var specular = 0.0;
        for (var a = 0u; a < g.grid.y; a++) {
            let ap = pose.apertures[a];
            let to_r = ap.xyz - p;
            let r_r2 = dot(to_r, to_r);
            let r_r = sqrt(r_r2);
            let cos_tr = -dot(to_r, ra) / r_r;
            if cos_tr < g.cones.y || ap.z <= 0.0 {
                continue;
            }
            let geometric = ap.w * g.optics.w * pow(cos_tr, g.cones.w) * cos_tr * (ap.z / r_r) / r_r2;
            diffuse += irradiance * geometric / PI;
            if g.optics.x > 0.0 {
                let cos_a = dot(mirror, to_r / r_r);
                if cos_a > 0.0 {
                    let lobe = g.optics.x * (g.optics.y + 2.0) / TAU * pow(cos_a, g.optics.y);
                    specular += irradiance * geometric * lobe;
                }
            }
        }
        if diffuse > 0.0 {
            // The cell in texel units: columns grow with x, rows grow with −y.
            let u0 = (pose.origin.x + p.x - 0.5 * dx) / texel;
            let u1 = (pose.origin.x + p.x + 0.5 * dx) / texel;
            let v0 = (pose.origin.y - p.y - 0.5 * dy) / texel;
            let v1 = (pose.origin.y - p.y + 0.5 * dy) / texel;
            sum += mean_rho(u0, u1, v0, v1) * diffuse;
        }
        sum += specular;
    }

    sums[lid] = sum;
    workgroupBarrier();
    for (var stride = WORKGROUP / 2u; stride > 0u; stride /= 2u) {
        if lid < stride {
            sums[lid] += sums[lid + stride];
        }
        workgroupBarrier();
    }
    if lid == 0u {
        partial_flux[item] = sums[0] * dx * dy;
    }
}
