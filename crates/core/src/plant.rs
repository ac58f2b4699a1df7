//! The 2-DOF helicopter model, Eq. 1–7 (SPEC §1).
//!
//! `q̇1 = q2`, `q̇2 = G(q) + H(q) u` with `q1 = [θ, ψ]`, `q2 = [θ̇, ψ̇]`, `u = [V_f, V_d]`.
//! Eq. 6 prints `cos ψ` in the first row of G; Eq. 1 (`cos θ`) is right and is what we use.

use crate::error::{ParamError, finite, non_negative, positive};
use crate::{Mat2, Real, Vec2};

/// Standard gravity (m/s²) used by the presets.
pub const GRAVITY: Real = 9.81;

/// Physical parameters of the 2-DOF helicopter (Eq. 1–2, Table II).
///
/// The serde names are those of the scenario format (`J_f`, `D_f`, `K_pp`, …).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct PlantParams {
    /// Moment of inertia about the pitch axis, `J_f` (kg·m²).
    #[cfg_attr(feature = "serde", serde(rename = "J_f"))]
    pub j_f: Real,
    /// Moment of inertia about the yaw axis, `J_d` (kg·m²).
    #[cfg_attr(feature = "serde", serde(rename = "J_d"))]
    pub j_d: Real,
    /// Distance from the pivot to the centre of mass, `l_v` (m).
    pub l: Real,
    /// Moving mass, `m_a` (kg).
    pub m: Real,
    /// Viscous friction on pitch, `D_f` (N·m·s/rad; printed as N/V in Table II).
    #[cfg_attr(feature = "serde", serde(rename = "D_f"))]
    pub d_f: Real,
    /// Viscous friction on yaw, `D_d` (N·m·s/rad).
    #[cfg_attr(feature = "serde", serde(rename = "D_d"))]
    pub d_d: Real,
    /// Thrust torque constant, pitch motor on pitch, `K_pp` (N·m/V).
    #[cfg_attr(feature = "serde", serde(rename = "K_pp"))]
    pub k_pp: Real,
    /// Thrust torque constant, yaw motor on pitch, `K_py` (N·m/V).
    #[cfg_attr(feature = "serde", serde(rename = "K_py"))]
    pub k_py: Real,
    /// Thrust torque constant, pitch motor on yaw, `K_yp` (N·m/V).
    #[cfg_attr(feature = "serde", serde(rename = "K_yp"))]
    pub k_yp: Real,
    /// Thrust torque constant, yaw motor on yaw, `K_yy` (N·m/V).
    #[cfg_attr(feature = "serde", serde(rename = "K_yy"))]
    pub k_yy: Real,
    /// Gravitational acceleration `g` (m/s²).
    #[cfg_attr(feature = "serde", serde(default = "default_gravity"))]
    pub g: Real,
}

#[cfg(feature = "serde")]
fn default_gravity() -> Real {
    GRAVITY
}

/// Named parameter sets of SPEC §1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum PlantPreset {
    /// Table II of the paper (simulation plant).
    Paper,
    /// Quanser 2-DOF Helicopter laboratory manual, Table 2.
    Quanser,
}

impl PlantPreset {
    /// The parameters of this preset.
    pub fn params(self) -> PlantParams {
        match self {
            PlantPreset::Paper => PlantParams::paper(),
            PlantPreset::Quanser => PlantParams::quanser(),
        }
    }
    /// Motor voltage limits `[V_f max, V_d max]` (V).
    pub fn v_max(self) -> [Real; 2] {
        match self {
            PlantPreset::Paper => [24.0, 24.0],
            PlantPreset::Quanser => [24.0, 15.0],
        }
    }
    /// The preset's name as written in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            PlantPreset::Paper => "paper",
            PlantPreset::Quanser => "quanser",
        }
    }
}

/// The plant state `x = [q1, q2] = [θ, ψ, θ̇, ψ̇]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Angles `q1 = [θ, ψ]` (rad).
    pub q1: Vec2,
    /// Rates `q2 = [θ̇, ψ̇]` (rad/s).
    pub q2: Vec2,
}

