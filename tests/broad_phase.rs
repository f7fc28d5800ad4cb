//! The broad phase (docs/broad-phase.md): the tree query against brute
//! force on random worlds, point clouds against single obstacles, bulk
//! replacement and per-handle updates without allocation, the rows a swap
//! of the k closest pairs can move, and the scenario inputs of sets.

mod common;

use common::*;
use nalgebra::Vector3;
use proptest::prelude::{ProptestConfig, any, prop_assert, proptest};
use tandem::collision::perception::{OccupancyGrid, VoxelFilter};
use tandem::collision::{CollisionWorld, DistanceReport, Obstacle, ObstacleShape};
use tandem::control::{ControlStatus, Controller};
use tandem::math::transform_from_xyz_rpy;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

fn at(p: [f64; 3]) -> tandem::Transform {
    transform_from_xyz_rpy(p, [0.0; 3])
}

/// A pair's identity in a report list.
fn key(r: &DistanceReport) -> (usize, tandem::collision::PairTarget, usize) {
    (r.robot_body, r.target, r.element)
}

/// A random world around `base` (m): single shapes of every kind, a point
/// cloud, a box set, a mesh, convex hulls and a wall, `n` obstacles in all.
fn random_world(rng: &mut Rng, base: Vector3<f64>, n: usize, spread: f64) -> Vec<Obstacle> {
    let pick = |rng: &mut Rng| {
        [
            base.x + rng.uniform(-spread, spread),
            base.y + rng.uniform(-spread, spread),
            rng.uniform(0.0, 1.4),
        ]
    };
    let mut out = Vec::new();
    for i in 0..n {
        let p = pick(rng);
        let rpy = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0)];
        let shape = match i % 9 {
            0 | 1 => ObstacleShape::Ball {
                radius: rng.uniform(0.02, 0.15),
            },
            2 => ObstacleShape::Cuboid {
                half_extents: [rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.2)],
            },
            3 => ObstacleShape::Capsule {
                half_height: rng.uniform(0.05, 0.3),
                radius: rng.uniform(0.02, 0.1),
            },
            4 => ObstacleShape::ConvexPolyhedron {
                points: vec![[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.2]],
            },
            5 => ObstacleShape::Spheres {
                radius: rng.uniform(0.01, 0.06),
                centres: (0..rng.uniform(0.0, 60.0) as usize)
                    .map(|_| [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)])
                    .collect(),
            },
            6 => ObstacleShape::Boxes {
                half_extents: [0.03, 0.03, 0.03],
                centres: (0..rng.uniform(1.0, 40.0) as usize)
                    .map(|_| [0, 1, 2].map(|_| (rng.uniform(-6.0, 6.0)).round() * 0.06))
                    .collect(),
            },
            7 => {
                // A bumpy 6 × 6 height field as a mesh.
                let vertices: Vec<[f64; 3]> = (0..36)
                    .map(|k| [(k % 6) as f64 * 0.1, (k / 6) as f64 * 0.1, rng.uniform(-0.05, 0.05)])
                    .collect();
                let mut triangles = Vec::new();
                for j in 0..5u32 {
                    for i in 0..5u32 {
                        let v = j * 6 + i;
                        triangles.push([v, v + 1, v + 7]);
                        triangles.push([v, v + 7, v + 6]);
                    }
                }
                ObstacleShape::TriangleMesh { vertices, triangles }
            }
            _ => ObstacleShape::ConvexHulls {
                hulls: (0..3)
                    .map(|k| {
                        let o = 0.15 * k as f64;
                        vec![
                            [o, 0.0, 0.0],
                            [o + 0.1, 0.0, 0.0],
                            [o, 0.1, 0.0],
                            [o, 0.0, 0.1],
                            [o + 0.1, 0.1, 0.1],
                        ]
                    })
                    .collect(),
            },
        };
        out.push(Obstacle::new(format!("o{i}"), shape, transform_from_xyz_rpy(p, rpy)));
    }
    out[0].velocity = Vector3::new(0.2, -0.1, 0.05);
    out.push(Obstacle::new(
        "wall",
        ObstacleShape::HalfSpace {
            normal: [-1.0, 0.0, 0.0],
        },
        at([base.x + spread + 0.3, 0.0, 0.0]),
    ));
    out
}

