//! The collision module: signed distances, witness points and normals against
//! closed forms; the distance-rate row nᵀJ̄_pt against finite differences.

mod common;

use common::*;
use nalgebra::Vector3;
use tandem::collision::{CollisionWorld, Obstacle, ObstacleShape, PairTarget};
use tandem::math::transform_from_xyz_rpy;
use tandem::{Body, CollisionGeometry, Kinematics, PlatformShape};

fn at(x: f64, y: f64, z: f64) -> tandem::Transform {
    transform_from_xyz_rpy([x, y, z], [0.0, 0.0, 0.0])
}

fn pmm2r_with(platform: Option<PlatformShape>, link_radius: f64) -> tandem::MobileManipulator {
    robot_file("pmm2r.toml")
        .with_collision(CollisionGeometry {
            platform,
            link_radii: vec![link_radius; 3],
            self_pairs: vec![],
        })
        .unwrap()
}

#[test]
fn platform_cylinder_against_obstacle_cylinder_is_the_planar_disc_distance() {
    let robot = pmm2r_with(
        Some(PlatformShape::Cylinder {
            radius: 0.25,
            half_height: 0.2,
            center: Vector3::zeros(),
        }),
        0.0,
    );
    let obs = Obstacle::new(
        "disc",
        ObstacleShape::Cylinder {
            half_height: 1.0,
            radius: 0.1,
        },
        at(1.5, -0.25, 0.0),
    );
    let mut world = CollisionWorld::new(&robot, vec![obs]).unwrap();
    let mut rng = Rng::new(51);
    for _ in 0..20 {
        let q = random_q(&robot, &mut rng);
        let kin = kin_at(&robot, &q);
        world.update(&kin).unwrap();
        let r = world
            .reports()
            .iter()
            .find(|r| world.bodies()[r.robot_body].body == Body::Platform)
            .unwrap();
        let c = Vector3::new(1.5, -0.25, 0.0);
        let o = Vector3::new(q[0], q[1], 0.0);
        let expected = (o - c).norm() - 0.1 - 0.25;
        assert!((r.distance - expected).abs() < 1e-9, "{} vs {expected}", r.distance);
        let n = (o - c).normalize();
        assert!((r.normal - n).norm() < 1e-6, "normal from obstacle to robot");
        if r.distance > 0.0 {
            assert!((r.point_robot - r.point_other - n * r.distance).norm() < 1e-6);
        }
    }
}

#[test]
fn segment_against_ball_follows_the_clamped_projection() {
    let robot = pmm2r_with(None, 0.0);
    let mut rng = Rng::new(52);
    for _ in 0..30 {
        let c = Vector3::new(rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), 0.0);
        let obs = Obstacle::new("ball", ObstacleShape::Ball { radius: 0.1 }, at(c.x, c.y, c.z));
        let mut world = CollisionWorld::new(&robot, vec![obs]).unwrap();
        let q = random_q(&robot, &mut rng);
        let kin = kin_at(&robot, &q);
        world.update(&kin).unwrap();
        // Body link2: segment [O_2, p_E].
        let a = kin.link_frame(2).unwrap().translation.vector;
        let b = kin.ee_pose().translation.vector;
        let s = ((c - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
        let p = a + (b - a) * s;
        let expected = (p - c).norm() - 0.1;
        let r = world
            .reports()
            .iter()
            .find(|r| world.bodies()[r.robot_body].body == Body::Link(2))
            .unwrap();
        assert!((r.distance - expected).abs() < 1e-9, "{} vs {expected}", r.distance);
        assert!((r.point_robot - p).norm() < 1e-6);
        assert!((r.normal - (p - c).normalize()).norm() < 1e-6);
    }
}

#[test]
fn box_against_ball_and_penetration_sign() {
    let robot = pmm2r_with(
        Some(PlatformShape::Box {
            half_extents: Vector3::new(0.3, 0.2, 0.1),
            center: Vector3::zeros(),
        }),
        0.0,
    );
    let mut rng = Rng::new(53);
    for _ in 0..30 {
        let c = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 0.5));
        let obs = Obstacle::new("ball", ObstacleShape::Ball { radius: 0.05 }, at(c.x, c.y, c.z));
        let mut world = CollisionWorld::new(&robot, vec![obs]).unwrap();
        let kin = kin_at(&robot, &[0.0, 0.0, 0.0, 0.3, 0.2]);
        world.update(&kin).unwrap();
        let h = Vector3::new(0.3, 0.2, 0.1);
        let clamped = Vector3::new(c.x.clamp(-h.x, h.x), c.y.clamp(-h.y, h.y), c.z.clamp(-h.z, h.z));
        let outside = (c - clamped).norm();
        let expected = if outside > 0.0 {
            outside - 0.05
        } else {
            // inside: minus the distance to the nearest face, minus the radius
            -(h - c.abs()).min() - 0.05
        };
        let r = world
            .reports()
            .iter()
            .find(|r| world.bodies()[r.robot_body].body == Body::Platform)
            .unwrap();
        assert!(
            (r.distance - expected).abs() < 1e-6,
            "c = {c}: {} vs {expected}",
            r.distance
        );
    }
}

