//! The 2-DOF helicopter model, Eq. 1–7 (SPEC §1).
//!
//! `q̇1 = q2`, `q̇2 = G(q) + H(q) u` with `q1 = [θ, ψ]`, `q2 = [θ̇, ψ̇]`, `u = [V_f, V_d]`.
//! Eq. 6 prints `cos ψ` in the first row of G; Eq. 1 (`cos θ`) is right and is what we use.

use crate::error::{ParamError, finite, non_negative, positive};
use crate::{Mat2, Real, Vec2};

/// Standard gravity (m/s²) used by the presets.
pub const GRAVITY: Real = 9.81;

/// The plant's parameters, written once: every struct, table and binding that spells them out
/// is generated from this list, so a parameter added here appears in all of them.
///
/// `plant_fields!(callback)` expands to `callback! { scaled { .. } fixed { .. } }`, one entry
/// per parameter in the order of Eq. 1–2 and Table II:
///
/// ```text
/// field: "serde name", Bound, "unit", "doc";
/// ```
///
/// `field` is the Rust field name (`j_f`), the serde name is the scenario format's (`J_f`),
/// `Bound` is a [`ParamBound`] variant (the physical range [`PlantParams::validate`] checks),
/// the unit is SI. The `scaled` parameters have a factor in [`PlantScale`]; the `fixed` ones
/// (only `g`) do not, and each carries `default "path"`, the serde default of a scenario that
/// omits it. The callback is a `macro_rules!` macro of the calling crate: the simulator's
/// `[plant]` section, the C ABI's conversions and this module's structs are all expanded
/// from it.
#[macro_export]
macro_rules! plant_fields {
    ($callback:ident) => {
        $callback! {
            scaled {
                j_f: "J_f", Positive, "kg·m²", "Moment of inertia about the pitch axis, `J_f`";
                j_d: "J_d", Positive, "kg·m²", "Moment of inertia about the yaw axis, `J_d`";
                l: "l", NonNegative, "m", "Distance from the pivot to the centre of mass, `l_v`";
                m: "m", Positive, "kg", "Moving mass, `m_a`";
                d_f: "D_f", NonNegative, "N·m·s/rad",
                    "Viscous friction on pitch, `D_f` (printed as N/V in Table II)";
                d_d: "D_d", NonNegative, "N·m·s/rad", "Viscous friction on yaw, `D_d`";
                k_pp: "K_pp", Finite, "N·m/V", "Thrust torque constant, pitch motor on pitch, `K_pp`";
                k_py: "K_py", Finite, "N·m/V", "Thrust torque constant, yaw motor on pitch, `K_py`";
                k_yp: "K_yp", Finite, "N·m/V", "Thrust torque constant, pitch motor on yaw, `K_yp`";
                k_yy: "K_yy", Finite, "N·m/V", "Thrust torque constant, yaw motor on yaw, `K_yy`";
            }
            fixed {
                g: "g", Positive, "m/s²", "Gravitational acceleration `g`" default "default_gravity";
            }
        }
    };
}

/// The physical range of one plant parameter (checked by [`PlantParams::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamBound {
    /// Finite and `> 0` (inertias, mass, `g`).
    Positive,
    /// Finite and `>= 0` (length, frictions).
    NonNegative,
    /// Finite, of either sign (thrust constants).
    Finite,
}

impl ParamBound {
    /// Checks `value` against this bound; the error names `field`.
    pub fn check(self, field: &'static str, value: Real) -> Result<Real, ParamError> {
        match self {
            ParamBound::Positive => positive(field, value),
            ParamBound::NonNegative => non_negative(field, value),
            ParamBound::Finite => finite(field, value),
        }
    }
}

/// One entry of [`PlantParams::FIELDS`]: what the list of [`plant_fields!`] says of a
/// parameter, for tables and bindings that describe the parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlantField {
    /// The scenario-format name (`J_f`).
    pub name: &'static str,
    /// The SI unit (`kg·m²`).
    pub unit: &'static str,
    /// The physical range.
    pub bound: ParamBound,
    /// Whether [`PlantScale`] has a factor on it (all but `g`).
    pub scaled: bool,
    /// What it is.
    pub doc: &'static str,
}