/// Compares a world with a cutoff against the brute force of every pair.
fn assert_matches_brute_force(broad: &CollisionWorld, brute: &CollisionWorld, cutoff: f64) -> (usize, usize) {
    assert_eq!(brute.reports().len(), brute.n_pairs(), "brute force reports every pair");
    let within: Vec<&DistanceReport> = brute.reports().iter().filter(|r| r.distance <= cutoff).collect();
    // The same pairs within the cutoff, in the same order, with the same
    // distances, normals, rows and offsets.
    assert_eq!(
        broad.reports().iter().map(key).collect::<Vec<_>>(),
        within.iter().map(|r| key(r)).collect::<Vec<_>>()
    );
    for (b, e) in broad.reports().iter().zip(&within) {
        assert!(
            (b.distance - e.distance).abs() <= 1e-12,
            "{} vs {}",
            b.distance,
            e.distance
        );
        assert!((b.normal - e.normal).norm() <= 1e-12);
        assert!((b.offset - e.offset).abs() <= 1e-12);
        assert!(b.row.iter().zip(&e.row).all(|(x, y)| (x - y).abs() <= 1e-12));
    }
    // The same k closest pairs.
    for k in [1, 3, 8, 16] {
        let (mut a, mut b) = (vec![0; k], vec![0; k]);
        let na = broad.closest_pairs(&mut a);
        let nb = brute.closest_pairs(&mut b);
        let ka: Vec<_> = a[..na].iter().map(|&i| key(&broad.reports()[i])).collect();
        // The brute force's k closest among the pairs within the cutoff.
        let kb: Vec<_> = b[..nb]
            .iter()
            .map(|&i| &brute.reports()[i])
            .filter(|r| r.distance <= cutoff)
            .map(key)
            .collect();
        if kb.len() == nb {
            // The same set (the order differs when one side has at most k
            // reports: those are kept in report order).
            let (mut sa, mut sb) = (ka.clone(), kb.clone());
            sa.sort_by_key(|x| format!("{x:?}"));
            sb.sort_by_key(|x| format!("{x:?}"));
            assert_eq!(sa, sb, "k = {k}");
        } else {
            // Fewer than k pairs within the cutoff: all of them.
            assert_eq!(ka.len(), within.len().min(k));
        }
    }
    // The minimum distance: exact below the cutoff, a lower bound above.
    let (de, db) = (brute.min_distance().unwrap(), broad.min_distance().unwrap());
    assert!(db <= de + 1e-12, "{db} above the true minimum {de}");
    if de <= cutoff {
        assert!((db - de).abs() <= 1e-12);
    }
    (within.len(), brute.reports().len() - within.len())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    /// Random worlds (every obstacle kind, sets of all sizes, a moving
    /// obstacle, a wall), random configurations, random cutoffs, and the
    /// world's motion between updates (poses set, a cloud replaced): the
    /// tree query gives exactly the brute force's pairs within the cutoff,
    /// its k closest pairs and its distances; with the exact minimum on, the
    /// minimum distance is the brute force's at any distance.
    #[test]
    fn the_tree_query_equals_brute_force(seed in any::<u64>(), robot in 0usize..3, n in 1usize..60, cutoff in 0.0f64..1.2, spread in 0.3f64..3.0) {
        let robot = robot_file(["frankie.toml", "omni_panda.toml", "pmm2r.toml"][robot]);
        let mut rng = Rng::new(seed);
        let q = random_q(&robot, &mut rng);
        let kin = kin_at(&robot, &q);
        let base = kin.platform_pose().translation.vector;
        let obstacles = random_world(&mut rng, base, n, spread);
        let mut brute = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
        let mut broad = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
        let mut exact = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
        broad.set_cutoff(cutoff).unwrap();
        exact.set_cutoff(cutoff).unwrap();
        exact.set_exact_min_distance(true);
        let mut kin = kin;
        for round in 0..4 {
            brute.update(&kin).unwrap();
            broad.update(&kin).unwrap();
            exact.update(&kin).unwrap();
            assert_matches_brute_force(&broad, &brute, cutoff);
            let (de, dx) = (brute.min_distance().unwrap(), exact.min_distance().unwrap());
            prop_assert!((de - dx).abs() <= 1e-12, "round {}: exact minimum {} vs {}", round, dx, de);
            // Move a third of the obstacles, replace the first cloud's
            // points, and move the robot a little.
            for w in [&mut brute, &mut broad, &mut exact] {
                let mut r = Rng::new(seed ^ (round as u64 + 1));
                for (i, o) in obstacles.iter().enumerate().filter(|(i, _)| i % 3 == round % 3) {
                    let mut p = o.pose;
                    p.translation.vector += Vector3::new(r.uniform(-0.3, 0.3), r.uniform(-0.3, 0.3), r.uniform(-0.1, 0.1));
                    w.set_pose(w.id(i).unwrap(), p).unwrap();
                }
                if let Some(i) = obstacles.iter().position(|o| matches!(o.shape, ObstacleShape::Spheres { .. })) {
                    let pts: Vec<[f64; 3]> = (0..(r.uniform(0.0, 80.0) as usize))
                        .map(|_| [r.uniform(-0.6, 0.6), r.uniform(-0.6, 0.6), r.uniform(-0.3, 0.3)])
                        .collect();
                    w.set_spheres(w.id(i).unwrap(), 0.04, &pts).unwrap();
                }
            }
            let q2: Vec<f64> = q.iter().map(|v| v + rng.uniform(-0.1, 0.1)).collect();
            kin.update(&q2).unwrap();
        }
    }
}

