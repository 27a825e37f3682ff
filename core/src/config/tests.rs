//! Setting keys, profiles and the JSON round trip of a config.

use super::*;

#[test]
fn set_names_the_key_on_every_kind_of_error() {
    let mut c = Config::default();
    let err = c.set("pp", &Value::Float(0.3)).expect_err("unknown");
    assert_eq!(err.key, "pp");
    let err = c.set("p", &Value::String("x".into())).expect_err("type");
    assert_eq!(err, ConfigError::new("p", "expected a number, found a string"));
    let err = c.set("step", &Value::String("two".into())).expect_err("name");
    assert!(err.message.contains("\"inv_lmax\" | \"one\""), "{err}");
    let err = c.set("attack.nope", &Value::Integer(1)).expect_err("attack key");
    assert_eq!(err.key, "attack.nope");
    c.set("attack.onset", &Value::Integer(30)).expect("ok");
    assert_eq!(c.attack.onset, 30);
}

#[test]
fn assignments_parse_numbers_arrays_and_bare_words() {
    assert_eq!(parse_assignment("p=0.3").expect("ok"), ("p".into(), Value::Float(0.3)));
    assert_eq!(parse_assignment("step=one").expect("ok").1, Value::String("one".into()));
    let (_, v) = parse_assignment("target_velocity=[1, 2, 3.5]").expect("ok");
    let mut c = Config::default();
    c.set("target_velocity", &v).expect("ok");
    assert_eq!(c.target_velocity, [1.0, 2.0, 3.5]);
    assert!(parse_assignment("novalue").is_err());
}

#[test]
fn a_config_survives_json() {
    let mut c = Config::default();
    c.apply_profile(Profile::Literal);
    c.target_start = Some([1.0, 2.0, 3.0]);
    c.attack.victim_ids = vec![3, 5];
    c.attack.levels = vec![Level::LOW, Level(7.5)];
    c.attack.direction = Direction::Fixed([0.0, 1.0, 0.0]);
    let back = Config::from_json(&serde_json::to_value(&c).expect("json")).expect("valid");
    assert_eq!(back, c);
    let mut d = Config::default();
    d.attack.direction = Direction::PerEpisode;
    assert_eq!(Config::from_json(&serde_json::to_value(&d).expect("json")).expect("valid"), d);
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
