//! Finds the MuJoCo 3.17.0 shared library for this crate and everything that links it.
//!
//! See docs/SIMULATION.md ("Linking MuJoCo"). In short: `.cargo/config.toml` points
//! mujoco-rs at the linker-script stub in `mujoco-link/`; this script checks that the real
//! library exists (in `vendor/mujoco/`, fetched by `scripts/fetch-mujoco`, or in the
//! directory the user exported as `MUJOCO_DYNAMIC_LINK_DIR`), links it into `OUT_DIR` and
//! adds that directory to the link search path. Cargo puts search paths inside `target/` on
//! the loader path of `cargo test`, `cargo run` and `cargo bench` (doc tests included); the
//! rpath in `.cargo/config.toml` serves executables started by hand.

use std::env;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const LIB: &str = "libmujoco.so.3.17.0";
const VAR: &str = "MUJOCO_DYNAMIC_LINK_DIR";

fn main() -> ExitCode {
    println!("cargo::rerun-if-env-changed={VAR}");
    println!("cargo::rerun-if-changed=build.rs");
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            for line in message.lines() {
                println!("cargo::error={line}");
            }
            // cargo fails the build after an `error` instruction; exiting 0 keeps its output clean.
            ExitCode::SUCCESS
        }
    }
}

fn run() -> Result<(), String> {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    let out = PathBuf::from(env::var("OUT_DIR").map_err(|e| e.to_string())?);
    let stub = manifest.join("mujoco-link");
    let root = manifest
        .parent()
        .and_then(Path::parent)
        .ok_or("sim-mujoco is expected at <workspace>/crates/sim-mujoco")?
        .to_path_buf();

    let user_dir = env::var_os(VAR)
        .map(PathBuf::from)
        .filter(|dir| !same_dir(dir, &stub));

    let real = match &user_dir {
        None => {
            let lib = root.join("vendor/mujoco").join(LIB);
            println!("cargo::rerun-if-changed={}", lib.display());
            if !lib.is_file() {
                return Err(format!(
                    "MuJoCo 3.17.0 is missing: {} does not exist.\n\
                     Run `scripts/fetch-mujoco` in the repository root (it downloads the pinned \
                     library), then build again.\n\
                     Or export {VAR}=/abs/path/to/mujoco-3.17.0/lib to use your own copy.",
                    lib.display()
                ));
            }
            lib
        }
        Some(dir) => {
            let so = dir.join("libmujoco.so");
            println!("cargo::rerun-if-changed={}", so.display());
            if !so.is_file() {
                return Err(format!(
                    "{VAR}={} does not contain libmujoco.so (MuJoCo 3.17.0).\n\
                     Unset {VAR} and run `scripts/fetch-mujoco`, or point it at the `lib/` \
                     directory of a MuJoCo 3.17.0 installation.",
                    dir.display()
                ));
            }
            so
        }
    };
    let real = fs::canonicalize(&real).map_err(|e| format!("{}: {e}", real.display()))?;

    // A directory inside target/ that holds only the versioned library (the stub resolves
    // `INPUT(libmujoco.so.3.17.0)` through it; cargo adds it to the loader path).
    let link_dir = out.join("mujoco-lib");
    fs::create_dir_all(&link_dir).map_err(|e| format!("{}: {e}", link_dir.display()))?;
    let link = link_dir.join(LIB);
    let _ = fs::remove_file(&link);
    std::os::unix::fs::symlink(&real, &link)
        .map_err(|e| format!("cannot link {} -> {}: {e}", link.display(), real.display()))?;
    println!("cargo::rustc-link-search=native={}", link_dir.display());

    // This crate's own tests, benches and examples also get an absolute rpath, which covers
    // a user-provided library and a relocated target directory.
    if let Some(dir) = real.parent() {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
    }
    Ok(())
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (fs::canonicalize(a), fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}
