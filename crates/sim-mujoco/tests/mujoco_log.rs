//! Routing MuJoCo's log file (process-global, so a test binary of its own).

/// MuJoCo's log goes where it is routed, not into the working directory; a path MuJoCo's
/// buffer cannot hold is refused.
#[test]
fn mujoco_log_is_routed() {
    let dir = std::env::temp_dir().join(format!("sim-mujoco-log-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("mujoco.log");
    let _ = std::fs::remove_file(&file);
    // SAFETY: the only test of this binary: no other thread uses MuJoCo.
    assert!(unsafe { sim_mujoco::route_mujoco_log(Some(&file)) });
    mujoco_rs::wrappers::mj_logging::log_warning("routed by the test");
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("routed by the test"), "{text}");
    let long = dir.join("x".repeat(1100));
    assert!(!unsafe { sim_mujoco::route_mujoco_log(Some(&long)) });
    assert!(unsafe { sim_mujoco::route_mujoco_log(None) });
}