impl State {
    /// From `[θ, ψ, θ̇, ψ̇]`.
    pub fn from_array(x: [Real; 4]) -> Self {
        State {
            q1: Vec2::new(x[0], x[1]),
            q2: Vec2::new(x[2], x[3]),
        }
    }
    /// To `[θ, ψ, θ̇, ψ̇]`.
    pub fn to_array(&self) -> [Real; 4] {
        [self.q1[0], self.q1[1], self.q2[0], self.q2[1]]
    }
}

impl PlantParams {
    /// The eleven parameters with their scenario-format names (`J_f`, `J_d`, `l`, `m`, `D_f`,
    /// `D_d`, `K_pp`, `K_py`, `K_yp`, `K_yy`, `g`), in that order: one list for every
    /// binding or table that spells them out.
    pub fn named(&self) -> [(&'static str, Real); 11] {
        [
            ("J_f", self.j_f),
            ("J_d", self.j_d),
            ("l", self.l),
            ("m", self.m),
            ("D_f", self.d_f),
            ("D_d", self.d_d),
            ("K_pp", self.k_pp),
            ("K_py", self.k_py),
            ("K_yp", self.k_yp),
            ("K_yy", self.k_yy),
            ("g", self.g),
        ]
    }

    /// Table II of the paper.
    pub fn paper() -> Self {
        PlantParams {
            j_f: 0.0215,
            j_d: 0.0237,
            l: 0.0025,
            m: 1.0750,
            d_f: 0.0071,
            d_d: 0.0220,
            k_pp: 0.0011,
            k_py: 0.0021,
            k_yp: -0.0027,
            k_yy: 0.0022,
            g: GRAVITY,
        }
    }

    /// Quanser 2-DOF Helicopter manual, Table 2.
    #[allow(clippy::approx_constant)] // D_d = 0.318 is a measured value, not 1/π
    pub fn quanser() -> Self {
        PlantParams {
            j_f: 0.0384,
            j_d: 0.0432,
            l: 0.186,
            m: 1.3872,
            d_f: 0.800,
            d_d: 0.318,
            k_pp: 0.204,
            k_py: 0.0068,
            k_yp: 0.0219,
            k_yy: 0.072,
            g: GRAVITY,
        }
    }

    /// Checks every field: inertias, mass and `g` positive, length and frictions `>= 0`,
    /// thrust constants finite with an invertible thrust matrix `[[K_pp, K_py], [K_yp, K_yy]]`
    /// (otherwise H of Eq. 7 is singular and no controller can invert it).
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("J_f", self.j_f)?;
        positive("J_d", self.j_d)?;
        non_negative("l", self.l)?;
        positive("m", self.m)?;
        non_negative("D_f", self.d_f)?;
        non_negative("D_d", self.d_d)?;
        finite("K_pp", self.k_pp)?;
        finite("K_py", self.k_py)?;
        finite("K_yp", self.k_yp)?;
        finite("K_yy", self.k_yy)?;
        positive("g", self.g)?;
        let det = self.k_pp * self.k_yy - self.k_py * self.k_yp;
        if det.abs()
            <= 1e-12 * (self.k_pp.abs() + self.k_py.abs()) * (self.k_yp.abs() + self.k_yy.abs())
            || det == 0.0
        {
            return Err(ParamError::Conflict {
                field: "K_pp",
                value: self.k_pp,
                other: "K_yy",
                other_value: self.k_yy,
                requirement: "the thrust matrix [[K_pp, K_py], [K_yp, K_yy]] must be invertible (H of Eq. 7)",
            });
        }
        Ok(())
    }

    /// Pitch inertia `J_f + m l²` (kg·m²).
    #[inline]
    pub fn pitch_inertia(&self) -> Real {
        self.j_f + self.m * self.l * self.l
    }

