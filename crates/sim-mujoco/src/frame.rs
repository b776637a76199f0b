//! The one place where units and frames change: MuJoCo works in SI units in the world frame,
//! the crate's API in centimetres in the task frame (docs/SIMULATION.md, "Units and frames").

use crate::linalg::{add, mat_t_vec, mat_vec, sub};

/// Centimetres per metre.
pub const CM_PER_M: f64 = 100.0;

/// A rigid task frame: where the learning code's coordinates live.
///
/// `origin_m` is its origin in the world (m); `rot` is the world-from-task rotation, row-major
/// (its columns are the task axes expressed in the world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskFrame {
    origin_m: [f64; 3],
    rot: [f64; 9],
}

impl Default for TaskFrame {
    fn default() -> Self {
        Self::world()
    }
}

impl TaskFrame {
    /// The world frame itself.
    pub fn world() -> Self {
        Self {
            origin_m: [0.0; 3],
            rot: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        }
    }

    /// A frame from its world origin (m) and a row-major world-from-task rotation (MuJoCo's
    /// `xmat` layout).
    pub fn new(origin_m: [f64; 3], rot: [f64; 9]) -> Self {
        Self { origin_m, rot }
    }

    /// The task z axis in world coordinates (the yaw axis).
    pub fn z_axis(&self) -> [f64; 3] {
        [self.rot[2], self.rot[5], self.rot[8]]
    }

    /// World-from-task rotation, row-major.
    pub fn rotation(&self) -> &[f64; 9] {
        &self.rot
    }

    /// A world point (m) in task coordinates (cm).
    pub fn point_to_task_cm(&self, p_m: &[f64; 3]) -> [f64; 3] {
        self.vector_to_task_cm(&sub(p_m, &self.origin_m))
    }

    /// A world vector (m) in task coordinates (cm).
    pub fn vector_to_task_cm(&self, v_m: &[f64; 3]) -> [f64; 3] {
        mat_t_vec(&self.rot, v_m).map(|x| CM_PER_M * x)
    }

    /// A task point (cm) in world coordinates (m).
    pub fn point_to_world_m(&self, p_cm: &[f64; 3]) -> [f64; 3] {
        add(&self.origin_m, &self.vector_to_world_m(p_cm))
    }

    /// A task vector (cm) in world coordinates (m).
    pub fn vector_to_world_m(&self, v_cm: &[f64; 3]) -> [f64; 3] {
        mat_vec(&self.rot, &v_cm.map(|x| x / CM_PER_M))
    }

    /// A speed or length in cm as m (frame-free).
    pub fn cm_to_m(x_cm: f64) -> f64 {
        x_cm / CM_PER_M
    }

    /// A speed or length in m as cm (frame-free).
    pub fn m_to_cm(x_m: f64) -> f64 {
        x_m * CM_PER_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_through_a_rotated_frame() {
        // 90 degrees about z, origin at (1, 2, 3) m: task x is world y.
        let f = TaskFrame::new(
            [1.0, 2.0, 3.0],
            [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        );
        let p = f.point_to_world_m(&[10.0, 0.0, 5.0]);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 2.1).abs() < 1e-12);
        assert!((p[2] - 3.05).abs() < 1e-12);
        let back = f.point_to_task_cm(&p);
        for (a, b) in back.iter().zip([10.0, 0.0, 5.0]) {
            assert!((a - b).abs() < 1e-9);
        }
        assert_eq!(f.z_axis(), [0.0, 0.0, 1.0]);
    }
}
