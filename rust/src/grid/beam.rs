//! Where each echo sample of a beam lies: seed §6.1's cylindrical to
//! Cartesian transform, optionally through the sonar's mount on the platform.
//!
//! Platform position `(x_p, y_p, z_p)` (z up), head train angle `a` in the
//! Imagenex convention (0 deg = straight down); the seed's beam angle is
//! `theta = a - 90 deg`, and sample `i` of `n` over `range_m` lies at
//! `r = i * range_m / n`, at `x = x_p`, `y = y_p + r cos(theta)`,
//! `z = z_p + r sin(theta)`.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::error::{check_finite, CoreError, Result};

/// The seed's beam angle of a head train angle: `theta = a - 90 deg`, radians.
#[inline]
pub fn theta(train_deg: f64) -> f64 {
    (train_deg - 90.0).to_radians()
}

/// Seed §6.1's cylindrical to Cartesian transform, the one place it is
/// written: the point at range `r` along a beam of direction `(cos theta,
/// sin theta)` from `origin` is `origin + (0, r cos theta, r sin theta)`.
#[inline(always)]
pub fn cylindrical(origin: [f64; 3], cos: f64, sin: f64, r: f64) -> [f64; 3] {
    [origin[0], origin[1] + r * cos, origin[2] + r * sin]
}

/// [`cylindrical`] over arrays of equal length `n`, each input given as a
/// slice of `n` values or of one (broadcast): the world position of range
/// `r` of a head at `train_deg` on a platform at `(x_p, y_p, z_p)`, as `n`
/// rows of `(x, y, z)` in `out` (replaced). Inputs must be finite.
pub fn beam_points(
    [x_p, y_p, z_p]: [&[f64]; 3],
    train_deg: &[f64],
    r: &[f64],
    out: &mut Vec<f64>,
) -> Result<()> {
    let args = [
        ("x_p", x_p),
        ("y_p", y_p),
        ("z_p", z_p),
        ("train_deg", train_deg),
        ("r", r),
    ];
    let n = args.iter().map(|(_, a)| a.len()).max().unwrap_or(0);
    for (arg, a) in args {
        if a.len() != n && a.len() != 1 {
            return Err(CoreError::Length {
                arg,
                expected: n,
                got: a.len(),
            });
        }
        check_finite(arg, a)?;
    }
    let at = |a: &[f64], i: usize| if a.len() == 1 { a[0] } else { a[i] };
    out.clear();
    out.reserve(3 * n);
    for i in 0..n {
        let t = theta(at(train_deg, i));
        let p = cylindrical(
            [at(x_p, i), at(y_p, i), at(z_p, i)],
            t.cos(),
            t.sin(),
            at(r, i),
        );
        out.extend_from_slice(&p);
    }
    Ok(())
}

/// The sonar's pose on the platform: an offset and an orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    iso: Option<Isometry3<f64>>,
}

impl Default for Mount {
    fn default() -> Self {
        Self::identity()
    }
}

impl Mount {
    /// The sonar at the platform's reference point, scanning the y-z plane.
    pub fn identity() -> Self {
        Self { iso: None }
    }

    /// Offset `(dx, dy, dz)` metres and roll / pitch / yaw in degrees.
    pub fn new(offset: [f64; 3], roll_pitch_yaw_deg: [f64; 3]) -> Self {
        let [r, p, y] = roll_pitch_yaw_deg.map(f64::to_radians);
        if offset == [0.0; 3] && [r, p, y] == [0.0; 3] {
            return Self::identity();
        }
        let iso = Isometry3::from_parts(
            Translation3::new(offset[0], offset[1], offset[2]),
            UnitQuaternion::from_euler_angles(r, p, y),
        );
        Self { iso: Some(iso) }
    }

    /// True for the identity mount (then the seed's equations apply bit for bit).
    pub fn is_identity(&self) -> bool {
        self.iso.is_none()
    }
}

/// One beam's sample positions, computed incrementally.
#[derive(Debug, Clone, Copy)]
pub struct BeamGeometry {
    origin: [f64; 3],
    cos: f64,
    sin: f64,
    step: f64,
    mount: Mount,
}

impl BeamGeometry {
    /// The beam of a head at `angle_deg` (0 = down) on a platform at `position`.
    pub fn new(
        position: [f64; 3],
        angle_deg: f64,
        range_m: f64,
        n_samples: usize,
        mount: Mount,
    ) -> Self {
        let theta = theta(angle_deg);
        Self {
            origin: position,
            cos: theta.cos(),
            sin: theta.sin(),
            step: range_m / n_samples as f64,
            mount,
        }
    }