/// Robots with a box platform and capsule links: every pair with a ball,
/// box or capsule obstacle is a polytope/segment pair, for which parry's GJK
/// converges exactly.
fn boxed(robot: tandem::MobileManipulator) -> tandem::MobileManipulator {
    let n = robot.arm().dof();
    robot
        .with_collision(CollisionGeometry {
            platform: Some(PlatformShape::Box {
                half_extents: Vector3::new(0.3, 0.25, 0.15),
                center: Vector3::new(0.0, 0.0, 0.15),
            }),
            link_radii: vec![0.04; n + 1],
            self_pairs: vec![],
        })
        .unwrap()
}

/// Places each obstacle of `world` at time t: `obstacles[k]` (the k-th
/// obstacle of the world as it was added: its pose at t = 0 and its constant
/// velocity) moved to `pose_at(t)`.
fn place_at(world: &mut CollisionWorld, obstacles: &[Obstacle], t: f64) {
    assert_eq!(world.n_obstacles(), obstacles.len());
    for (k, o) in obstacles.iter().enumerate() {
        world.set_pose(world.id(k).unwrap(), o.pose_at(t)).unwrap();
    }
}

fn rate_check(robots: Vec<tandem::MobileManipulator>, shapes: &[ObstacleShape], tol: f64) -> usize {
    let mut checked = 0;
    for robot in robots {
        let mut rng = Rng::new(54);
        for _ in 0..20 {
            let obstacles: Vec<Obstacle> = shapes
                .iter()
                .enumerate()
                .map(|(i, shape)| {
                    let pose = transform_from_xyz_rpy(
                        [rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), rng.uniform(0.0, 1.0)],
                        [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3.0, 3.0)],
                    );
                    let mut o = Obstacle::new(format!("o{i}"), shape.clone(), pose);
                    o.velocity = Vector3::new(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0);
                    o
                })
                .collect();
            let mut world = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
            let q = random_q(&robot, &mut rng);
            let u = random_eta_u(&robot, &mut rng);
            let t = rng.uniform(0.0, 2.0);
            let mut kin = Kinematics::new(&robot);
            kin.update(&q).unwrap();
            place_at(&mut world, &obstacles, t);
            world.update(&kin).unwrap();
            let reports = world.reports().to_vec();
            let mut plus = world.clone();
            kin.update(&step(&robot, &q, &u, H)).unwrap();
            place_at(&mut plus, &obstacles, t + H);
            plus.update(&kin).unwrap();
            let mut minus = world.clone();
            kin.update(&step(&robot, &q, &u, -H)).unwrap();
            place_at(&mut minus, &obstacles, t - H);
            minus.update(&kin).unwrap();
            for (k, r) in reports.iter().enumerate() {
                if r.distance < 0.02 || r.distance > 50.0 {
                    continue; // near contact the witness point may switch features
                }
                let fd = (plus.reports()[k].distance - minus.reports()[k].distance) / (2.0 * H);
                let analytic: f64 = r.row.iter().zip(&u).map(|(a, b)| a * b).sum::<f64>() + r.offset;
                assert!(
                    (fd - analytic).abs() < tol * fd.abs().max(1.0),
                    "{} pair {k}: ḋ FD {fd} vs {analytic}",
                    robot.name()
                );
                checked += 1;
            }
        }
    }
    checked
}

#[test]
fn distance_rate_row_matches_finite_differences() {
    let robots = ["pmm2r.toml", "frankie.toml", "omni_panda.toml", "car_panda.toml"].map(|f| boxed(robot_file(f)));
    let shapes = [
        ObstacleShape::Ball { radius: 0.1 },
        ObstacleShape::Cuboid {
            half_extents: [0.1, 0.2, 0.3],
        },
        ObstacleShape::Capsule {
            half_height: 0.3,
            radius: 0.1,
        },
    ];
    let checked = rate_check(robots.to_vec(), &shapes, 1e-6);
    assert!(checked > 200, "only {checked} pairs checked");
}