#[test]
fn the_query_finds_pairs_on_both_sides_of_the_cutoff() {
    // Guards the property test: its worlds do have pairs within and beyond
    // the cutoff, and candidates the narrow phase rejects.
    let robot = robot_file("frankie.toml");
    let mut rng = Rng::new(3);
    let (mut within, mut beyond, mut rejected) = (0, 0, 0);
    for _ in 0..20 {
        let q = random_q(&robot, &mut rng);
        let kin = kin_at(&robot, &q);
        let obstacles = random_world(&mut rng, kin.platform_pose().translation.vector, 40, 1.5);
        let mut brute = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
        let mut broad = CollisionWorld::new(&robot, obstacles).unwrap();
        broad.set_cutoff(0.3).unwrap();
        brute.update(&kin).unwrap();
        broad.update(&kin).unwrap();
        let (a, b) = assert_matches_brute_force(&broad, &brute, 0.3);
        within += a;
        beyond += b;
        rejected += broad.stats().exact_queries - broad.reports().len();
        assert!(broad.stats().exact_queries < brute.stats().exact_queries);
    }
    assert!(
        within > 100 && beyond > 1000 && rejected > 100,
        "{within} {beyond} {rejected}"
    );
}

#[test]
fn a_point_cloud_as_spheres_is_n_single_obstacles() {
    // The same distances, pair by pair, and the same minimum, with and
    // without cutoff, exact minimum or not, in the cloud's frame or moved.
    let robot = robot_file("frankie.toml");
    let mut rng = Rng::new(71);
    for trial in 0..6 {
        let q = random_q(&robot, &mut rng);
        let kin = kin_at(&robot, &q);
        let b = kin.platform_pose().translation.vector;
        let radius = 0.03;
        let centres: Vec<[f64; 3]> = (0..500)
            .map(|_| {
                [
                    b.x + rng.uniform(-1.5, 1.5),
                    b.y + rng.uniform(-1.5, 1.5),
                    rng.uniform(0.0, 1.5),
                ]
            })
            .collect();
        let cloud = vec![Obstacle::new(
            "cloud",
            ObstacleShape::Spheres {
                radius,
                centres: centres.clone(),
            },
            tandem::Transform::identity(),
        )];
        let singles: Vec<Obstacle> = centres
            .iter()
            .enumerate()
            .map(|(i, c)| Obstacle::new(format!("s{i}"), ObstacleShape::Ball { radius }, at(*c)))
            .collect();
        for cutoff in [f64::INFINITY, 0.4, 0.0] {
            let mut a = CollisionWorld::new(&robot, cloud.clone()).unwrap();
            let mut s = CollisionWorld::new(&robot, singles.clone()).unwrap();
            for w in [&mut a, &mut s] {
                w.set_cutoff(cutoff).unwrap();
                w.set_exact_min_distance(trial % 2 == 0);
                w.update(&kin).unwrap();
            }
            assert_eq!(a.n_pairs(), s.n_pairs());
            assert_eq!(a.min_distance(), s.min_distance(), "cutoff {cutoff}");
            let da: Vec<f64> = a.reports().iter().map(|r| r.distance).collect();
            let ds: Vec<f64> = s.reports().iter().map(|r| r.distance).collect();
            assert_eq!(da, ds);
            for (ra, rs) in a.reports().iter().zip(s.reports()) {
                assert_eq!(ra.element, rs.target_index());
                assert_eq!(ra.row, rs.row);
            }
        }
    }
}