macro_rules! define_plant_types {
    (
        scaled { $( $f:ident : $name:literal, $bound:ident, $unit:literal, $doc:literal; )* }
        fixed { $( $x:ident : $xname:literal, $xbound:ident, $xunit:literal, $xdoc:literal
                   default $xdefault:literal; )* }
    ) => {
        /// Physical parameters of the 2-DOF helicopter (Eq. 1–2, Table II).
        ///
        /// The serde names are those of the scenario format (`J_f`, `D_f`, `K_pp`, …); the
        /// fields, their units and ranges are listed once, in [`plant_fields!`].
        #[derive(Debug, Clone, Copy, PartialEq)]
        #[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
        #[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
        pub struct PlantParams {
            $(
                #[doc = concat!($doc, " (", $unit, ").")]
                #[cfg_attr(feature = "serde", serde(rename = $name))]
                pub $f: Real,
            )*
            $(
                #[doc = concat!($xdoc, " (", $xunit, ").")]
                #[cfg_attr(feature = "serde", serde(rename = $xname, default = $xdefault))]
                pub $x: Real,
            )*
        }

        /// Per-parameter scale factors of the true plant relative to the nominal model
        /// (1 = equal): one factor for each parameter of [`PlantParams`] but `g`.
        #[derive(Debug, Clone, Copy, PartialEq)]
        #[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
        #[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
        pub struct PlantScale {
            $(
                #[doc = concat!("Factor on `", $name, "`.")]
                #[cfg_attr(feature = "serde", serde(rename = $name))]
                pub $f: Real,
            )*
        }

        impl PlantParams {
            /// Every parameter, in the order of [`named`](Self::named).
            pub const FIELDS: [PlantField; [$($name,)* $($xname,)*].len()] = [
                $( PlantField { name: $name, unit: $unit, bound: ParamBound::$bound, scaled: true, doc: $doc }, )*
                $( PlantField { name: $xname, unit: $xunit, bound: ParamBound::$xbound, scaled: false, doc: $xdoc }, )*
            ];

            /// The eleven parameters with their scenario-format names (`J_f`, `J_d`, `l`, `m`,
            /// `D_f`, `D_d`, `K_pp`, `K_py`, `K_yp`, `K_yy`, `g`), in that order: one list for
            /// every binding or table that spells them out.
            pub fn named(&self) -> [(&'static str, Real); Self::FIELDS.len()] {
                [ $( ($name, self.$f), )* $( ($xname, self.$x), )* ]
            }

            /// Each field checked against its physical range, in the order of the fields.
            fn validate_fields(&self) -> Result<(), ParamError> {
                $( ParamBound::$bound.check($name, self.$f)?; )*
                $( ParamBound::$xbound.check($xname, self.$x)?; )*
                Ok(())
            }

            /// Multiplies each field by the matching factor of `scale` (uncertainty model of
            /// SPEC §1); `g` is kept.
            pub fn scaled(&self, scale: &PlantScale) -> PlantParams {
                PlantParams {
                    $( $f: self.$f * scale.$f, )*
                    $( $x: self.$x, )*
                }
            }
        }

        impl Default for PlantScale {
            fn default() -> Self {
                PlantScale { $( $f: 1.0, )* }
            }
        }

        impl PlantScale {
            /// The factors with their scenario-format names, in the order of
            /// [`PlantParams::named`] (without `g`).
            pub fn named(&self) -> [(&'static str, Real); [$($name,)*].len()] {
                [ $( ($name, self.$f), )* ]
            }

            /// Every factor must be finite and `> 0`.
            pub fn validate(&self) -> Result<(), ParamError> {
                $( positive($name, self.$f)?; )*
                Ok(())
            }

            /// The factors that take `nominal` to `target`, each computed by
            /// `factor(name, target value, nominal value)`; the first error is returned.
            pub fn try_between<E>(
                target: &PlantParams,
                nominal: &PlantParams,
                mut factor: impl FnMut(&'static str, Real, Real) -> Result<Real, E>,
            ) -> Result<PlantScale, E> {
                Ok(PlantScale { $( $f: factor($name, target.$f, nominal.$f)?, )* })
            }
        }
    };
}

plant_fields!(define_plant_types);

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
        self.validate_fields()?;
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
        self.inverse_model().yaw_inertia(libm::cos(theta))
    }

    /// The drift `G(q)` of Eq. 6 (with `cos θ` as in Eq. 1).
    #[inline]
    pub fn g_vec(&self, x: &State) -> Vec2 {
        let (s, c) = crate::math::sincos(x.q1[0]);
        let model = self.inverse_model();
        model.g_with(x, s, c, model.yaw_inertia(c))
    }

    /// The input gain `H(q)` of Eq. 7 (depends on θ only).
    #[inline]
    pub fn h_mat(&self, theta: Real) -> Mat2 {
        let model = self.inverse_model();
        model.h_with(model.yaw_inertia(libm::cos(theta)))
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
        self.inverse_model().g_vec_and_h_inv(x)
    }

    /// The state-independent part of [`g_vec_and_h_inv`](Self::g_vec_and_h_inv), computed
    /// once: what a controller keeps to invert the nominal model at every step.
    #[inline]
    pub fn inverse_model(&self) -> InverseModel {
        let ml2 = self.m * self.l * self.l;
        let jp = self.pitch_inertia();
        InverseModel {
            neg_mgl: -self.m * self.g * self.l,
            d_f: self.d_f,
            ml2,
            two_ml2: 2.0 * ml2,
            neg_d_d: -self.d_d,
            j_d: self.j_d,
            jp,
            h_pitch: [self.k_pp / jp, self.k_py / jp],
            k_yaw: [self.k_yp, self.k_yy],
        }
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
        self.with_input(u).accel(x)
    }

    /// The state-independent part of [`accel`](Self::accel) for an input `u` held fixed
    /// (over a sample period, Eq. 8's zero-order hold): products of parameters and the
    /// thrust torques `K u` of Eq. 1–2, computed once instead of at every evaluation of the
    /// right-hand side. [`HeldAccel::accel`] is bitwise [`accel`](Self::accel).
    #[inline(always)]
    pub fn with_input(&self, u: &Vec2) -> HeldAccel {
        let ml2 = self.m * self.l * self.l;
        HeldAccel {
            ml2,
            two_ml2: 2.0 * ml2,
            neg_mgl: -self.m * self.g * self.l,
            d_f: self.d_f,
            neg_d_d: -self.d_d,
            j_d: self.j_d,
            inv_jp: 1.0 / self.pitch_inertia(),
            torque: [
                self.k_pp * u[0] + self.k_py * u[1],
                self.k_yp * u[0] + self.k_yy * u[1],
            ],
        }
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
}

/// The accelerations of Eq. 1–2 for one held input: [`PlantParams::with_input`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldAccel {
    /// `m l²`.
    ml2: Real,
    /// `2 m l²`.
    two_ml2: Real,
    /// `−m g l`.
    neg_mgl: Real,
    /// `D_f`.
    d_f: Real,
    /// `−D_d`.
    neg_d_d: Real,
    /// `J_d`.
    j_d: Real,
    /// `1 / (J_f + m l²)`.
    inv_jp: Real,
    /// The thrust torques `K u` (pitch, yaw).
    torque: [Real; 2],
}

impl HeldAccel {
    /// `q̇2 = G(q) + H(q) u` at state `x` (Eq. 4 with ΔG = ΔH = 0), as torques times inverse
    /// inertias (see [`PlantParams::accel`]).
    #[inline(always)]
    pub fn accel(&self, x: &State) -> Vec2 {
        let (s, c) = crate::math::sincos(x.q1[0]);
        let (td, pd) = (x.q2[0], x.q2[1]);
        let ml2 = self.ml2;
        let inv_jy = 1.0 / (self.j_d + ml2 * c * c);
        let pitch = self.neg_mgl * c - self.d_f * td - ml2 * pd * pd * s * c + self.torque[0];
        let yaw = self.neg_d_d * pd + self.two_ml2 * pd * td * s * c + self.torque[1];
        Vec2::new(pitch * self.inv_jp, yaw * inv_jy)
    }
}

/// G(q) of Eq. 6 and H(θ)⁻¹ of Eq. 7 for a controller that inverts the nominal model
/// ([`PlantParams::inverse_model`]): the products of parameters, the pitch inertia and H's
/// first row (which does not depend on θ) are computed once. [`PlantParams::g_vec`],
/// [`PlantParams::h_mat`] and [`PlantParams::yaw_inertia`] are this model's formulas, so
/// [`InverseModel::g_vec_and_h_inv`] is bitwise theirs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseModel {
    /// `−m g l`.
    neg_mgl: Real,
    /// `D_f`.
    d_f: Real,
    /// `m l²`.
    ml2: Real,
    /// `2 m l²`.
    two_ml2: Real,
    /// `−D_d`.
    neg_d_d: Real,
    /// `J_d`.
    j_d: Real,
    /// The pitch inertia `J_f + m l²`.
    jp: Real,
    /// H's first row `[K_pp, K_py] / (J_f + m l²)` (Eq. 7).
    h_pitch: [Real; 2],
    /// `[K_yp, K_yy]`, H's second row times the yaw inertia.
    k_yaw: [Real; 2],
}

