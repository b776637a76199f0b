#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

/// MuJoCo's version string.
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}

#[cfg(test)]
mod tests {
    #[test]
    fn version() {
        assert_eq!(super::mujoco_version(), "3.17.0");
    }
}