/// The obstacle index of a report (tests only).
trait TargetIndex {
    fn target_index(&self) -> usize;
}

impl TargetIndex for DistanceReport {
    fn target_index(&self) -> usize {
        match self.target {
            tandem::collision::PairTarget::Obstacle(i) => i,
            tandem::collision::PairTarget::Body(b) => b,
        }
    }
}

#[test]
fn voxel_down_sampling_with_an_inflated_radius_is_conservative() {
    // Spheres of r + √3·v at the voxel centroids contain the spheres of r
    // at the input points: no robot body is farther from the down-sampled
    // cloud than from the original.
    let robot = robot_file("frankie.toml");
    let mut rng = Rng::new(72);
    let (r, v) = (0.02, 0.08);
    let mut filter = VoxelFilter::new();
    for _ in 0..10 {
        let q = random_q(&robot, &mut rng);
        let kin = kin_at(&robot, &q);
        let b = kin.platform_pose().translation.vector;
        let points: Vec<[f64; 3]> = (0..3000)
            .map(|_| {
                [
                    b.x + rng.uniform(-1.0, 1.0),
                    b.y + rng.uniform(-1.0, 1.0),
                    rng.uniform(0.0, 1.2),
                ]
            })
            .collect();
        let sampled = filter.downsample(&points, v).unwrap().to_vec();
        assert!(sampled.len() < points.len() && !sampled.is_empty());
        let world = |shape: ObstacleShape| {
            let mut w =
                CollisionWorld::new(&robot, vec![Obstacle::new("c", shape, tandem::Transform::identity())]).unwrap();
            w.set_cutoff(0.0).unwrap();
            w.set_exact_min_distance(true);
            w.update(&kin).unwrap();
            w.min_distance().unwrap()
        };
        let original = world(ObstacleShape::Spheres {
            radius: r,
            centres: points,
        });
        let coarse = world(ObstacleShape::Spheres {
            radius: r + 3f64.sqrt() * v,
            centres: sampled,
        });
        assert!(coarse <= original + 1e-12, "{coarse} > {original}");
    }
    // One centroid per voxel, in voxel order, whatever the input order.
    let pts = [
        [0.01, 0.01, 0.01],
        [0.5, 0.0, 0.0],
        [0.03, 0.05, 0.02],
        [-0.01, 0.0, 0.0],
    ];
    let out = filter.downsample(&pts, 0.1).unwrap().to_vec();
    assert_eq!(out.len(), 3);
    assert_eq!(out[0], [-0.01, 0.0, 0.0]);
    assert!((out[1][0] - 0.02).abs() < 1e-15 && (out[1][1] - 0.03).abs() < 1e-15);
    assert_eq!(out[2], [0.5, 0.0, 0.0]);
    assert!(filter.downsample(&pts, 0.0).is_err());
    assert!(filter.downsample(&[[f64::NAN, 0.0, 0.0]], 0.1).is_err());
}