    /// With an identity mount, `(origin, cos, sin, step)`: sample `i` is
    /// [`cylindrical`]`(origin, cos, sin, i * step)`, exactly as
    /// [`point`](Self::point) computes it (the grid's vectorised key passes
    /// repeat those float operations, and are tested to give the same keys).
    pub fn line(&self) -> Option<([f64; 3], f64, f64, f64)> {
        self.mount
            .is_identity()
            .then_some((self.origin, self.cos, self.sin, self.step))
    }

    /// World position of sample `i`.
    #[inline]
    pub fn point(&self, i: usize) -> [f64; 3] {
        let r = i as f64 * self.step;
        match self.mount.iso {
            None => cylindrical(self.origin, self.cos, self.sin, r),
            Some(iso) => {
                let [_, y, z] = cylindrical([0.0; 3], self.cos, self.sin, r);
                let p = iso * Point3::new(0.0, y, z) + Vector3::from(self.origin);
                [p.x, p.y, p.z]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_broadcast_and_match_the_beam() {
        let mut out = Vec::new();
        beam_points([&[1.0], &[0.0], &[-2.0]], &[0.0, 90.0], &[3.0], &mut out).unwrap();
        let g = BeamGeometry::new([1.0, 0.0, -2.0], 0.0, 3.0, 1, Mount::identity());
        assert_eq!(&out[..3], &g.point(1));
        assert!((out[1] - 0.0).abs() < 1e-12 && (out[2] + 5.0).abs() < 1e-12);
        assert!((out[4] - 3.0).abs() < 1e-12 && (out[5] + 2.0).abs() < 1e-12);
        let err = beam_points([&[1.0, 2.0], &[0.0], &[0.0]], &[0.0; 3], &[1.0], &mut out);
        assert_eq!(err.unwrap_err().argument(), Some("x_p"));
        let err = beam_points([&[1.0], &[0.0], &[0.0]], &[f64::NAN], &[1.0], &mut out);
        assert_eq!(err.unwrap_err().argument(), Some("train_deg"));
    }

    #[test]
    fn points_take_each_argument_per_element_or_broadcast() {
        let mut out = vec![9.0; 2];
        beam_points(
            [&[1.0, 2.0], &[0.5], &[-1.0, -3.0]],
            &[90.0],
            &[0.0, 2.0],
            &mut out,
        )
        .unwrap();
        assert_eq!(out.len(), 6, "replaced, not appended");
        assert_eq!(out[..3], [1.0, 0.5, -1.0]);
        assert_eq!(out[3..], [2.0, 2.5, -3.0]);
        beam_points([&[], &[], &[]], &[], &[], &mut out).unwrap();
        assert!(out.is_empty());
    }

    #[test]
    fn only_no_offset_and_no_rotation_is_the_identity_mount() {
        assert!(Mount::identity().is_identity() && Mount::default().is_identity());
        assert!(Mount::new([0.0; 3], [0.0; 3]).is_identity());
        assert!(!Mount::new([0.0, 0.0, 0.1], [0.0; 3]).is_identity());
        assert!(!Mount::new([0.0; 3], [0.0, 1.0, 0.0]).is_identity());
        let g = BeamGeometry::new([1.0, 2.0, 3.0], 10.0, 5.0, 10, Mount::identity());
        let (o, cos, sin, step) = g.line().unwrap();
        let t = (10.0f64 - 90.0).to_radians();
        assert_eq!(
            (o, cos, sin, step),
            ([1.0, 2.0, 3.0], t.cos(), t.sin(), 0.5)
        );
        assert_eq!(g.point(3), cylindrical(o, cos, sin, 1.5));
        let m = BeamGeometry::new(
            [1.0, 2.0, 3.0],
            10.0,
            5.0,
            10,
            Mount::new([0.0, 0.0, 0.1], [0.0; 3]),
        );
        assert!(m.line().is_none());
    }

    #[test]
    fn a_mount_turns_the_beam_then_offsets_it_from_the_platform() {
        // Yaw 90 deg takes the beam's (0, y, z) to (-y, 0, z); then the mount's
        // offset, then the platform's position.
        let mount = Mount::new([0.5, -1.0, 0.25], [0.0, 0.0, 90.0]);
        let g = BeamGeometry::new([10.0, 20.0, 30.0], 90.0, 4.0, 4, mount);
        for i in 0..4 {
            let p = g.point(i);
            let want = [10.5 - i as f64, 19.0, 30.25];
            assert!((0..3).all(|a| (p[a] - want[a]).abs() < 1e-12), "{i}: {p:?}");
        }
    }
}
