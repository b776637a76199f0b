//! Small fixed-size vector and matrix helpers (3-vectors, row-major 3x3 rotations, the 6x6
//! operational-space solve), without allocation, for the controllers and the skill loop.

/// Squared distance.
pub(crate) fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// Distance.
pub(crate) fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    dist2(a, b).sqrt()
}

/// Dot product.
pub(crate) fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product.
pub(crate) fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `m v`.
pub(crate) fn mat_vec(m: &[f64; 9], v: &[f64; 3]) -> [f64; 3] {
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}

/// `m^T v`.
pub(crate) fn mat_t_vec(m: &[f64; 9], v: &[f64; 3]) -> [f64; 3] {
    [
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    ]
}

/// `a - b`.
pub(crate) fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a + b`.
pub(crate) fn add(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a b`.
pub(crate) fn mat_mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut c = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            c[3 * i + j] = (0..3).map(|k| a[3 * i + k] * b[3 * k + j]).sum();
        }
    }
    c
}

/// `a b^T`.
pub(crate) fn mat_mul_bt(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut c = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            c[3 * i + j] = (0..3).map(|k| a[3 * i + k] * b[3 * j + k]).sum();
        }
    }
    c
}

/// `a^T b`.
pub(crate) fn mat_t_mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut c = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            c[3 * i + j] = (0..3).map(|k| a[3 * k + i] * b[3 * k + j]).sum();
        }
    }
    c
}

/// Rotation by `angle` about unit `axis` (Rodrigues), row-major.
pub(crate) fn axis_angle(axis: &[f64; 3], angle: f64) -> [f64; 9] {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let [x, y, z] = *axis;
    [
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    ]
}

/// Orientation error of `r_d r^T` as `sin(angle) * axis` (world frame): the vee of its
/// skew-symmetric part, the usual operational-space choice. It equals the rotation vector to
/// third order in the angle and needs no trigonometry; errors stay far below 90 degrees
/// because the desired yaw moves gradually and the wrench is saturated.
pub(crate) fn rotation_error(rd: &[f64; 9], r: &[f64; 9]) -> [f64; 3] {
    let e = mat_mul_bt(rd, r);
    [
        0.5 * (e[7] - e[5]),
        0.5 * (e[2] - e[6]),
        0.5 * (e[3] - e[1]),
    ]
}

/// In-place Cholesky of the leading `k x k` block of a 6x6 row-major matrix (lower factor).
pub(crate) fn cholesky(a: &mut [f64; 36], k: usize) -> bool {
    for j in 0..k {
        let mut d = a[j * 6 + j];
        for p in 0..j {
            d -= a[j * 6 + p] * a[j * 6 + p];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * 6 + j] = d;
        for i in j + 1..k {
            let mut v = a[i * 6 + j];
            for p in 0..j {
                v -= a[i * 6 + p] * a[j * 6 + p];
            }
            a[i * 6 + j] = v / d;
        }
    }
    true
}

/// Solves `L L^T x = b` in place with the factor from [`cholesky`].
pub(crate) fn chol_solve(l: &[f64; 36], k: usize, b: &mut [f64; 6]) {
    for i in 0..k {
        let mut v = b[i];
        for p in 0..i {
            v -= l[i * 6 + p] * b[p];
        }
        b[i] = v / l[i * 6 + i];
    }
    for i in (0..k).rev() {
        let mut v = b[i];
        for p in i + 1..k {
            v -= l[p * 6 + i] * b[p];
        }
        b[i] = v / l[i * 6 + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        // [[4, 2], [2, 3]] x = [2, 1] -> x = [0.5, 0] (by hand).
        let mut a = [0.0; 36];
        a[0] = 4.0;
        a[1] = 2.0;
        a[6] = 2.0;
        a[7] = 3.0;
        assert!(cholesky(&mut a, 2));
        let mut b = [2.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        chol_solve(&a, 2, &mut b);
        assert!((b[0] - 0.5).abs() < 1e-12 && b[1].abs() < 1e-12);
    }

    #[test]
    fn rotation_error_of_a_small_yaw() {
        let z = [0.0, 0.0, 1.0];
        let e = rotation_error(&axis_angle(&z, 0.1), &axis_angle(&z, 0.0));
        assert!((e[2] - 0.1f64.sin()).abs() < 1e-12 && e[0].abs() < 1e-12 && e[1].abs() < 1e-12);
    }
}
