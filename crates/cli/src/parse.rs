//! Value parsers of the command line. Their errors leave out the option: `usage_error` in main.rs
//! puts its name in front (`--mu: ...`).

use lgrhp_ocp::FrictionModel;
use lgrhp_rhp::WarmStart;

/// A friction coefficient to plan or check with: a number in (0, 1].
pub fn mu(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|m| m.is_finite() && *m > 0.0 && *m <= 1.0)
        .ok_or_else(|| format!("`{v}` is not a friction coefficient in (0, 1]"))
}

/// A finite number above 0.
pub fn positive(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s > 0.0)
        .ok_or_else(|| format!("`{v}` is not a positive number"))
}

/// Any number.
pub fn number(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .map_err(|_| format!("`{v}` is not a number"))
}

/// A count or index, 0 allowed.
pub fn non_negative(v: &str) -> Result<usize, String> {
    v.parse::<usize>()
        .map_err(|_| format!("`{v}` is not a non-negative integer"))
}

/// A count, index or seed, 0 allowed (the wording of `dataset` and `train`).
pub fn integer(v: &str) -> Result<usize, String> {
    v.parse::<usize>()
        .map_err(|_| format!("`{v}` is not an integer"))
}

/// A seed of the training options.
pub fn seed(v: &str) -> Result<u64, String> {
    v.parse::<u64>()
        .map_err(|_| format!("`{v}` is not an integer"))
}

/// A count above 0.
pub fn positive_int(v: &str) -> Result<usize, String> {
    v.parse::<usize>()
        .ok()
        .filter(|n| *n > 0)
        .ok_or_else(|| format!("`{v}` is not a positive integer"))
}

/// A friction model.
pub fn friction(v: &str) -> Result<FrictionModel, String> {
    v.parse()
}

/// The name of a friction model, checked (the episode configuration keeps the name).
pub fn friction_name(v: &str) -> Result<String, String> {
    friction(v).map(|_| v.to_string())
}

/// The name of a solver preset, checked.
pub fn preset_name(v: &str) -> Result<String, String> {
    match lgrhp_sqp::SqpSettings::preset(v) {
        Some(_) => Ok(v.to_string()),
        None => Err(format!(
            "unknown preset '{v}': expected realtime, offline or data"
        )),
    }
}

/// A warm start.
pub fn warm(v: &str) -> Result<WarmStart, String> {
    v.parse()
}

/// LG-RHP's timing slack, in (0, 1).
pub fn slack(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s > 0.0 && *s < 1.0)
        .ok_or_else(|| format!("`{v}` is not a number in (0, 1)"))
}

/// LG-RHP's terminal viability τ (s): 0 (none) or a time the formulation allows.
pub fn viability(v: &str) -> Result<f64, String> {
    use lgrhp_ocp::robot::{terminal_viability_ok, MAX_TERMINAL_VIABILITY_S};
    v.parse::<f64>()
        .ok()
        .filter(|&s| s == 0.0 || terminal_viability_ok(s))
        .ok_or_else(|| {
            format!("`{v}` is not a time in (0, {MAX_TERMINAL_VIABILITY_S}] s (0: none)")
        })
}

/// The horizon of LG-RHP's rescue (0: none).
pub fn rescue(v: &str) -> Result<usize, String> {
    v.parse::<usize>()
        .map_err(|_| format!("`{v}` is not a number of steps (0: none)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds() {
        assert_eq!(mu("1"), Ok(1.0));
        assert!(mu("0").is_err() && mu("1.5").is_err() && mu("NaN").is_err());
        assert!(slack("1").is_err() && slack("0.5").is_ok());
        assert!(positive("0").is_err() && positive("inf").is_err());
        assert!(positive_int("0").is_err() && non_negative("0").is_ok());
        assert!(viability("0").is_ok() && viability("-1").is_err());
        assert!(preset_name("data").is_ok() && preset_name("fast").is_err());
        assert!(friction_name("cone").is_ok() && friction_name("ice").is_err());
    }
}
