//! Per-cycle kinematics timings: FK + J̄ for Frankie, and w + ∇w.
//!
//! Run with `cargo bench --bench kinematics`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tandem::{Kinematics, Measure, MobileManipulator, TaskRows};

fn robot(name: &str) -> MobileManipulator {
    MobileManipulator::from_file(format!("{}/problems/robots/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn kinematics(c: &mut Criterion) {
    let frankie = robot("frankie.toml");
    let ready = [0.3, -0.2, 0.4, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let mut kin = Kinematics::new(&frankie);
    let mut q = ready;
    c.bench_function("frankie/fk+jacobian", |b| {
        b.iter(|| {
            q[3] += 1e-9; // defeat caching of identical inputs
            kin.update(black_box(&q)).unwrap();
            black_box(kin.jacobian()[(0, 0)])
        })
    });
    kin.update(&ready).unwrap();
    let mut grad = vec![0.0; frankie.nq()];
    for (rows, label) in [(TaskRows::Pose, "pose"), (TaskRows::Position, "position")] {
        c.bench_function(&format!("frankie/w+grad_w/{label}"), |b| {
            b.iter(|| {
                black_box(
                    kin.manipulability_gradient_into(Measure::Whole, rows, black_box(&mut grad))
                        .unwrap(),
                )
            })
        });
    }
    c.bench_function("frankie/fk+jacobian+w+grad_w/pose", |b| {
        b.iter(|| {
            kin.update(black_box(&ready)).unwrap();
            black_box(
                kin.manipulability_gradient_into(Measure::Whole, TaskRows::Pose, &mut grad)
                    .unwrap(),
            )
        })
    });
    let pmm = robot("pmm2r.toml");
    let mut kin = Kinematics::new(&pmm);
    let q = [0.0, 0.0, 0.0, 0.785, 1.571];
    let mut grad = vec![0.0; pmm.nq()];
    c.bench_function("pmm2r/fk+jacobian+w+grad_w", |b| {
        b.iter(|| {
            kin.update(black_box(&q)).unwrap();
            black_box(
                kin.manipulability_gradient_into(Measure::Whole, TaskRows::PlanarPosition, &mut grad)
                    .unwrap(),
            )
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