impl InverseModel {
    /// `G(q)` (Eq. 6) and `H(θ)⁻¹` (Eq. 7, `None` only for a singular thrust matrix), one
    /// sine and cosine of θ for both: bitwise [`PlantParams::g_vec`] and
    /// [`PlantParams::h_inv`].
    #[inline]
    pub fn g_vec_and_h_inv(&self, x: &State) -> (Vec2, Option<Mat2>) {
        let (s, c) = crate::math::sincos(x.q1[0]);
        let jy = self.yaw_inertia(c);
        (self.g_with(x, s, c, jy), self.h_with(jy).try_inverse())
    }

    /// The yaw inertia `J_d + m l² c²` for `c = cos θ`.
    #[inline]
    fn yaw_inertia(&self, c: Real) -> Real {
        self.j_d + self.ml2 * c * c
    }

    /// G of Eq. 6 from `s = sin θ`, `c = cos θ` and the yaw inertia `jy` at that θ.
    #[inline]
    fn g_with(&self, x: &State, s: Real, c: Real, jy: Real) -> Vec2 {
        let (td, pd) = (x.q2[0], x.q2[1]);
        let ml2 = self.ml2;
        Vec2::new(
            (self.neg_mgl * c - self.d_f * td - ml2 * pd * pd * s * c) / self.jp,
            (self.neg_d_d * pd + self.two_ml2 * pd * td * s * c) / jy,
        )
    }

