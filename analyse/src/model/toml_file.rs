//! Reading model files (TOML) and resolving `--model NAME|FILE.toml`.
use super::{builtin, Model, RegressionInput};
use std::path::Path;

/// Error of a model file or model name, naming the file, the key and the fix.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("cannot read model file {path}: {cause}")]
    Io {
        /// The model file.
        path: String,
        /// The OS error (in the message; not repeated as `Error::source`, which would print it
        /// twice in an error chain).
        cause: std::io::Error,
    },
    /// TOML syntax, unknown key or wrong type.
    #[error("model file {path}: {message}\n  fix: start from `fruitdem-analyse model write paper` and keep its keys")]
    Parse {
        /// The model file.
        path: String,
        /// The TOML parser's message (names the key and the line).
        message: String,
    },
    /// A key has a value that makes no sense.
    #[error("model file {path}: key `{key}`: {problem}\n  fix: {fix}")]
    Invalid {
        /// The model file (or `built-in`).
        path: String,
        /// The key.
        key: &'static str,
        /// What is wrong.
        problem: String,
        /// How to fix it.
        fix: &'static str,
    },
    /// Neither a built-in name nor an existing `.toml` file.
    #[error("unknown model `{0}`: use one of paper, energy, hertz-stress, regression, or a path to a model .toml file")]
    Unknown(String),
}

/// Parse and validate the text of a model file; `path` only names it in errors.
pub fn parse_model(text: &str, path: &str) -> Result<Model, ModelError> {
    let perr = |e: toml::de::Error| ModelError::Parse {
        path: path.into(),
        message: e.to_string().trim_end().to_string(),
    };
    // Read `kind` first, then deserialize the kind's own struct from the text with the `kind`
    // line blanked out (same length, so the parser's line and column stay right and its error
    // names the key).
    let table: toml::Table = toml::from_str(text).map_err(perr)?;
    let kind = match table.get("kind") {
        Some(toml::Value::String(k)) => k.clone(),
        Some(_) => {
            return Err(ModelError::Invalid {
                path: path.into(),
                key: "kind",
                problem: "is not a string".into(),
                fix: "write kind = \"regression\", \"energy\" or \"hertz-stress\"",
            })
        }
        None => {
            return Err(ModelError::Invalid {
                path: path.into(),
                key: "kind",
                problem: "is missing".into(),
                fix: "add kind = \"regression\", \"energy\" or \"hertz-stress\"",
            })
        }
    };
    let blanked: String = text
        .split_inclusive('\n')
        .map(|line| {
            let t = line.trim_start();
            let is_kind = t
                .strip_prefix("kind")
                .is_some_and(|r| r.trim_start().starts_with('='));
            if is_kind {
                line.chars()
                    .map(|c| if c == '\n' || c == '\r' { c } else { ' ' })
                    .collect()
            } else {
                line.to_string()
            }
        })
        .collect();
    let model = match kind.as_str() {
        "regression" => Model::Regression(toml::from_str(&blanked).map_err(perr)?),
        "energy" => Model::Energy(toml::from_str(&blanked).map_err(perr)?),
        "hertz-stress" => Model::HertzStress(toml::from_str(&blanked).map_err(perr)?),
        other => {
            return Err(ModelError::Invalid {
                path: path.into(),
                key: "kind",
                problem: format!("unknown kind `{other}`"),
                fix: "write kind = \"regression\", \"energy\" or \"hertz-stress\"",
            })
        }
    };
    validate(&model, path)?;
    Ok(model)
}

/// Read a model file.
pub fn load_model_file(path: &Path) -> Result<Model, ModelError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| ModelError::Io {
        path: shown.clone(),
        cause,
    })?;
    parse_model(&text, &shown)
}

/// Resolve `--model NAME|FILE.toml`: a built-in name, else a file path.
pub fn resolve(spec: &str) -> Result<Model, ModelError> {
    if let Some(m) = builtin::by_name(spec) {
        return Ok(m);
    }
    let p = Path::new(spec);
    if spec.ends_with(".toml") || p.exists() {
        return load_model_file(p);
    }
    Err(ModelError::Unknown(spec.into()))
}

