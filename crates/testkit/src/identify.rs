//! What the identification tests (the study's and the CLI's) share.

/// True-plant scale factors of the identification tests' synthetic records, by parameter
/// name: every estimated parameter off its nominal (Quanser) value by 5–10 %.
pub const TRUE_PLANT_SCALE: [(&str, f64); 8] = [
    ("J_f", 1.08),
    ("D_f", 0.9),
    ("K_pp", 1.05),
    ("K_py", 0.9),
    ("J_d", 0.93),
    ("D_d", 1.1),
    ("K_yp", 1.1),
    ("K_yy", 0.95),
];
