//! The built-in models and their commented TOML form (`fruitdem-analyse model write NAME`).
use super::{
    DepthRule, DiameterRule, Energy, HertzStress, Model, Regression, RegressionForm,
    RegressionInput, RegressionOutput,
};

/// Names of the built-in models, in the order `model list` prints them.
pub const NAMES: [&str; 4] = ["paper", "energy", "hertz-stress", "regression"];

/// The paper's Jonagold model (Van Zeebroeck et al. 2006): BDE (mm) = 5.67·ln(PF / 1 N) − 18.99,
/// zero below PF = 28.5 N; diameter D = 2·√(R*·δ) at the peak (ours).
pub fn paper() -> Model {
    Model::Regression(Regression {
        name: "paper".into(),
        input: RegressionInput::PeakForceN,
        form: RegressionForm::Log,
        coefficient_a: 5.67,
        coefficient_b: -18.99,
        output: RegressionOutput::DepthMm,
        threshold_n: Some(28.5),
        threshold_j: None,
        diameter: DiameterRule::Contact,
        apple_apple_energy_share: 0.5,
    })
}

/// Absorbed-energy volume model BV = S_E·max(0, E_abs − E_th).
///
/// The coefficients are (ours, illustrative, not calibrated): S_E = 1e-6 m³/J (1 cm³ per J)
/// and E_th = 0.01 J. No published default for our contact energies is known to us; calibrate
/// them for your cultivar and write them in a model file.
pub fn energy() -> Model {
    Model::Energy(Energy {
        name: "energy".into(),
        susceptibility_m3_per_j: 1.0e-6,
        threshold_energy_j: 0.01,
        include_plastic_work: true,
        apple_apple_energy_share: 0.5,
    })
}

/// Hertz contact-stress model with σ_f = 0.29 MPa (static failure stress of apple flesh,
/// physics.md §7) and the spherical-cap depth rule (ours).
pub fn hertz_stress() -> Model {
    Model::HertzStress(HertzStress {
        name: "hertz-stress".into(),
        failure_stress_pa: 0.29e6,
        depth_rule: DepthRule::SphericalCap,
    })
}

/// A template regression: the paper's coefficients as a linear-in-ln form without a diameter,
/// meant to be edited (it is the paper model without bruise diameter).
pub fn regression_template() -> Model {
    Model::Regression(Regression {
        name: "regression".into(),
        input: RegressionInput::PeakForceN,
        form: RegressionForm::Log,
        coefficient_a: 5.67,
        coefficient_b: -18.99,
        output: RegressionOutput::DepthMm,
        threshold_n: Some(28.5),
        threshold_j: None,
        diameter: DiameterRule::None,
        apple_apple_energy_share: 0.5,
    })
}

/// The built-in model called `name`.
pub fn by_name(name: &str) -> Option<Model> {
    match name {
        "paper" => Some(paper()),
        "energy" => Some(energy()),
        "hertz-stress" => Some(hertz_stress()),
        "regression" => Some(regression_template()),
        _ => None,
    }
}

/// The commented TOML text of the built-in model `name` (it parses back to [`by_name`]).
pub fn toml_text(name: &str) -> Option<&'static str> {
    match name {
        "paper" => Some(PAPER_TOML),
        "energy" => Some(ENERGY_TOML),
        "hertz-stress" => Some(HERTZ_TOML),
        "regression" => Some(REGRESSION_TOML),
        _ => None,
    }
}

const PAPER_TOML: &str = r#"# fruitdem-analyse bruise model: the paper's Jonagold bruise-depth regression.
# Van Zeebroeck et al. (2006), Postharvest Biol. Technol. 41:85-91:
#   BDE [mm] = 5.67 * ln(PF [N]) - 18.99, zero below PF = 28.5 N.
# Every peak of the normal force is an impact.
kind = "regression"
name = "paper"
# peak_force_n | dissipated_energy_j | absorbed_energy_j (dissipated + plastic work)
input = "peak_force_n"
# log: y = a*ln(x) + b | power: y = a*x^b | linear: y = a*x + b
form = "log"
coefficient_a = 5.67
coefficient_b = -18.99
# depth_mm | volume_mm3
output = "depth_mm"
# impacts with PF below this cause no bruise (use threshold_j for energy inputs)
threshold_n = 28.5
# none | contact: D = 2*sqrt(R* * delta) at the peak (ours; the paper has no D regression);
# with a diameter, BV = (pi/6)*d*D^2 and BS = pi*(D/2)*d
diameter = "contact"
# share of an apple-apple contact's energy given to each apple (energy inputs only; ours)
apple_apple_energy_share = 0.5
"#;

const ENERGY_TOML: &str = r#"# fruitdem-analyse bruise model: absorbed-energy bruise volume.
#   BV = S_E * max(0, E_abs - E_th), one impact per contact (ContactEnd), located at the
#   contact's largest peak.
# COEFFICIENTS ARE (ours, illustrative, not calibrated): no published default is known to us.
# Calibrate S_E and E_th for your cultivar before drawing conclusions.
kind = "energy"
name = "energy"
# S_E: m^3 of bruise per joule absorbed (1e-6 m^3/J = 1 cm^3/J)
susceptibility_m3_per_j = 1e-6
# E_th: energy below which a contact causes no bruise
threshold_energy_j = 0.01
# E_abs = dissipated_energy_j (+ plastic_work_j when true)
include_plastic_work = true
# share of an apple-apple contact's energy given to each apple (ours; exact for equal apples)
apple_apple_energy_share = 0.5
"#;

const HERTZ_TOML: &str = r#"# fruitdem-analyse bruise model: Hertz contact stress (physics.md section 7).
#   a = sqrt(R* * delta) at the peak, p0 = 3*PF/(2*pi*a^2);
#   bruised where p0 > sigma_f, diameter D = 2*a*sqrt(1 - (sigma_f/p0)^2).
kind = "hertz-stress"
name = "hertz-stress"
# sigma_f: failure stress of the flesh (about 0.29 MPa static for apple flesh)
failure_stress_pa = 290000.0
# spherical_cap (ours): depth = height of the cap of the apple (radius R) under a chord of
# length D, d = R - sqrt(R^2 - (D/2)^2); then BV = (pi/6)*d*D^2, BS = pi*(D/2)*d
depth_rule = "spherical_cap"
"#;

const REGRESSION_TOML: &str = r#"# fruitdem-analyse bruise model: a generic regression to edit.
# y = f(x) with x the input and y the output; impacts below the threshold cause no bruise.
kind = "regression"
name = "regression"
# peak_force_n | dissipated_energy_j | absorbed_energy_j (dissipated + plastic work)
input = "peak_force_n"
# log: y = a*ln(x) + b | power: y = a*x^b | linear: y = a*x + b
form = "log"
coefficient_a = 5.67
coefficient_b = -18.99
# depth_mm | volume_mm3
output = "depth_mm"
# threshold_n for force inputs, threshold_j for energy inputs
threshold_n = 28.5
# none | contact: D = 2*sqrt(R* * delta) at the peak (ours), for depth outputs
diameter = "none"
# share of an apple-apple contact's energy given to each apple (energy inputs only; ours)
apple_apple_energy_share = 0.5
"#;