    /// Yaw inertia `J_d + m l² cos²θ` (kg·m²).
    #[inline]
    pub fn yaw_inertia(&self, theta: Real) -> Real {
        self.yaw_inertia_cos(libm::cos(theta))
    }

    /// `J_d + m l² c²` for `c = cos θ`.
    #[inline]
    fn yaw_inertia_cos(&self, c: Real) -> Real {
        self.j_d + self.m * self.l * self.l * c * c
    }

    /// The drift `G(q)` of Eq. 6 (with `cos θ` as in Eq. 1).
    #[inline]
    pub fn g_vec(&self, x: &State) -> Vec2 {
        let (s, c) = crate::math::sincos(x.q1[0]);
        self.g_vec_sc(x, s, c)
    }

    /// G of Eq. 6 from `s = sin θ`, `c = cos θ`: every function of the model evaluates the
    /// trigonometry once and shares it.
    #[inline]
    fn g_vec_sc(&self, x: &State, s: Real, c: Real) -> Vec2 {
        let (td, pd) = (x.q2[0], x.q2[1]);
        let ml2 = self.m * self.l * self.l;
        Vec2::new(
            (-self.m * self.g * self.l * c - self.d_f * td - ml2 * pd * pd * s * c)
                / self.pitch_inertia(),
            (-self.d_d * pd + 2.0 * ml2 * pd * td * s * c) / (self.j_d + ml2 * c * c),
        )
    }

    /// The input gain `H(q)` of Eq. 7 (depends on θ only).
    #[inline]
    pub fn h_mat(&self, theta: Real) -> Mat2 {
        self.h_mat_cos(libm::cos(theta))
    }

    /// H of Eq. 7 from `c = cos θ`.
    #[inline]
    fn h_mat_cos(&self, c: Real) -> Mat2 {
        let jp = self.pitch_inertia();
        let jy = self.yaw_inertia_cos(c);
        Mat2::new(
            self.k_pp / jp,
            self.k_py / jp,
            self.k_yp / jy,
            self.k_yy / jy,
        )
    }

    /// `H(θ)⁻¹`, in closed form. `None` only if the thrust matrix is singular (rejected by
    /// [`validate`](Self::validate)).
    #[inline]
    pub fn h_inv(&self, theta: Real) -> Option<Mat2> {
        self.h_mat(theta).try_inverse()
    }

    /// `G(q)` and `H(θ)⁻¹` together, with one evaluation of sin θ and cos θ: what a
    /// controller inverting the nominal model needs at every step (the same values as
    /// [`g_vec`](Self::g_vec) and [`h_inv`](Self::h_inv)).
    #[inline]
    pub fn g_vec_and_h_inv(&self, x: &State) -> (Vec2, Option<Mat2>) {
        let (s, c) = crate::math::sincos(x.q1[0]);
        (self.g_vec_sc(x, s, c), self.h_mat_cos(c).try_inverse())
    }

    /// Angular accelerations `q̇2 = G(q) + H(q) u` (Eq. 4 with ΔG = ΔH = 0).
    ///
    /// Evaluated as torques times inverse inertias, `(τ_drift + K u) / J`, the form of
    /// Eq. 1–2: equal to `G + H u` up to rounding, with two reciprocals instead of six
    /// divisions, and none of them between the rates and the accelerations. An integrator
    /// evaluates this function in a chain (each stage needs the previous one), so the
    /// latency of that chain is what the simulation waits for; hence also always inlined.
    #[inline(always)]
    pub fn accel(&self, x: &State, u: &Vec2) -> Vec2 {
        let (s, c) = crate::math::sincos(x.q1[0]);
        let (td, pd) = (x.q2[0], x.q2[1]);
        let ml2 = self.m * self.l * self.l;
        let inv_jp = 1.0 / self.pitch_inertia();
        let inv_jy = 1.0 / (self.j_d + ml2 * c * c);
        let pitch = -self.m * self.g * self.l * c - self.d_f * td - ml2 * pd * pd * s * c
            + (self.k_pp * u[0] + self.k_py * u[1]);
        let yaw =
            -self.d_d * pd + 2.0 * ml2 * pd * td * s * c + (self.k_yp * u[0] + self.k_yy * u[1]);
        Vec2::new(pitch * inv_jp, yaw * inv_jy)
    }

