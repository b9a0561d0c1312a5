//! Invariants of the code operations (no ONNX Runtime needed).

use std::sync::Arc;

use mien_model::{CodeSpace, Codes, FactorPrior, Preset, RandomOptions};

fn space() -> Arc<CodeSpace> {
    CodeSpace::new(vec![
        FactorPrior {
            name: "identity".into(),
            mean: vec![1.0, -2.0, 0.5],
            std: vec![0.5, 1.0, 2.0],
        },
        FactorPrior {
            name: "expression".into(),
            mean: vec![0.0, 0.25],
            std: vec![1.0, 0.1],
        },
    ])
    .unwrap()
}

fn codes(s: &Arc<CodeSpace>, id: [f32; 3], exp: [f32; 2]) -> Codes {
    s.codes(vec![id.to_vec(), exp.to_vec()]).unwrap()
}

#[test]
fn interpolate_gives_the_ends_and_extrapolates() {
    let s = space();
    let a = codes(&s, [0.1, 0.2, 0.3], [1.7, -0.9]);
    let b = codes(&s, [-3.3, 7.1, 0.01], [0.3, 0.123]);
    assert_eq!(Codes::interpolate(&a, &b, 0.0).unwrap(), a);
    assert_eq!(Codes::interpolate(&a, &b, 1.0).unwrap(), b);
    let mid = Codes::interpolate(&a, &b, 0.5).unwrap();
    assert!((mid.factor("identity").unwrap()[0] - (-1.6)).abs() < 1e-6);
    let beyond = Codes::interpolate(&a, &b, 2.0).unwrap();
    assert!(
        (beyond.factor("expression").unwrap()[0] - (-1.1)).abs() < 1e-6,
        "2b − a"
    );
    let mut c = a.clone();
    c.interpolate_factor("expression", &b, 1.0).unwrap();
    assert_eq!(
        c.factor("expression").unwrap(),
        b.factor("expression").unwrap()
    );
    assert_eq!(c.factor("identity").unwrap(), a.factor("identity").unwrap());
    assert!(
        Codes::interpolate(&a, &b, f32::MAX).is_err(),
        "overflow to infinity is refused"
    );
}

#[test]
fn replace_takes_one_factor_only() {
    let s = space();
    let mut a = codes(&s, [0.1, 0.2, 0.3], [1.7, -0.9]);
    let b = codes(&s, [-3.3, 7.1, 0.01], [0.3, 0.123]);
    a.replace_factor("expression", &b).unwrap();
    assert_eq!(
        a.factor("expression").unwrap(),
        b.factor("expression").unwrap()
    );
    assert_eq!(a.factor("identity").unwrap(), &[0.1, 0.2, 0.3]);
    let e = a.replace_factor("pose", &b).unwrap_err();
    assert_eq!(
        e.to_string(),
        "unknown factor \"pose\"; the model has: identity, expression"
    );
}

#[test]
fn add_is_a_delta_from_the_prior_mean() {
    let s = space();
    let base = codes(&s, [0.1, 0.2, 0.3], [1.7, -0.9]);
    let mut a = base.clone();
    a.add_factor("expression", &s.prior_mean(), 1.0).unwrap();
    assert_eq!(a, base, "adding the mean adds nothing");
    let other = codes(&s, [9.0, 9.0, 9.0], [1.0, 0.75]);
    a.add_factor("expression", &other, 0.5).unwrap();
    let e = a.factor("expression").unwrap();
    assert!((e[0] - (1.7 + 0.5 * 1.0)).abs() < 1e-6);
    assert!((e[1] - (-0.9 + 0.5 * 0.5)).abs() < 1e-6);
    assert_eq!(
        a.factor("identity").unwrap(),
        base.factor("identity").unwrap()
    );
}