#[test]
fn an_occupancy_grid_is_its_occupied_cells_as_boxes() {
    let mut g = OccupancyGrid::new([-1.0, -1.0, 0.0], 0.1, [20, 20, 10]).unwrap();
    assert_eq!(
        g.mark_points(&[
            [0.05, 0.05, 0.05],
            [0.06, 0.04, 0.01],
            [5.0, 0.0, 0.0],
            [-0.95, -0.95, 0.95]
        ]),
        3
    );
    let ObstacleShape::Boxes { half_extents, centres } = g.to_shape() else {
        panic!("a grid is a box set")
    };
    assert_eq!(half_extents, [0.05; 3]);
    assert_eq!(centres.len(), 2);
    assert!(
        centres
            .iter()
            .any(|c| (c[0] + 0.95).abs() < 1e-12 && (c[2] - 0.95).abs() < 1e-12)
    );
    assert!(
        centres
            .iter()
            .any(|c| (c[0] - 0.05).abs() < 1e-12 && (c[1] - 0.05).abs() < 1e-12)
    );
    assert!(OccupancyGrid::new([0.0; 3], 0.0, [1, 1, 1]).is_err());
    let mut bad = g.clone();
    bad.occupied.pop();
    assert!(bad.validate().is_err());
}

#[test]
fn bulk_replacement_and_per_handle_updates_allocate_nothing_after_the_largest_frame() {
    // A perception loop: each frame a down-sampled point cloud (a random
    // subset of a scan), the occupied cells of a grid, a mesh's triangles
    // and 100 tracked objects (pose and velocity each) are replaced, then
    // the world is updated. After one frame at the largest sizes, no frame
    // allocates, though the set trees are refitted and rebuilt.
    let robot = robot_file("frankie.toml");
    let q = [0.0, 0.0, 0.0, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let kin = kin_at(&robot, &q);
    let mut rng = Rng::new(81);
    let scan: Vec<[f64; 3]> = (0..4000)
        .map(|_| [rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), rng.uniform(0.0, 1.8)])
        .collect();
    // No point within 0.4 m of the robot: the spheres at the voxel
    // centroids and the grid cells stay clear of it (a penetrating pair
    // goes through parry's EPA, which allocates).
    let clear = {
        let mut w = CollisionWorld::new(
            &robot,
            vec![Obstacle::new(
                "scan",
                ObstacleShape::Spheres {
                    radius: 0.4,
                    centres: scan.clone(),
                },
                tandem::Transform::identity(),
            )],
        )
        .unwrap();
        w.set_cutoff(0.0).unwrap();
        w.update(&kin).unwrap();
        let near: std::collections::HashSet<usize> = w.reports().iter().map(|r| r.element).collect();
        scan.iter()
            .enumerate()
            .filter(|(i, _)| !near.contains(i))
            .map(|(_, p)| *p)
            .collect::<Vec<_>>()
    };
    assert!(clear.len() > 3000);
    let scan = clear;
    let vertices: Vec<[f64; 3]> = (0..400)
        .map(|k| [-2.0 + (k % 20) as f64 * 0.2, -2.0 + (k / 20) as f64 * 0.2, 2.0])
        .collect();
    let all_triangles: Vec<[u32; 3]> = (0..19u32)
        .flat_map(|j| (0..19u32).map(move |i| [j * 20 + i, j * 20 + i + 1, j * 20 + i + 21]))
        .collect();
    let mut world = CollisionWorld::new(&robot, vec![]).unwrap();
    world.set_cutoff(0.5).unwrap();
    let cloud = world
        .add(Obstacle::new(
            "cloud",
            ObstacleShape::Spheres {
                radius: 0.05,
                centres: vec![],
            },
            tandem::Transform::identity(),
        ))
        .unwrap();
    let mut grid = OccupancyGrid::new([-3.0, -3.0, 0.0], 0.1, [60, 60, 18]).unwrap();
    let cells = world
        .add(Obstacle::new("grid", grid.to_shape(), tandem::Transform::identity()))
        .unwrap();
    let mesh = world
        .add(Obstacle::new(
            "ceiling",
            ObstacleShape::TriangleMesh {
                vertices: vertices.clone(),
                triangles: vec![],
            },
            tandem::Transform::identity(),
        ))
        .unwrap();
    // The tracked objects stay beyond the cutoff (their narrow phase is the
    // other sets' business here); they move every frame.
    let tracked: Vec<_> = (0..100)
        .map(|i| {
            let o = Obstacle::new(
                format!("t{i}"),
                ObstacleShape::Ball { radius: 0.2 },
                at([5.0 + i as f64 * 0.5, 3.0, 1.0]),
            );
            world.add(o).unwrap()
        })
        .collect();
    let mut filter = VoxelFilter::new();
    let (mut subset, mut centres, mut triangles) = (Vec::new(), Vec::new(), Vec::new());
    let mut frame = |k: usize, largest: bool, world: &mut CollisionWorld, rng: &mut Rng| {
        let keep = if largest { 1.0 } else { rng.uniform(0.2, 1.0) };
        subset.clear();
        subset.extend(scan.iter().filter(|_| rng.uniform(0.0, 1.0) < keep));
        let sampled = filter.downsample(&subset, 0.15).unwrap();
        world.set_spheres(cloud, 0.05, sampled).unwrap();
        grid.occupied.iter_mut().for_each(|c| *c = false);
        grid.mark_points(&subset[..subset.len() / 4]);
        grid.centres_into(&mut centres);
        world.set_boxes(cells, grid.half_extents(), &centres).unwrap();
        triangles.clear();
        triangles.extend(all_triangles.iter().filter(|_| largest || rng.uniform(0.0, 1.0) < keep));
        world.set_mesh(mesh, &vertices, &triangles).unwrap();
        for (i, id) in tracked.iter().enumerate() {
            let s = (k as f64 * 0.01 + i as f64).sin();
            world
                .set_pose(*id, at([5.0 + i as f64 * 0.5, 3.0 + 0.1 * s, 1.0]))
                .unwrap();
            world.set_velocity(*id, Vector3::new(0.0, 0.1 * s, 0.0)).unwrap();
        }
        world.update(&kin).unwrap();
    };
    // Warm-up: the largest frame, then one that shrinks the sets. The first
    // shrink removes leaves from the set trees, and parry's tree keeps the
    // freed nodes in a list that grows then (a few allocations, once).
    frame(0, true, &mut world, &mut rng);
    let reports = world.reports().len();
    let before = allocations();
    frame(1, false, &mut world, &mut rng);
    let first_shrink = allocations() - before;
    assert!(
        first_shrink < 60,
        "{first_shrink} allocations in the first shrinking frame"
    );
    let rebuilds = world.stats().rebuilds;
    let before = allocations();
    for k in 2..=100 {
        frame(k, false, &mut world, &mut rng);
    }
    let allocated = allocations() - before;
    assert_eq!(allocated, 0, "{allocated} allocations in 99 frames");
    assert!(
        world.stats().rebuilds > rebuilds + 50,
        "the set trees were rebuilt: {:?}",
        world.stats()
    );
    assert!(reports > 10, "the sets are near the robot: {reports} reports");
}

