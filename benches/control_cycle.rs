//! One full control cycle (kinematics, distances, assembly, solve) of the QP
//! and of the pseudo-inverse law, for pmm2r and frankie with 0, 5, 10 and 20
//! obstacles. Run with `cargo bench --bench control_cycle`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tandem::MobileManipulator;
use tandem::benchmark::cycle_bench;
use tandem::control::Controller;

fn robot(name: &str) -> MobileManipulator {
    MobileManipulator::from_file(format!("{}/problems/robots/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn control_cycle(c: &mut Criterion) {
    for name in ["pmm2r", "frankie"] {
        let r = robot(name);
        for n in [0usize, 5, 10, 20] {
            let mut b = cycle_bench(&r, n, 64, 42).unwrap();
            let mut k = 0;
            c.bench_function(&format!("{name}/pinv/{n}_obstacles"), |bench| {
                bench.iter(|| {
                    k = (k + 1) % b.states.len();
                    black_box(b.pinv.control(black_box(&b.states[k]), 0.0).unwrap().u[0])
                })
            });
            c.bench_function(&format!("{name}/qp/{n}_obstacles"), |bench| {
                bench.iter(|| {
                    k = (k + 1) % b.states.len();
                    black_box(b.qp.control(black_box(&b.states[k]), 0.0).unwrap().u[0])
                })
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2));
    targets = control_cycle
}
criterion_main!(benches);
