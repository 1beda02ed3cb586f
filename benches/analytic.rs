//! The analytic cycle: the report's map (one cycle, the fixed point) and one full
//! initialization of the engine against the analytic rig.

use std::hint::black_box;

use coincide_benches::analytic_init;
use coincide_engine::Geometry;
use criterion::{criterion_group, criterion_main, Criterion};

fn model(c: &mut Criterion) {
    let g = Geometry::table_2_1();
    let b_r = 5f64.to_radians();
    c.bench_function("model/cycle (steps 1 and 2, closed form)", |b| {
        b.iter(|| g.cycle(black_box(290f64.to_radians())))
    });
    c.bench_function("model/fixed_point (to 1e-13 rad)", |b| {
        b.iter(|| g.fixed_point(black_box(b_r)))
    });
    c.bench_function("model/table_2_1 (7 cycles)", |b| {
        b.iter(|| g.iterate(black_box(290f64.to_radians()), b_r, 6))
    });
}

fn engine(c: &mut Criterion) {
    let mut group = c.benchmark_group("engine/analytic_rig");
    for cycles in [1u32, 3] {
        group.bench_function(format!("full init, {cycles} cycles"), |b| {
            b.iter(|| analytic_init(black_box(cycles)))
        });
    }
    group.finish();
}

criterion_group!(benches, model, engine);
criterion_main!(benches);
