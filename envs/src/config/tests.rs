//! The env config's defaults and the errors its bad fields get.

use super::*;

#[test]
fn defaults_are_the_papers() {
    let config = EnvConfig::default();
    config.validate().unwrap();
    assert_eq!(config.control.kp, 40.0);
    assert_eq!(config.control.kd, 1.0);
    assert!((config.policy_dt() - 0.02).abs() < 1e-7);
    assert_eq!(config.max_episode_steps(), 1000);
}

#[test]
fn bad_field_is_named() {
    let error = EnvConfig::from_toml_str("[control]\nkp = -1.0\n").unwrap_err().to_string();
    assert!(error.contains("control.kp"), "{error}");
    let error = EnvConfig::from_toml_str("[commands]\nlin_vel_x = [1.0, -1.0]\n").unwrap_err().to_string();
    assert!(error.contains("commands.lin_vel_x"), "{error}");
}

#[test]
fn unknown_field_is_rejected() {
    let error = EnvConfig::from_toml_str("[control]\nkpp = 1.0\n").unwrap_err().to_string();
    assert!(error.contains("kpp"), "{error}");
}