/// Curved non-strictly-convex shapes (cylinders) go through GJK, which stops
/// when the distance bounds agree to √(10ε) ≈ 5e-8 relative; the witness
/// normal is then only accurate to about √ of that gap over the curvature
/// radius, ≈ 1e-3. The distance itself is exact to ~1e-8 (FD of d is smooth),
/// so the rate row carries that relative error.
#[test]
fn distance_rate_row_with_cylinders_is_accurate_to_gjk_tolerance() {
    let robots = ["pmm2r.toml", "frankie.toml"].map(robot_file);
    let shapes = [
        ObstacleShape::Cylinder {
            half_height: 0.5,
            radius: 0.15,
        },
        ObstacleShape::Cuboid {
            half_extents: [0.1, 0.2, 0.3],
        },
    ];
    let checked = rate_check(robots.to_vec(), &shapes, 5e-3);
    assert!(checked > 100, "only {checked} pairs checked");
}

#[test]
fn self_collision_pair_rate_matches_finite_differences() {
    let base = boxed(robot_file("frankie.toml"));
    let mut geo = base.collision().clone();
    geo.self_pairs = vec![(Body::Link(7), Body::Platform), (Body::Link(6), Body::Link(1))];
    let robot = base.with_collision(geo).unwrap();
    let mut world = CollisionWorld::new(&robot, vec![]).unwrap();
    assert_eq!(world.n_pairs(), 2);
    let mut rng = Rng::new(55);
    let mut kin = Kinematics::new(&robot);
    for _ in 0..20 {
        let q = random_q(&robot, &mut rng);
        let u = random_eta_u(&robot, &mut rng);
        kin.update(&q).unwrap();
        world.update(&kin).unwrap();
        let reports = world.reports().to_vec();
        let d = |world: &mut CollisionWorld, kin: &mut Kinematics, s: f64| {
            kin.update(&step(&robot, &q, &u, s)).unwrap();
            world.update(kin).unwrap();
            world.reports().iter().map(|r| r.distance).collect::<Vec<_>>()
        };
        let (p, m) = (d(&mut world, &mut kin, H), d(&mut world, &mut kin, -H));
        for (k, r) in reports.iter().enumerate() {
            if r.distance < 0.02 {
                continue;
            }
            let fd = (p[k] - m[k]) / (2.0 * H);
            let analytic: f64 = r.row.iter().zip(&u).map(|(a, b)| a * b).sum();
            assert!((fd - analytic).abs() < 1e-5, "self pair {k}: {fd} vs {analytic}");
        }
    }
}

#[test]
fn bad_obstacles_are_rejected() {
    let robot = robot_file("pmm2r.toml");
    for shape in [
        ObstacleShape::Ball { radius: -0.1 },
        ObstacleShape::Cylinder {
            half_height: 0.0,
            radius: 0.1,
        },
        ObstacleShape::Cuboid {
            half_extents: [0.1, f64::NAN, 0.1],
        },
        ObstacleShape::HalfSpace {
            normal: [0.0, 0.0, 0.0],
        },
        ObstacleShape::ConvexPolyhedron {
            points: vec![[0.0; 3]; 3],
        },
    ] {
        let err =
            CollisionWorld::new(&robot, vec![Obstacle::new("bad", shape.clone(), at(0.0, 0.0, 0.0))]).unwrap_err();
        assert!(err.to_string().contains("bad"), "{shape:?}: {err}");
    }
}

#[test]
fn half_space_and_polyhedron_distances() {
    let robot = pmm2r_with(
        Some(PlatformShape::Cylinder {
            radius: 0.25,
            half_height: 0.1,
            center: Vector3::new(0.0, 0.0, 0.1),
        }),
        0.0,
    );
    // Wall x ≥ 2 (solid side x ≥ 2, outward normal −x) as a half-space.
    let wall = Obstacle::new(
        "wall",
        ObstacleShape::HalfSpace {
            normal: [-1.0, 0.0, 0.0],
        },
        at(2.0, 0.0, 0.0),
    );
    let tetra = Obstacle::new(
        "tetra",
        ObstacleShape::ConvexPolyhedron {
            points: vec![[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.2]],
        },
        at(0.0, -1.0, 0.0),
    );
    let mut world = CollisionWorld::new(&robot, vec![wall, tetra]).unwrap();
    let kin = kin_at(&robot, &[0.5, 0.0, 0.0, 0.0, 0.0]);
    world.update(&kin).unwrap();
    let platform = |o: usize| {
        world
            .reports()
            .iter()
            .find(|r| world.bodies()[r.robot_body].body == Body::Platform && r.target == PairTarget::Obstacle(o))
            .unwrap()
            .clone()
    };
    let w = platform(0);
    assert!((w.distance - (2.0 - 0.5 - 0.25)).abs() < 1e-9 && (w.normal + Vector3::x()).norm() < 1e-9);
    // The tetrahedron's feature nearest to the platform cylinder (axis through
    // (0.5, 0), z ∈ [0, 0.2]) is its bottom edge (0.2, −1, 0)–(0, −0.8, 0): the
    // distance is that of the axis point (0.5, 0, 0) to the edge, minus R_p.
    let (a, b, p): (Vector3<f64>, Vector3<f64>, Vector3<f64>) = (
        Vector3::new(0.2, -1.0, 0.0),
        Vector3::new(0.0, -0.8, 0.0),
        Vector3::new(0.5, 0.0, 0.0),
    );
    let s = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
    let expected = (p - (a + (b - a) * s)).norm() - 0.25;
    assert!(
        (platform(1).distance - expected).abs() < 1e-6,
        "{} vs {expected}",
        platform(1).distance
    );
}