    /// The state derivative `ẋ = [q2, G + H u]` (Eq. 3–4).
    #[inline]
    pub fn derivative(&self, x: &State, u: &Vec2) -> [Real; 4] {
        let a = self.accel(x, u);
        [x.q2[0], x.q2[1], a[0], a[1]]
    }

    /// The constant voltages that hold the helicopter still at θ = 0: the solution of
    /// `K u = [m g l, 0]` with `K` the thrust matrix, so `G + H u = 0` at θ = 0, q2 = 0.
    pub fn hover_voltages(&self) -> Vec2 {
        self.gravity_voltages(0.0)
    }

    /// The voltages that cancel gravity at pitch θ: `K⁻¹ [m g l cos θ, 0]`
    /// (the feed-forward of the `pd-gravity` controller).
    pub fn gravity_voltages(&self, theta: Real) -> Vec2 {
        let det = self.k_pp * self.k_yy - self.k_py * self.k_yp;
        let tau = self.m * self.g * self.l * libm::cos(theta);
        Vec2::new(self.k_yy * tau / det, -self.k_yp * tau / det)
    }

    /// Multiplies each field by the matching factor of `scale` (uncertainty model of SPEC §1).
    pub fn scaled(&self, scale: &PlantScale) -> PlantParams {
        PlantParams {
            j_f: self.j_f * scale.j_f,
            j_d: self.j_d * scale.j_d,
            l: self.l * scale.l,
            m: self.m * scale.m,
            d_f: self.d_f * scale.d_f,
            d_d: self.d_d * scale.d_d,
            k_pp: self.k_pp * scale.k_pp,
            k_py: self.k_py * scale.k_py,
            k_yp: self.k_yp * scale.k_yp,
            k_yy: self.k_yy * scale.k_yy,
            g: self.g,
        }
    }
}

impl Default for PlantParams {
    fn default() -> Self {
        PlantParams::paper()
    }
}

/// Per-parameter scale factors of the true plant relative to the nominal model (1 = equal).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[allow(missing_docs)]
pub struct PlantScale {
    /// Factor on `J_f`.
    #[cfg_attr(feature = "serde", serde(rename = "J_f"))]
    pub j_f: Real,
    /// Factor on `J_d`.
    #[cfg_attr(feature = "serde", serde(rename = "J_d"))]
    pub j_d: Real,
    /// Factor on `l`.
    pub l: Real,
    /// Factor on `m`.
    pub m: Real,
    /// Factor on `D_f`.
    #[cfg_attr(feature = "serde", serde(rename = "D_f"))]
    pub d_f: Real,
    /// Factor on `D_d`.
    #[cfg_attr(feature = "serde", serde(rename = "D_d"))]
    pub d_d: Real,
    /// Factor on `K_pp`.
    #[cfg_attr(feature = "serde", serde(rename = "K_pp"))]
    pub k_pp: Real,
    /// Factor on `K_py`.
    #[cfg_attr(feature = "serde", serde(rename = "K_py"))]
    pub k_py: Real,
    /// Factor on `K_yp`.
    #[cfg_attr(feature = "serde", serde(rename = "K_yp"))]
    pub k_yp: Real,
    /// Factor on `K_yy`.
    #[cfg_attr(feature = "serde", serde(rename = "K_yy"))]
    pub k_yy: Real,
}

impl Default for PlantScale {
    fn default() -> Self {
        PlantScale {
            j_f: 1.0,
            j_d: 1.0,
            l: 1.0,
            m: 1.0,
            d_f: 1.0,
            d_d: 1.0,
            k_pp: 1.0,
            k_py: 1.0,
            k_yp: 1.0,
            k_yy: 1.0,
        }
    }
}

