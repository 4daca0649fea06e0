//! The range checks every config of the project validates with: each names the field at fault and
//! says what the value must be.

use std::fmt::Display;

use crate::error::{invalid, Result};

/// `value` must be finite and above zero.
pub fn positive<T: Into<f64> + Display + Copy>(field: &str, value: T) -> Result<()> {
    let number: f64 = value.into();
    if number.is_finite() && number > 0.0 {
        return Ok(());
    }
    Err(invalid(field, format!("must be a positive number, got {value}")))
}

/// `value` must be finite and zero or above.
pub fn non_negative<T: Into<f64> + Display + Copy>(field: &str, value: T) -> Result<()> {
    let number: f64 = value.into();
    if number.is_finite() && number >= 0.0 {
        return Ok(());
    }
    Err(invalid(field, format!("must be a non-negative number, got {value}")))
}

/// `value` must be finite and within `[low, high]`.
pub fn within<T: Into<f64> + Display + Copy>(field: &str, value: T, low: f64, high: f64) -> Result<()> {
    let number: f64 = value.into();
    if number.is_finite() && (low..=high).contains(&number) {
        return Ok(());
    }
    Err(invalid(field, format!("must be in [{low}, {high}], got {value}")))
}

/// `value` must be a fraction in (0, 1].
pub fn fraction<T: Into<f64> + Display + Copy>(field: &str, value: T) -> Result<()> {
    let number: f64 = value.into();
    if number > 0.0 && number <= 1.0 {
        return Ok(());
    }
    Err(invalid(field, format!("must be in (0, 1], got {value}")))
}

/// `value` must be `[low, high]`, both finite, with low <= high.
pub fn range<T: Into<f64> + std::fmt::Debug + Copy>(field: &str, value: [T; 2]) -> Result<()> {
    let [low, high]: [f64; 2] = [value[0].into(), value[1].into()];
    if low.is_finite() && high.is_finite() && low <= high {
        return Ok(());
    }
    Err(invalid(field, format!("must be [low, high] with low <= high, got {value:?}")))
}

/// A count that must be at least 1.
pub fn at_least_one(field: &str, value: usize) -> Result<()> {
    if value >= 1 {
        return Ok(());
    }
    Err(invalid(field, "must be at least 1"))
}

/// A list of layer sizes that must hold at least one layer, none of size 0.
pub fn layers(field: &str, sizes: &[usize]) -> Result<()> {
    if !sizes.is_empty() && sizes.iter().all(|size| *size > 0) {
        return Ok(());
    }
    Err(invalid(field, format!("needs at least one hidden layer and no layer of size 0, got {sizes:?}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_check_names_its_field_and_passes_the_edges() {
        assert!(positive("a.b", 1e-9f32).is_ok());
        assert!(positive("a.b", 0.0f64).unwrap_err().to_string().contains("`a.b`"));
        assert!(positive("a.b", f64::NAN).is_err());
        assert!(non_negative("c", 0.0f32).is_ok() && non_negative("c", -1e-9f64).is_err());
        assert!(within("d", 1.0f32, 0.0, 1.0).is_ok() && within("d", 1.01f32, 0.0, 1.0).is_err());
        assert!(fraction("e", 1.0f64).is_ok() && fraction("e", 0.0f64).is_err());
        assert!(range("f", [1.0f32, 1.0]).is_ok() && range("f", [2.0f32, 1.0]).is_err());
        assert!(at_least_one("g", 1).is_ok() && at_least_one("g", 0).unwrap_err().to_string().contains("`g`"));
        assert!(layers("h", &[8]).is_ok() && layers("h", &[]).is_err() && layers("h", &[8, 0]).is_err());
    }
}
