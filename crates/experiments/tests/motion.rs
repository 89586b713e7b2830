//! The learned motion model: fitted on a family's simulated spheres, it says where a sphere
//! turns better than the predictions that need no learning, and its quantiles are calibrated.

use veer_env::{ArmEnv, ArmEnvConfig};
use veer_experiments::motion::{MotionFitConfig, fit_motion_model};

#[test]
fn a_fitted_motion_model_predicts_the_turns_of_scenes_it_did_not_see() {
    let env = ArmEnv::new(ArmEnvConfig::dynamic()).unwrap();
    let config = MotionFitConfig {
        scenes: 300,
        validation_scenes: 100,
        steps: 1500,
        ..Default::default()
    };
    let (model, report) = fit_motion_model(&env, &config).unwrap();
    let error = |name: &str| {
        report
            .turn_errors
            .iter()
            .find(|e| e.name == name)
            .unwrap()
            .mean_abs_error_m
    };
    // the turning point within a few centimetres more often than the run to the wall says
    let learned = error("learned median");
    assert!(
        learned < 0.7 * error("constant_velocity_in_box"),
        "{report:?}"
    );
    assert!(
        learned < 0.7 * error("constant_velocity_to_way"),
        "{report:?}"
    );
    // the outer quantiles bracket the truth about as often as they say
    for (q, share) in &report.coverage {
        assert!((share - q).abs() < 0.2, "quantile {q}: {share}");
    }
    // and one seed gives the same model
    let (again, _) = fit_motion_model(&env, &config).unwrap();
    assert_eq!(model, again);
}