#[test]
fn presets_apply_with_intensity() {
    let s = space();
    let preset = Preset {
        name: "smile".into(),
        group: "emotion".into(),
        factor: "expression".into(),
        code: vec![2.0, 1.25],
        description: String::new(),
    };
    let mut c = codes(&s, [0.1, 0.2, 0.3], [5.0, 5.0]);
    c.apply_preset(&preset, 1.0).unwrap();
    assert_eq!(c.factor("expression").unwrap(), &[2.0, 1.25]);
    c.apply_preset(&preset, 0.0).unwrap();
    assert_eq!(
        c.factor("expression").unwrap(),
        &[0.0, 0.25],
        "intensity 0 = prior mean"
    );
    c.apply_preset(&preset, 0.5).unwrap();
    assert_eq!(c.factor("expression").unwrap(), &[1.0, 0.75]);
    assert_eq!(c.factor("identity").unwrap(), &[0.1, 0.2, 0.3]);
    let bad = Preset {
        factor: "viseme".into(),
        ..preset.clone()
    };
    assert!(
        c.apply_preset(&bad, 1.0)
            .unwrap_err()
            .to_string()
            .contains("viseme")
    );
    let nan = Preset {
        code: vec![f32::NAN, 0.0],
        ..preset
    };
    assert!(c.apply_preset(&nan, 1.0).is_err());
}

#[test]
fn random_is_seeded_and_follows_the_prior() {
    let s = space();
    let opts = RandomOptions {
        seed: 42,
        ..Default::default()
    };
    assert_eq!(s.random(&opts), s.random(&opts));
    assert_ne!(
        s.random(&opts),
        s.random(&RandomOptions { seed: 43, ..opts })
    );
    // Truncated at 3σ by default.
    for seed in 0..200 {
        assert!(s.random(&RandomOptions { seed, ..opts }).max_sigma() <= 3.0 + 1e-5);
    }
    // Sample statistics of the standardised values.
    let mut sum = 0.0f64;
    let mut sq = 0.0f64;
    let count = 4000;
    for seed in 0..count {
        let c = s.random(&RandomOptions {
            seed,
            truncate_sigma: None,
            ..opts
        });
        let z = (c.factor("identity").unwrap()[2] - 0.5) / 2.0;
        sum += z as f64;
        sq += (z * z) as f64;
    }
    let mean = sum / count as f64;
    let var = sq / count as f64 - mean * mean;
    assert!(
        mean.abs() < 0.08 && (var - 1.0).abs() < 0.1,
        "mean {mean} var {var}"
    );
    // sigma_scale 0 gives the mean; randomize_factor touches one factor.
    assert_eq!(
        s.random(&RandomOptions {
            sigma_scale: 0.0,
            ..opts
        }),
        s.prior_mean()
    );
    let mut c = s.prior_mean();
    c.randomize_factor("expression", &opts).unwrap();
    assert_eq!(
        c.factor("identity").unwrap(),
        s.prior_mean().factor("identity").unwrap()
    );
    assert_ne!(
        c.factor("expression").unwrap(),
        s.prior_mean().factor("expression").unwrap()
    );
}

#[test]
fn clamp_to_k_sigma() {
    let s = space();
    let mut c = codes(&s, [10.0, -2.0, -100.0], [0.5, 0.26]);
    c.clamp_sigma(2.0);
    assert_eq!(c.factor("identity").unwrap(), &[2.0, -2.0, -3.5]);
    assert_eq!(c.factor("expression").unwrap(), &[0.5, 0.26]);
    assert!(c.max_sigma() <= 2.0 + 1e-6);
    c.clamp_sigma(0.0);
    assert_eq!(c, s.prior_mean());
}

#[test]
fn codes_from_different_models_do_not_mix() {
    let s = space();
    let other = CodeSpace::new(vec![FactorPrior {
        name: "identity".into(),
        mean: vec![0.0; 3],
        std: vec![1.0; 3],
    }])
    .unwrap();
    let mut a = s.prior_mean();
    assert!(a.replace_factor("identity", &other.prior_mean()).is_err());
    assert!(Codes::interpolate(&a, &other.prior_mean(), 0.5).is_err());
    assert!(
        CodeSpace::new(vec![FactorPrior {
            name: "x".into(),
            mean: vec![0.0],
            std: vec![0.0]
        }])
        .is_err()
    );
}
