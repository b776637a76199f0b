//! Lets the `experiments` binary find MuJoCo wherever it was built: an rpath to the
//! repository's `vendor/mujoco/` by its absolute path, after the relative ones of
//! `.cargo/config.toml` (which cover `target/` inside the repository). A binary built with
//! `CARGO_TARGET_DIR` elsewhere, or installed with `cargo install --path crates/experiments`,
//! then starts as long as the repository stays where it was built. A user's own copy
//! (`MUJOCO_DYNAMIC_LINK_DIR`) is on the rpath too.

use std::env;
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Some(manifest) = env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from) else {
        return;
    };
    let Some(root) = manifest.parent().and_then(|p| p.parent()) else {
        return;
    };
    let mut dirs = vec![root.join("vendor/mujoco")];
    // The workspace's own setting names the link stub, not a library directory.
    let stub = root.join("crates/sim-mujoco/mujoco-link");
    if let Some(user) = env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from)
        && user.is_absolute()
        && user.canonicalize().ok() != stub.canonicalize().ok()
    {
        dirs.push(user);
    }
    for dir in dirs {
        if let Some(d) = dir.to_str()
            && !d.contains([',', ':'])
        {
            println!("cargo::rustc-link-arg-bins=-Wl,-rpath,{d}");
            println!("cargo::rustc-link-arg-tests=-Wl,-rpath,{d}");
        }
    }
}