#[test]
fn a_swap_of_the_closest_pairs_moves_the_command_no_more_than_the_acceleration_limit() {
    // S4 with 8 rows for up to 22 pairs within d_i and an acceleration
    // limit: the selected pairs change from cycle to cycle, every command
    // is the certified QP solution, and no step of u exceeds a·T.
    let mut s = scenario("s4_cluttered_room_qp.toml");
    let qp = s.controller.qp_mut().unwrap();
    qp.acceleration_max = Some(tandem::problem::Gain::Scalar(2.0));
    qp.obstacle_dampers.as_mut().unwrap().max_rows = Some(8);
    let mut c = s.qp_controller().unwrap();
    let a = c.settings().acceleration.clone().unwrap();
    let dt = s.simulation.dt;
    let (mut q, mut next) = (s.q0.clone(), s.q0.clone());
    let (mut u_prev, mut selected) = (vec![0.0; s.robot.n_u()], Vec::new());
    let (mut swaps, mut crowded, mut worst) = (0, 0, 0.0f64);
    let mut order = vec![0; 8];
    for k in 0..2000 {
        let cmd = c.step(&q, &s.reference.sample(k as f64 * dt)).unwrap();
        assert_eq!(cmd.status, ControlStatus::Solved, "step {k}");
        let u = cmd.u.clone();
        for i in 0..u.len() {
            let step = (u[i] - u_prev[i]).abs();
            assert!(
                step <= a.max[i] * a.period * (1.0 + 1e-9) + 1e-12,
                "step {k}: |Δu_{i}| = {step}"
            );
            worst = worst.max(step / (a.max[i] * a.period));
        }
        let n = c.world().closest_pairs(&mut order);
        let now: Vec<_> = order[..n].iter().map(|&i| key(&c.world().reports()[i])).collect();
        let within = c.world().reports().iter().filter(|r| r.distance < 0.25).count();
        if within > 8 {
            crowded += 1;
            swaps += usize::from(now != selected);
        }
        selected = now;
        u_prev = u;
        s.robot.integrate(&q, &u_prev, dt, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    eprintln!("{swaps} swaps in {crowded} cycles with more pairs than rows within d_i; largest step {worst:.3} a·T");
    assert!(
        swaps > 50,
        "only {swaps} cycles changed the selection while more pairs than rows were near"
    );
    assert!(worst > 0.5, "the limit binds at times: {worst}");
}

#[test]
fn the_cluttered_room_cloud_is_the_seeded_synthetic_one() {
    let file = std::fs::read_to_string(problems_dir().join("../data/cluttered_room.xyz")).unwrap();
    let lines: Vec<&str> = file.lines().filter(|l| !l.starts_with('#')).collect();
    let cloud = tandem::benchmark::cluttered_room(7);
    assert_eq!(lines.len(), cloud.len());
    for (l, p) in lines.iter().zip(&cloud) {
        assert_eq!(*l, format!("{:.3} {:.3} {:.3}", p[0], p[1], p[2]));
    }
    let s = scenario("s4_cluttered_room_qp.toml");
    let n_bodies = CollisionWorld::new(&s.robot, vec![]).unwrap().bodies().len();
    let world = CollisionWorld::new(&s.robot, s.obstacles.clone()).unwrap();
    assert_eq!(world.n_pairs(), 3052 * n_bodies + 3);
}

#[test]
fn scenario_files_take_point_clouds_grids_and_meshes() {
    let base = std::fs::read_to_string(problems_dir().join("../g2_obstacle.toml")).unwrap();
    let head = &base[..base.find("[[obstacles]]").unwrap()];
    let load = |obstacles: &str| {
        tandem::problem::Scenario::from_toml_str(
            &format!("{head}{obstacles}"),
            &problems_dir().join(".."),
            std::path::Path::new("<test>"),
            "test",
        )
    };
    let s = load("[[obstacles]]\nshape = \"spheres\"\nradius = 0.05\npoints = [[1.0, 0.0, 0.0], [1.02, 0.0, 0.0], [2.0, 0.0, 0.0]]\nvoxel = 0.1\n").unwrap();
    assert_eq!(s.obstacles[0].shape.n_elements(), 2);
    let s =
        load("[[obstacles]]\nshape = \"spheres\"\nradius = 0.05\npoints_file = \"data/cluttered_room.xyz\"\n").unwrap();
    assert_eq!(s.obstacles[0].shape.n_elements(), 5248);
    let s = load("[[obstacles]]\nshape = \"grid\"\ncell = 0.5\npoints = [[0.1, 0.1, 0.1], [0.2, 0.3, 0.4], [1.1, 0.1, 0.1]]\nxyz = [1.0, 1.0, 0.0]\n").unwrap();
    let ObstacleShape::Boxes { half_extents, centres } = &s.obstacles[0].shape else {
        panic!("a grid is a box set")
    };
    assert_eq!(
        (*half_extents, centres.clone()),
        ([0.25; 3], vec![[0.25, 0.25, 0.25], [1.25, 0.25, 0.25]])
    );
    let s = load("[[obstacles]]\nshape = \"mesh\"\npoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\ntriangles = [[0, 1, 2]]\nxyz = [1.0, 1.0, 0.0]\n").unwrap();
    assert_eq!(s.obstacles[0].shape.n_elements(), 1);
    for (bad, key) in [
        ("shape = \"spheres\"\nradius = 0.05\n", "points"),
        (
            "shape = \"spheres\"\nradius = 0.05\npoints = [[0.0, 0.0, 0.0]]\npoints_file = \"x.xyz\"\n",
            "points_file",
        ),
        (
            "shape = \"spheres\"\nradius = 0.05\npoints_file = \"missing.xyz\"\n",
            "points_file",
        ),
        ("shape = \"spheres\"\npoints = [[0.0, 0.0, 0.0]]\n", "radius"),
        (
            "shape = \"spheres\"\nradius = 0.05\npoints = [[0.0, 0.0, 0.0]]\nvoxel = -1.0\n",
            "voxel",
        ),
        ("shape = \"grid\"\npoints = [[0.0, 0.0, 0.0]]\n", "cell"),
        (
            "shape = \"mesh\"\npoints = [[0.0, 0.0, 0.0]]\ntriangles = [[0, 1, 2]]\n",
            "triangles",
        ),
        ("shape = \"ball\"\nradius = 0.1\nvoxel = 0.1\n", "voxel"),
    ] {
        let e = load(&format!("[[obstacles]]\n{bad}")).unwrap_err().to_string();
        assert!(e.contains(key), "{bad}: {e}");
    }
}

#[test]
fn sets_replace_their_elements_through_their_handle_only() {
    let robot = robot_file("pmm2r.toml");
    let mut w = CollisionWorld::new(&robot, vec![]).unwrap();
    let ball = w
        .add(Obstacle::new(
            "ball",
            ObstacleShape::Ball { radius: 0.1 },
            at([1.0, 0.0, 0.0]),
        ))
        .unwrap();
    let cloud = w
        .add(Obstacle::new(
            "cloud",
            ObstacleShape::Spheres {
                radius: 0.1,
                centres: vec![[1.0, 1.0, 0.0]],
            },
            tandem::Transform::identity(),
        ))
        .unwrap();
    assert!(w.set_spheres(ball, 0.1, &[[0.0; 3]]).is_err());
    assert!(w.set_boxes(cloud, [0.1; 3], &[[0.0; 3]]).is_err());
    assert!(w.set_spheres(cloud, -0.1, &[[0.0; 3]]).is_err());
    assert!(w.set_spheres(cloud, 0.1, &[[f64::NAN, 0.0, 0.0]]).is_err());
    assert_eq!(
        w.obstacle(cloud).unwrap().shape.n_elements(),
        1,
        "a refused replacement changes nothing"
    );
    w.set_spheres(cloud, 0.1, &[]).unwrap();
    let kin = kin_at(&robot, &[0.0, 0.0, 0.0, 0.3, 0.2]);
    w.update(&kin).unwrap();
    assert!(
        w.reports()
            .iter()
            .all(|r| r.target == tandem::collision::PairTarget::Obstacle(0))
    );
    // A shape replaced by another kind keeps its handle.
    w.set_shape(
        ball,
        ObstacleShape::Boxes {
            half_extents: [0.05; 3],
            centres: vec![[1.0, 0.0, 0.0], [1.2, 0.0, 0.0]],
        },
    )
    .unwrap();
    w.update(&kin).unwrap();
    assert_eq!(
        w.reports()
            .iter()
            .filter(|r| r.target == tandem::collision::PairTarget::Obstacle(0))
            .count(),
        2 * w.bodies().len()
    );
}