#[test]
fn the_reports_are_the_exact_pairs_within_the_cutoff() {
    // Random obstacle fields (every shape kind, a moving one, a wall) around
    // random configurations: with a cutoff, the reports are exactly those
    // of a world without cutoff (distance, normal, row, offset) whose
    // distance is at most the cutoff, in the same order; the minimum
    // distance is exact below the cutoff and a lower bound above it.
    let cutoff = 0.3;
    let mut rng = Rng::new(57);
    let (mut near, mut far) = (0, 0);
    for file in ["frankie.toml", "omni_panda.toml", "pmm2r.toml"] {
        let robot = boxed(robot_file(file));
        for _ in 0..10 {
            let q = random_q(&robot, &mut rng);
            let kin = kin_at(&robot, &q);
            let base = kin.body_frame(Body::Platform).unwrap().translation.vector;
            let mut obstacles: Vec<Obstacle> = (0..12)
                .map(|i| {
                    let shape = match i % 4 {
                        0 => ObstacleShape::Ball { radius: 0.1 },
                        1 => ObstacleShape::Cuboid {
                            half_extents: [0.1, 0.2, 0.05],
                        },
                        2 => ObstacleShape::Capsule {
                            half_height: 0.2,
                            radius: 0.05,
                        },
                        _ => ObstacleShape::ConvexPolyhedron {
                            points: vec![[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.2]],
                        },
                    };
                    let p = [
                        base.x + rng.uniform(-1.5, 1.5),
                        base.y + rng.uniform(-1.5, 1.5),
                        rng.uniform(0.0, 1.2),
                    ];
                    let rpy = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0)];
                    Obstacle::new(format!("o{i}"), shape, transform_from_xyz_rpy(p, rpy))
                })
                .collect();
            obstacles[0].velocity = Vector3::new(0.2, -0.1, 0.0);
            obstacles.push(Obstacle::new(
                "wall",
                ObstacleShape::HalfSpace {
                    normal: [-1.0, 0.0, 0.0],
                },
                at(base.x + 2.5, 0.0, 0.0),
            ));
            let mut exact = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
            let mut broad = CollisionWorld::new(&robot, obstacles.clone()).unwrap();
            broad.set_cutoff(cutoff).unwrap();
            place_at(&mut exact, &obstacles, 0.7);
            place_at(&mut broad, &obstacles, 0.7);
            exact.update(&kin).unwrap();
            broad.update(&kin).unwrap();
            assert_eq!(exact.reports().len(), exact.n_pairs());
            let within: Vec<_> = exact.reports().iter().filter(|r| r.distance <= cutoff).collect();
            far += exact.reports().len() - within.len();
            near += within.len();
            assert_eq!(within.len(), broad.reports().len());
            for (e, b) in within.iter().zip(broad.reports()) {
                assert_eq!((b.robot_body, b.target, b.element), (e.robot_body, e.target, e.element));
                assert_eq!(b.distance, e.distance);
                assert_eq!(b.normal, e.normal);
                assert_eq!(b.offset, e.offset);
                assert_eq!(b.row, e.row);
            }
            let (de, db) = (exact.min_distance().unwrap(), broad.min_distance().unwrap());
            assert!(db <= de + 1e-12);
            if de <= cutoff {
                assert_eq!(db, de);
            }
        }
    }
    assert!(far > 100 && near > 10, "{far} {near}");
    let mut w = CollisionWorld::new(&robot_file("pmm2r.toml"), vec![]).unwrap();
    assert!(w.set_cutoff(-0.1).is_err() && w.set_cutoff(f64::NAN).is_err());
}