impl PlantScale {
    /// Every factor must be finite and `> 0`.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [
            ("J_f", self.j_f),
            ("J_d", self.j_d),
            ("l", self.l),
            ("m", self.m),
            ("D_f", self.d_f),
            ("D_d", self.d_d),
            ("K_pp", self.k_pp),
            ("K_py", self.k_py),
            ("K_yp", self.k_yp),
            ("K_yy", self.k_yy),
        ] {
            positive(name, v)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_voltages_cancel_gravity_for_both_presets() {
        for p in [PlantParams::paper(), PlantParams::quanser()] {
            let u = p.hover_voltages();
            let a = p.accel(&State::default(), &u);
            assert!(a.norm() < 1e-12, "accel at hover = {a:?}");
            // and they are within the motors' range, so the rig can hover
            assert!(u[0].abs() < 24.0 && u[1].abs() < 24.0);
        }
    }

    #[test]
    fn h_is_invertible_for_pitch_below_ninety_degrees() {
        for p in [PlantParams::paper(), PlantParams::quanser()] {
            for i in -99..=99 {
                let theta = i as Real / 100.0 * core::f64::consts::FRAC_PI_2;
                let h = p.h_mat(theta);
                assert!(
                    h.determinant().abs() > 1e-6,
                    "det H({theta}) = {}",
                    h.determinant()
                );
                let hi = p.h_inv(theta).unwrap();
                assert!((h * hi - Mat2::identity()).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn derivative_matches_hand_computation() {
        // Paper preset at θ = 0.3, ψ = −0.2, θ̇ = 0.5, ψ̇ = −1.2, u = [5, −3].
        let p = PlantParams::paper();
        let x = State::from_array([0.3, -0.2, 0.5, -1.2]);
        let u = Vec2::new(5.0, -3.0);
        let d = p.derivative(&x, &u);
        // Computed by hand from Eq. 1–2:
        // ml² = 1.075·0.0025² = 6.71875e-6; J_f + ml² = 0.02150671875
        // sin 0.3 = 0.29552020666, cos 0.3 = 0.95533648913
        // pitch torque = 0.0011·5 + 0.0021·(−3) − 1.075·9.81·0.0025·cos0.3 − 0.0071·0.5
        //                − ml²·1.44·sin·cos = 0.0055 − 0.0063 − 0.0251868... − 0.00355 − 2.7316e-6
        let ml2 = 1.075 * 0.0025 * 0.0025;
        let (s, c) = (0.295_520_206_661_339_6_f64, 0.955_336_489_125_606_f64);
        let pitch = 0.0011 * 5.0 + 0.0021 * -3.0
            - 1.075 * 9.81 * 0.0025 * c
            - 0.0071 * 0.5
            - ml2 * 1.44 * s * c;
        let yaw = -0.0027 * 5.0 + 0.0022 * -3.0 - 0.0220 * -1.2 + 2.0 * ml2 * -1.2 * 0.5 * s * c;
        assert_eq!(d[0], 0.5);
        assert_eq!(d[1], -1.2);
        assert!((d[2] - pitch / (0.0215 + ml2)).abs() < 1e-12);
        assert!((d[3] - yaw / (0.0237 + ml2 * c * c)).abs() < 1e-12);
        // the numbers themselves, so a sign error in both the code and the test above shows up
        assert!((d[2] - (-1.373_504_775_5)).abs() < 1e-9, "{}", d[2]);
        assert!((d[3] - 0.265_658_007_3).abs() < 1e-9, "{}", d[3]);
    }

    #[test]
    fn validate_names_the_field() {
        let mut p = PlantParams::paper();
        p.j_f = -1.0;
        assert_eq!(p.validate().unwrap_err().field(), "J_f");
        let mut p = PlantParams::paper();
        p.d_d = Real::NAN;
        assert_eq!(p.validate().unwrap_err().field(), "D_d");
        let mut p = PlantParams::paper();
        p.k_py = 0.0;
        p.k_pp = 0.0;
        assert!(p.validate().is_err());
        assert!(PlantParams::quanser().validate().is_ok());
    }
}
