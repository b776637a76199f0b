//! Fig. 3 from files: a synthetic model and its experiences, and the errors on bad input.

use std::path::{Path, PathBuf};

use experiments::figures::{FigureError, Wall, contact_class, contact_class_label, fig3};
use experiments::log::{to_csv, write_atomic};
use funnel_core::synthetic::ChainSpec;
use funnel_core::{FunnelModel, FunnelParams};
use rand::SeedableRng;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("experiments-fig3-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `n` experiences of the synthetic chain (4 skills, 2-D pose, 3 contact-mode entries).
fn chain_experiences(n: usize) -> Vec<funnel_core::Experience> {
    let spec = ChainSpec {
        skills: 4,
        pose_dim: 2,
        object_dim: 0,
        mode_dim: 3,
        ..ChainSpec::default()
    };
    spec.experiences(n, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5))
}

/// A fitted synthetic chain (2-D pose, 3 contact-mode entries, blocked error states) written
/// as a model file and a CSV experience log.
fn synthetic(dir: &Path) -> (PathBuf, PathBuf) {
    let data = chain_experiences(300);
    let config = FunnelParams::default().check().unwrap();
    let (model, _) = FunnelModel::fit(&data, &config).unwrap();
    let model_path = dir.join("model.ron");
    let log_path = dir.join("experiences.csv");
    write_atomic(&model_path, &model.to_ron().unwrap()).unwrap();
    write_atomic(&log_path, &to_csv(&data)).unwrap();
    (model_path, log_path)
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn fig3_writes_a_png_and_an_svg_of_the_requested_size() {
    let dir = tmp("ok");
    let (model, log) = synthetic(&dir);
    let walls = [Wall {
        x_cm: (-5.0, 35.0),
        y_cm: (-6.0, -4.0),
    }];
    let files = fig3(
        &model,
        &log,
        &walls,
        "synthetic chain",
        &dir.join("fig3"),
        (720, 400),
    )
    .unwrap();
    assert_eq!(files, vec![dir.join("fig3.png"), dir.join("fig3.svg")]);
    let png = std::fs::read(&files[0]).unwrap();
    assert_eq!(png_size(&png), (720, 400));
    // Drawn, not blank: a uniform 720 x 400 picture compresses to well under 4 kB.
    assert!(png.len() > 4_000, "{} bytes", png.len());
    let svg = std::fs::read_to_string(&files[1]).unwrap();
    assert!(
        svg.contains("blocked in x"),
        "the legend names the contact classes"
    );
    assert!(svg.contains("synthetic chain"));
}

#[test]
fn fig3_errors_name_the_bad_file() {
    let dir = tmp("bad");
    let (model, log) = synthetic(&dir);
    let stem = dir.join("fig3");
    let expect_file_error = |e: FigureError, file: &Path| {
        assert!(
            matches!(
                e,
                FigureError::File { .. } | FigureError::Read { .. } | FigureError::Input(_)
            ),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains(&file.display().to_string()), "{text}");
    };
    let missing = dir.join("missing.ron");
    let e = fig3(&missing, &log, &[], "t", &stem, (400, 300)).unwrap_err();
    expect_file_error(e, &missing);
    let malformed = dir.join("malformed.ron");
    std::fs::write(&malformed, "ModelFile( format_version: 1, regions: [ oops").unwrap();
    let e = fig3(&malformed, &log, &[], "t", &stem, (400, 300)).unwrap_err();
    expect_file_error(e, &malformed);
    // The experiences: missing, a malformed run state, a malformed log.
    let e = fig3(&model, &missing, &[], "t", &stem, (400, 300)).unwrap_err();
    expect_file_error(e, &missing);
    let state = dir.join("state.ron");
    std::fs::write(&state, "(format_version: 1, params: (").unwrap();
    let e = fig3(&model, &state, &[], "t", &stem, (400, 300)).unwrap_err();
    expect_file_error(e, &state);
    let bad_log = dir.join("bad.csv");
    std::fs::write(&bad_log, "skill,reward\n0,zero\n").unwrap();
    let e = fig3(&model, &bad_log, &[], "t", &stem, (400, 300)).unwrap_err();
    expect_file_error(e, &bad_log);
    // Fewer experiences than the model was fitted on.
    let short = dir.join("short.csv");
    let few = chain_experiences(10);
    write_atomic(&short, &to_csv(&few)).unwrap();
    let e = fig3(&model, &short, &[], "t", &stem, (400, 300)).unwrap_err();
    expect_file_error(e, &short);
    assert!(
        !dir.join("fig3.png").exists(),
        "nothing is drawn on bad input"
    );
}

#[test]
fn the_maze_walls_come_from_its_loaded_model_in_the_task_frame() {
    use experiments::task::{RobotKind, Task};
    let maze = Task::named("maze").unwrap();
    let walls = maze.walls_cm(RobotKind::Floating).unwrap();
    assert_eq!(walls.len(), 7);
    // outer_bottom: x -3.5..18, y -4..-3 cm (scripts/gen-maze-mjcf).
    let (lo, hi) = walls[0].bounds_cm();
    assert_eq!(walls[0].name, "outer_bottom");
    assert!(
        (lo[0] + 3.5).abs() < 1e-6 && (hi[0] - 18.0).abs() < 1e-6,
        "{lo:?} {hi:?}"
    );
    assert!(
        (lo[1] + 4.0).abs() < 1e-6 && (hi[1] + 3.0).abs() < 1e-6,
        "{lo:?} {hi:?}"
    );
    // The Sawyer scene places the maze elsewhere in the world, the same in the task frame.
    let sawyer = maze.walls_cm(RobotKind::Sawyer).unwrap();
    assert_eq!(sawyer.len(), walls.len());
    for (a, b) in walls.iter().zip(&sawyer) {
        let ((la, ha), (lb, hb)) = (a.bounds_cm(), b.bounds_cm());
        assert!((la[0] - lb[0]).abs() < 1e-3 && (ha[1] - hb[1]).abs() < 1e-3);
    }
    let drawer = Task::named("drawer").unwrap();
    assert!(drawer.walls_cm(RobotKind::Floating).unwrap().is_empty());
}

#[test]
fn contact_classes_have_readable_names() {
    assert_eq!(contact_class(&[1.0, 0.98, 1.0]), 0);
    assert_eq!(contact_class(&[0.1, 0.98, 1.0]), 1);
    assert_eq!(contact_class(&[0.1, 0.2, 1.0]), 3);
    assert_eq!(contact_class_label(0), "free");
    assert_eq!(contact_class_label(3), "blocked in x, y");
    assert_eq!(contact_class_label(4), "blocked in z");
}
