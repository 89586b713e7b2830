//! `render_rgb` on the paper's scene: the picture's size, that it shows something, and that
//! the spheres and the target are in it; bad sizes are typed errors.

use veer_env::{ArmEnv, ArmEnvConfig, GuidanceMode};
use veer_render::{
    MAX_SIZE, MIN_SIZE, OBSTACLE_COLOR, RenderError, RenderOptions, TARGET_COLOR, render_rgb,
    render_rgb_with,
};

/// The paper's scene with RRT guidance, after a reset.
fn env() -> ArmEnv {
    let mut env = ArmEnv::new(ArmEnvConfig::paper().with_guidance(GuidanceMode::Rrt)).unwrap();
    env.reset_episode(Some(3)).unwrap();
    env
}

/// Pixels whose colour is a shade of `c` (the shapes are shaded and the spheres translucent
/// over white): its channels in the same order, the dominant one clearly above the others.
fn count_like(rgb: &[u8], c: plotters::style::RGBColor) -> usize {
    let dominant = if c.0 >= c.1 && c.0 >= c.2 {
        0
    } else if c.1 >= c.2 {
        1
    } else {
        2
    };
    rgb.chunks_exact(3)
        .filter(|p| {
            let d = i32::from(p[dominant]);
            (0..3)
                .filter(|&i| i != dominant)
                .all(|i| d - i32::from(p[i]) > 60)
        })
        .count()
}

#[test]
fn renders_the_paper_scene() {
    let env = env();
    assert!(
        env.reference().is_some(),
        "RRT guidance planned no reference"
    );
    let (w, h) = (320, 240);
    let rgb = render_rgb(&env, w, h).unwrap();
    assert_eq!(rgb.len(), (w * h * 3) as usize);
    // Not uniform: many distinct colours.
    let mut colours: Vec<[u8; 3]> = rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 20, "{} colours", colours.len());
    // Mostly white background, but not only.
    let white = rgb
        .chunks_exact(3)
        .filter(|p| p == &[255, 255, 255])
        .count();
    assert!(white > (w * h / 4) as usize && white < (w * h) as usize);
    // Both spheres (red) and the target (green) are drawn.
    let red = count_like(&rgb, OBSTACLE_COLOR);
    let green = count_like(&rgb, TARGET_COLOR);
    assert!(red > 200, "{red} red pixels");
    assert!(green > 5, "{green} green pixels");
    // Deterministic, and the text is optional.
    assert_eq!(render_rgb(&env, w, h).unwrap(), rgb);
    let plain = render_rgb_with(
        &env,
        &RenderOptions {
            width: w,
            height: h,
            text: false,
        },
    )
    .unwrap();
    assert_eq!(plain.len(), rgb.len());
    assert_ne!(plain, rgb);
}

#[test]
fn the_picture_follows_the_state() {
    let mut env = env();
    let before = render_rgb(&env, 200, 150).unwrap();
    let a = vec![1.0f32; env.robot().dof()];
    for _ in 0..10 {
        env.step_in_place(&a).unwrap();
    }
    let after = render_rgb(&env, 200, 150).unwrap();
    let changed = before
        .chunks_exact(3)
        .zip(after.chunks_exact(3))
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 100, "{changed} pixels changed");
}

#[test]
fn small_sizes_work() {
    let env = env();
    for (w, h) in [(MIN_SIZE, MIN_SIZE), (MIN_SIZE, 300), (17, 23)] {
        assert_eq!(render_rgb(&env, w, h).unwrap().len(), (w * h * 3) as usize);
    }
}

#[test]
fn rejects_invalid_sizes() {
    let env = env();
    for (w, h) in [
        (0, 0),
        (0, 100),
        (100, 0),
        (MIN_SIZE - 1, 100),
        (100, MIN_SIZE - 1),
        (MAX_SIZE + 1, 100),
        (100, MAX_SIZE + 1),
        (u32::MAX, u32::MAX),
    ] {
        match render_rgb(&env, w, h) {
            Err(RenderError::InvalidSize { width, height }) => {
                assert_eq!((width, height), (w, h));
            }
            other => panic!("{w}x{h}: {:?}", other.map(|v| v.len())),
        }
    }
    let e = render_rgb(&env, 8, 8).unwrap_err().to_string();
    assert!(e.contains("8x8"), "{e}");
}