fn check(
    ok: bool,
    path: &str,
    key: &'static str,
    problem: String,
    fix: &'static str,
) -> Result<(), ModelError> {
    if ok {
        Ok(())
    } else {
        Err(ModelError::Invalid {
            path: path.into(),
            key,
            problem,
            fix,
        })
    }
}

/// Check the values of a model (finite, positive where needed, consistent thresholds).
pub fn validate(model: &Model, path: &str) -> Result<(), ModelError> {
    check(
        !model.name().trim().is_empty(),
        path,
        "name",
        "is empty".into(),
        "give the model a short name, e.g. name = \"my-cultivar\"",
    )?;
    match model {
        Model::Regression(r) => {
            check(
                r.coefficient_a.is_finite(),
                path,
                "coefficient_a",
                format!("{} is not a finite number", r.coefficient_a),
                "write a finite number",
            )?;
            check(
                r.coefficient_b.is_finite(),
                path,
                "coefficient_b",
                format!("{} is not a finite number", r.coefficient_b),
                "write a finite number",
            )?;
            let force = r.input == RegressionInput::PeakForceN;
            if force {
                check(
                    r.threshold_j.is_none(),
                    path,
                    "threshold_j",
                    "is an energy threshold but the input is peak_force_n".into(),
                    "use threshold_n (newtons) for a force input",
                )?;
                if let Some(t) = r.threshold_n {
                    check(
                        t.is_finite() && t >= 0.0,
                        path,
                        "threshold_n",
                        format!("{t} must be finite and >= 0"),
                        "write a force in newtons, e.g. threshold_n = 28.5",
                    )?;
                }
            } else {
                check(
                    r.threshold_n.is_none(),
                    path,
                    "threshold_n",
                    "is a force threshold but the input is an energy".into(),
                    "use threshold_j (joules) for an energy input",
                )?;
                if let Some(t) = r.threshold_j {
                    check(
                        t.is_finite() && t >= 0.0,
                        path,
                        "threshold_j",
                        format!("{t} must be finite and >= 0"),
                        "write an energy in joules, e.g. threshold_j = 0.01",
                    )?;
                }
            }
            check(
                (0.0..=1.0).contains(&r.apple_apple_energy_share),
                path,
                "apple_apple_energy_share",
                format!("{} is outside [0, 1]", r.apple_apple_energy_share),
                "write a fraction between 0 and 1 (0.5 for equal apples)",
            )?;
            check(
                !(r.output == super::RegressionOutput::VolumeMm3
                    && r.diameter == super::DiameterRule::Contact),
                path,
                "diameter",
                "\"contact\" needs output = \"depth_mm\"".into(),
                "use diameter = \"none\" with a volume output",
            )?;
        }
        Model::Energy(e) => {
            check(
                e.susceptibility_m3_per_j.is_finite() && e.susceptibility_m3_per_j > 0.0,
                path,
                "susceptibility_m3_per_j",
                format!("{} must be finite and > 0", e.susceptibility_m3_per_j),
                "write the bruise volume per joule in m^3/J, e.g. 1e-6",
            )?;
            check(
                e.threshold_energy_j.is_finite() && e.threshold_energy_j >= 0.0,
                path,
                "threshold_energy_j",
                format!("{} must be finite and >= 0", e.threshold_energy_j),
                "write an energy in joules, e.g. 0.01",
            )?;
            check(
                (0.0..=1.0).contains(&e.apple_apple_energy_share),
                path,
                "apple_apple_energy_share",
                format!("{} is outside [0, 1]", e.apple_apple_energy_share),
                "write a fraction between 0 and 1 (0.5 for equal apples)",
            )?;
        }
        Model::HertzStress(h) => {
            check(
                h.failure_stress_pa.is_finite() && h.failure_stress_pa > 0.0,
                path,
                "failure_stress_pa",
                format!("{} must be finite and > 0", h.failure_stress_pa),
                "write a stress in pascals, e.g. failure_stress_pa = 290000.0",
            )?;
        }
    }
    Ok(())
}
