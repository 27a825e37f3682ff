//! Reading keys, profiles and the JSON round trip of a config.

use super::*;
use serde_json::json;

fn read(keys: serde_json::Value) -> Result<Config, ConfigError> {
    Config::from_keys(&keys)
}

#[test]
fn errors_name_the_key_on_every_kind_of_error() {
    let err = read(json!({"pp": 0.3})).expect_err("unknown");
    assert!(err.key == "pp" && err.message.starts_with("unknown key `pp`; the keys here are `agents`, `p`,"), "{err}");
    assert_eq!(
        read(json!({"p": "x"})).expect_err("type"),
        ConfigError::new("p", "expected a number, found string \"x\"")
    );
    let err = read(json!({"step": "two"})).expect_err("name");
    assert!(err.key == "step" && err.message.contains("`inv_lmax` or `one`"), "{err}");
    assert_eq!(read(json!({"attack": {"nope": 1}})).expect_err("attack key").key, "attack.nope");
    let err = read(json!({"attack": {"onset": -1}})).expect_err("negative");
    assert!(err.key == "attack.onset" && err.message.contains("whole number"), "{err}");
    let err = read(json!({"attack": {"levels": ["low", "huge"]}})).expect_err("level");
    assert!(err.key == "attack.levels[1]" && err.message.contains("\"low\""), "{err}");
    assert_eq!(read(json!({"attack": {"direction": [0, 0, 0]}})).expect_err("zero").key, "attack.direction");
    assert_eq!(
        read(json!({"target_velocity": [1, 2]})).expect_err("length"),
        ConfigError::new("target_velocity", "expected [x, y, z], found 2 values")
    );
    assert_eq!(read(json!({"attack": {"onset": 30}})).expect("valid").attack.onset, 30);
}

#[test]
fn numbers_read_as_the_key_needs_them() {
    let c = read(json!({"p": 1, "target_velocity": [1, 2, 3.5], "attack": {"levels": ["medium", 4, 7.5], "direction": "per_episode"}}))
        .expect("valid");
    assert_eq!((c.p, c.target_velocity), (1.0, [1.0, 2.0, 3.5]));
    assert_eq!(c.attack.levels, [Level::MEDIUM, Level(4.0), Level(7.5)]);
    assert_eq!(c.attack.direction, Direction::PerEpisode);
    assert_eq!(read(json!({"rounds": 2.5})).expect_err("fraction").key, "rounds");
}

#[test]
fn a_non_finite_number_is_refused_by_validate_naming_the_key() {
    let mut c = Config::default();
    c.target_velocity[1] = f64::NAN;
    assert_eq!(c.validate().expect_err("NaN").key, "target_velocity");
    let mut c = Config::default();
    c.attack.direction = Direction::Fixed([1.0, f64::INFINITY, 0.0]);
    assert_eq!(c.validate().expect_err("inf").key, "attack.direction");
    let mut c = Config::default();
    c.faults.loss = f64::NAN;
    assert_eq!(c.validate().expect_err("NaN").key, "faults.loss");
}

#[test]
fn a_config_survives_json() {
    let mut c = Config::default();
    c.apply_profile(Profile::Literal);
    c.target_start = Some([1.0, 2.0, 3.0]);
    c.attack.victim_ids = vec![3, 5];
    c.attack.levels = vec![Level::LOW, Level(7.5)];
    c.attack.direction = Direction::Fixed([0.0, 1.0, 0.0]);
    c.faults.loss_ranges = Some(0.25);
    c.faults.silent = vec![crate::faults::Silence { agent: 2, ticks: [3, 4] }];
    let back = Config::from_keys(serde_json::to_value(&c).expect("json")).expect("valid");
    assert_eq!(back, c);
    let mut d = Config::default();
    d.attack.direction = Direction::PerEpisode;
    assert_eq!(Config::from_keys(serde_json::to_value(&d).expect("json")).expect("valid"), d);
}

#[test]
fn literal_profile_presets_and_validation() {
    let mut c = Config::default();
    c.apply_profile(Profile::Literal);
    assert!(!c.row_norm);
    assert_eq!((c.step, c.beta, c.rho_mode, c.statistic), (Step::One, 0.0, RhoMode::Paper, Statistic::Norm));
    assert!(c.validate().is_ok());
    c.rounds = 2;
    c.diameter_bound = 3;
    assert_eq!(c.validate().expect_err("D > L").key, "diameter_bound");
}