    /// H of Eq. 7 from the yaw inertia `jy` at θ.
    #[inline]
    fn h_with(&self, jy: Real) -> Mat2 {
        Mat2::new(
            self.h_pitch[0],
            self.h_pitch[1],
            self.k_yaw[0] / jy,
            self.k_yaw[1] / jy,
        )
    }
}

impl Default for PlantParams {
    fn default() -> Self {
        PlantParams::paper()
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

    /// The thrust matrix must be invertible with some margin: a determinant below 10⁻¹²
    /// of the scale of its entries is refused (naming K_pp and K_yy), one above is kept.
    #[test]
    fn a_nearly_singular_thrust_matrix_is_refused_at_the_documented_margin() {
        // K = [[a, b], [b, b²/a + d]]: det = a·d exactly (a, b of an exact binary scale)
        let (a, b) = (0.001, 0.002);
        let scale = (a + b) * (b + b * b / a);
        for (rel, ok) in [(1e-10, true), (2e-12, true), (5e-13, false), (0.0, false)] {
            let d = rel * scale / a;
            let p = PlantParams {
                k_pp: a,
                k_py: b,
                k_yp: b,
                k_yy: b * b / a + d,
                ..PlantParams::paper()
            };
            match p.validate() {
                Ok(()) => assert!(ok, "det {rel:e} of the scale was accepted"),
                Err(e) => {
                    assert!(!ok, "det {rel:e} of the scale was refused: {e}");
                    assert_eq!(e.field(), "K_pp");
                    assert!(e.to_string().contains("K_yy"), "{e}");
                }
            }
        }
        // the presets and the thrust constants of either sign pass
        PlantParams::paper().validate().unwrap();
        PlantParams::quanser().validate().unwrap();
    }

    #[test]
    fn the_inertias_are_eq1_and_eq2_by_hand() {
        let p = PlantParams::quanser();
        let ml2 = 1.3872 * 0.186 * 0.186;
        assert!((p.pitch_inertia() - (0.0384 + ml2)).abs() < 1e-16);
        for theta in [0.0, 0.3, -1.1, core::f64::consts::FRAC_PI_2] {
            let c = libm::cos(theta);
            let want = 0.0432 + ml2 * c * c;
            assert!((p.yaw_inertia(theta) - want).abs() < 1e-16, "{theta}");
        }
        // the yaw inertia falls from J_d + m l² at θ = 0 to J_d at θ = ±π/2
        assert!(p.yaw_inertia(0.0) > p.yaw_inertia(1.0));
        assert!((p.yaw_inertia(core::f64::consts::FRAC_PI_2) - 0.0432).abs() < 1e-15);
    }

    #[test]
    fn the_presets_limits_and_state_arrays() {
        assert_eq!(PlantPreset::Paper.v_max(), [24.0, 24.0]);
        assert_eq!(PlantPreset::Quanser.v_max(), [24.0, 15.0]);
        assert_eq!(PlantPreset::Paper.params(), PlantParams::paper());
        assert_eq!(PlantPreset::Quanser.params(), PlantParams::quanser());
        let x = [0.1, -0.2, 0.3, -0.4];
        let s = State::from_array(x);
        assert_eq!((s.q1[0], s.q1[1], s.q2[0], s.q2[1]), (0.1, -0.2, 0.3, -0.4));
        assert_eq!(s.to_array(), x);
    }

    #[test]
    fn scale_factors_must_be_positive_and_try_between_recovers_them() {
        assert!(PlantScale::default().validate().is_ok());
        for bad in [0.0, -1.0, Real::NAN, Real::INFINITY] {
            let s = PlantScale {
                d_d: bad,
                ..PlantScale::default()
            };
            assert_eq!(s.validate().unwrap_err().field(), "D_d", "{bad}");
        }
        let nominal = PlantParams::paper();
        // powers of two: scaling and dividing back are exact
        let scale = PlantScale {
            j_f: 2.0,
            k_yp: 0.25,
            ..PlantScale::default()
        };
        let target = nominal.scaled(&scale);
        let back: Result<PlantScale, ()> =
            PlantScale::try_between(&target, &nominal, |_, t, n| Ok(t / n));
        assert_eq!(back.unwrap(), scale);
        let e: Result<PlantScale, &str> =
            PlantScale::try_between(&target, &nominal, |name, _, _| Err(name));
        assert_eq!(e.unwrap_err(), "J_f");
    }

    /// The one list of [`plant_fields!`] is what every generated item spells out: the names,
    /// their order and the scaled subset agree, and each bound is the one `validate` checks.
    #[test]
    fn one_list_of_fields() {
        let p = PlantParams::paper();
        let names: Vec<_> = p.named().iter().map(|(n, _)| *n).collect();
        let fields: Vec<_> = PlantParams::FIELDS.iter().map(|f| f.name).collect();
        assert_eq!(names, fields);
        assert_eq!(
            names,
            [
                "J_f", "J_d", "l", "m", "D_f", "D_d", "K_pp", "K_py", "K_yp", "K_yy", "g"
            ]
        );
        let scaled: Vec<_> = PlantParams::FIELDS
            .iter()
            .filter(|f| f.scaled)
            .map(|f| f.name)
            .collect();
        let scale: Vec<_> = PlantScale::default()
            .named()
            .iter()
            .map(|(n, _)| *n)
            .collect();
        assert_eq!(scaled, scale);
        assert!(PlantScale::default().named().iter().all(|(_, v)| *v == 1.0));
        // scaling by 2 doubles exactly the scaled fields
        let two = PlantScale::try_between::<()>(&p, &p, |_, _, _| Ok(2.0)).unwrap();
        for (f, ((_, a), (_, b))) in PlantParams::FIELDS
            .iter()
            .zip(p.named().iter().zip(p.scaled(&two).named().iter()))
        {
            assert_eq!(*b, if f.scaled { 2.0 * a } else { *a }, "{}", f.name);
        }
        // the bound of each field is what validate enforces, and the error names the field
        for (i, f) in PlantParams::FIELDS.iter().enumerate() {
            let bad = match f.bound {
                ParamBound::Positive => 0.0,
                ParamBound::NonNegative => -1.0,
                ParamBound::Finite => Real::NAN,
            };
            let mut values = p.named().map(|(_, v)| v);
            values[i] = bad;
            let q = PlantParams {
                j_f: values[0],
                j_d: values[1],
                l: values[2],
                m: values[3],
                d_f: values[4],
                d_d: values[5],
                k_pp: values[6],
                k_py: values[7],
                k_yp: values[8],
                k_yy: values[9],
                g: values[10],
            };
            assert_eq!(q.validate().unwrap_err().field(), f.name);
        }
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
