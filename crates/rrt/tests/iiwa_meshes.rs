//! Planning on the built-in iiwa's default (fitted) collision geometry: random problems in the
//! paper's scene (its two spheres anywhere on their segments) whose
//! start and goal are clear on the meshes are all accepted and solved, and no path comes within
//! the margins on the convex hulls of the meshes (what PyBullet collides with) when re-checked
//! every 0.01 rad.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use veer_collision::veer_kinematics::nalgebra::Point3;
use veer_collision::{ArmChecker, CheckerConfig, ModelGeometry, ModelOptions, Scratch, Sphere};
use veer_kinematics::Robot;
use veer_rrt::{
    ClearanceMotionValidator, JointSpace, PlannerConfig, RrtConnect, ShortcutConfig,
    StateValidityChecker, resample, shortcut,
};

struct Validity {
    checker: ArmChecker,
    spheres: Vec<Sphere>,
    scratch: Scratch,
}

impl StateValidityChecker for Validity {
    fn is_valid(&mut self, q: &[f64]) -> bool {
        self.checker
            .is_valid(q, &self.spheres, &mut self.scratch)
            .unwrap_or(false)
    }
    fn clearance(&mut self, q: &[f64]) -> Option<f64> {
        self.checker
            .clearance(q, &self.spheres, &mut self.scratch)
            .ok()
    }
}

fn checker(geometry: ModelGeometry) -> ArmChecker {
    let config = CheckerConfig {
        model: ModelOptions {
            geometry: Some(geometry),
            ..ModelOptions::default()
        },
        ..CheckerConfig::default()
    };
    ArmChecker::new(Robot::kuka_iiwa(), config).unwrap()
}

#[test]
fn random_problems_clear_on_the_meshes_are_solved_without_touching_them() {
    let robot = Robot::kuka_iiwa();
    let space = JointSpace::new(robot.lower_limits(), robot.upper_limits()).unwrap();
    // the meshes' convex hulls, exact (parry), as the reference
    let meshes = checker(ModelGeometry::ConvexHulls);
    let primitives = checker(ModelGeometry::Primitives);
    let mut mesh_scratch = meshes.scratch();
    let mut prim_scratch = primitives.scratch();
    let fitted = checker(ModelGeometry::Fitted);
    let dof = robot.dof();
    let mut rates = Vec::with_capacity(dof);
    for j in 0..dof {
        let mut e = vec![0.0; dof];
        e[j] = 1.0;
        let r = (0..robot.num_links())
            .map(|l| fitted.displacement_bound_m(l, &e).unwrap())
            .fold(0.0, f64::max);
        rates.push(2.0 * r);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut solved, mut refused_by_primitives) = (0, 0);
    while solved < 20 {
        // the paper's two spheres (r = 0.08 m), each somewhere on its segment
        let spheres: Vec<Sphere> = [(0.45, 0.95), (0.6, 0.7)]
            .iter()
            .map(|&(x, z)| Sphere::new(Point3::new(x, rng.random_range(-0.4..0.4), z), 0.08))
            .collect();
        let mut draw = |rng: &mut ChaCha8Rng| loop {
            let q = robot.sample_q(rng);
            if meshes.is_valid(&q, &spheres, &mut mesh_scratch).unwrap() {
                break q;
            }
        };
        let (start, goal) = (draw(&mut rng), draw(&mut rng));
        if !primitives
            .is_valid(&start, &spheres, &mut prim_scratch)
            .unwrap()
            || !primitives
                .is_valid(&goal, &spheres, &mut prim_scratch)
                .unwrap()
        {
            refused_by_primitives += 1;
        }
        let mut validity = Validity {
            scratch: fitted.scratch(),
            checker: fitted.clone(),
            spheres: spheres.clone(),
        };
        let mut motion = ClearanceMotionValidator::new(rates.clone(), 1e-4).unwrap();
        let config = PlannerConfig {
            max_time_s: 10.0,
            ..PlannerConfig::default()
        };
        let sol = RrtConnect::new(config)
            .unwrap()
            .solve(&space, &mut validity, &mut motion, &start, &goal, &mut rng)
            .unwrap_or_else(|e| panic!("problem {solved}: {e}"));
        let mut path = sol.path;
        shortcut(
            &mut path,
            &space,
            &mut validity,
            &mut motion,
            &ShortcutConfig::default(),
            &mut rng,
        )
        .unwrap();
        let dense = resample(&path, &space, 0.01).unwrap();
        for q in dense.to_vecs() {
            assert!(
                meshes.is_valid(&q, &spheres, &mut mesh_scratch).unwrap(),
                "problem {solved}: the path touches the meshes at {q:?}"
            );
        }
        solved += 1;
    }
    println!("20 solved; the primitives would have refused {refused_by_primitives} of them");
}
