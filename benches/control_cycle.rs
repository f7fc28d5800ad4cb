//! One full control cycle (kinematics, distances, assembly, solve) of the
//! pseudo-inverse law, of the QP (active-set backend, certificate included),
//! and of the QP with the Clarabel backend (`qp_every_cycle`), for
//! pmm2r and frankie with 0, 5, 10 and 20 obstacles, on the tracking state
//! set; Frankie with 10 obstacles also on the saturated and loop sets (see
//! `tandem::benchmark`; the loop set's states are replayed in order with
//! their times). The broad-phase group: Frankie's QP cycle, its world's
//! update and the broad phase alone with 10, 100, 1000 and 10 000
//! obstacles (the obstacles beyond the first 10 spread away from the
//! robot at constant density), and the QP cycle with 100 obstacles moved
//! before every cycle. Run with `cargo bench --bench control_cycle`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tandem::MobileManipulator;
use tandem::benchmark::{StateSet, cycle_bench};
use tandem::control::Controller;

fn robot(name: &str) -> MobileManipulator {
    MobileManipulator::from_file(format!("{}/problems/robots/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn control_cycle(c: &mut Criterion) {
    let mut cases = vec![];
    for name in ["pmm2r", "frankie"] {
        for n in [0usize, 5, 10, 20] {
            cases.push((name, n, StateSet::Tracking));
        }
    }
    cases.push(("frankie", 10, StateSet::Saturated));
    cases.push(("frankie", 10, StateSet::Loop));
    cases.push(("frankie", 2, StateSet::BoxFace));
    for (name, n, set) in cases {
        let r = robot(name);
        let n_states = if set.is_loop() { 400 } else { 64 };
        let mut b = cycle_bench(&r, n, n_states, 42, set).unwrap();
        let suffix = match set {
            StateSet::Tracking => format!("{n}_obstacles"),
            _ => format!("{n}_obstacles_{}", set.name()),
        };
        let mut k = 0;
        c.bench_function(&format!("{name}/pinv/{suffix}"), |bench| {
            bench.iter(|| {
                k = (k + 1) % b.states.len();
                black_box(b.pinv.control(black_box(&b.states[k]), &b.targets[k]).unwrap().u[0])
            })
        });
        c.bench_function(&format!("{name}/qp/{suffix}"), |bench| {
            bench.iter(|| {
                k = (k + 1) % b.states.len();
                black_box(b.qp.control(black_box(&b.states[k]), &b.targets[k]).unwrap().u[0])
            })
        });
        c.bench_function(&format!("{name}/qp_every_cycle/{suffix}"), |bench| {
            bench.iter(|| {
                k = (k + 1) % b.states.len();
                black_box(
                    b.qp_every_cycle
                        .control(black_box(&b.states[k]), &b.targets[k])
                        .unwrap()
                        .u[0],
                )
            })
        });
    }
}

fn broad_phase(c: &mut Criterion) {
    let r = robot("frankie");
    for n in [10usize, 100, 1000, 10_000] {
        let mut b = cycle_bench(&r, n, 64, 42, StateSet::Tracking).unwrap();
        let mut kin = tandem::Kinematics::new(&r);
        let mut k = 0;
        c.bench_function(&format!("frankie/broad_phase/qp/{n}_obstacles"), |bench| {
            bench.iter(|| {
                k = (k + 1) % b.states.len();
                black_box(b.qp.control(black_box(&b.states[k]), &b.targets[k]).unwrap().u[0])
            })
        });
        c.bench_function(&format!("frankie/broad_phase/world_update/{n}_obstacles"), |bench| {
            bench.iter(|| {
                k = (k + 1) % b.states.len();
                kin.update(&b.states[k]).unwrap();
                b.qp.world_mut().update(black_box(&kin)).unwrap();
            })
        });
        c.bench_function(&format!("frankie/broad_phase/broad_only/{n}_obstacles"), |bench| {
            bench.iter(|| {
                k = (k + 1) % b.states.len();
                kin.update(&b.states[k]).unwrap();
                black_box(b.qp.world_mut().broad_phase(black_box(&kin)))
            })
        });
        if n == 100 {
            let mut cycle = 0;
            c.bench_function("frankie/broad_phase/qp_moving/100_obstacles", |bench| {
                bench.iter(|| {
                    cycle += 1;
                    k = (k + 1) % b.states.len();
                    let (offset, velocity) = tandem::benchmark::motion(cycle);
                    tandem::benchmark::move_world(b.qp.world_mut(), &b.obstacle_poses, offset, velocity).unwrap();
                    black_box(b.qp.control(black_box(&b.states[k]), &b.targets[k]).unwrap().u[0])
                })
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2));
    targets = control_cycle, broad_phase
}
criterion_main!(benches);
