//! Bad input to OE/ARX identification gets a typed error, never a panic or a silent answer.

use forcefuse::ident::{
    IdentError, OeOptions, OeOrders, arx, compare, fit_percent, oe, simulate, simulate_tf,
};

/// A well-posed record: ±1 input switching every 7 samples through a stable 3rd-order system.
fn good_record(n: usize) -> (Vec<f64>, Vec<f64>) {
    let u: Vec<f64> = (0..n)
        .map(|k| if (k / 7) % 3 == 1 { -1.0 } else { 1.0 })
        .collect();
    let b = [0.0, 0.2, 0.1, -0.05];
    let f = [1.0, -1.1, 0.18, 0.135];
    let mut y = vec![0.0; n];
    simulate_tf(&b, &f, &u, &mut y).expect("valid model");
    // Deterministic small disturbance so the fit is not exact.
    for (k, v) in y.iter_mut().enumerate() {
        *v += 1e-3 * ((k as f64) * 1.7).sin();
    }
    (u, y)
}

fn fit(u: &[f64], y: &[f64], nb: usize, nf: usize, nk: usize) -> Result<(), IdentError> {
    oe(u, y, OeOrders::new(nb, nf, nk), &OeOptions::default()).map(|_| ())
}

#[test]
fn good_record_fits() {
    let (u, y) = good_record(300);
    let model = oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).expect("fit");
    assert!(model.fit_percent > 99.0, "fit {}", model.fit_percent);
    assert_eq!(model.std_dev.len(), 6);
    assert!(model.std_dev.iter().all(|s| s.is_finite() && *s > 0.0));
    assert_eq!(model.orders(), OeOrders::new(3, 3, 1));
}

#[test]
fn nan_and_inf_are_rejected_with_position() {
    let (mut u, mut y) = good_record(300);
    u[17] = f64::NAN;
    match fit(&u, &y, 3, 3, 1) {
        Err(IdentError::NonFinite {
            signal: "u",
            index: 17,
            ..
        }) => {}
        other => panic!("expected NonFinite u[17], got {other:?}"),
    }
    u[17] = 1.0;
    y[250] = f64::INFINITY;
    match fit(&u, &y, 3, 3, 1) {
        Err(IdentError::NonFinite {
            signal: "y",
            index: 250,
            ..
        }) => {}
        other => panic!("expected NonFinite y[250], got {other:?}"),
    }
    assert!(matches!(
        arx(&u, &y, 3, 3, 1),
        Err(IdentError::NonFinite { .. })
    ));
    assert!(matches!(
        fit_percent(&y, &u),
        Err(IdentError::NonFinite { .. })
    ));
}

#[test]
fn mismatched_lengths_are_rejected() {
    let (u, y) = good_record(300);
    assert!(matches!(
        fit(&u, &y[..299], 3, 3, 1),
        Err(IdentError::LengthMismatch {
            got: 299,
            expected: 300,
            ..
        })
    ));
    let model = oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).expect("fit");
    assert!(matches!(
        compare(&model, &u, &y[..10]),
        Err(IdentError::LengthMismatch { .. })
    ));
    let mut out = vec![0.0; 5];
    assert!(matches!(
        simulate_tf(&model.b, &model.f, &u, &mut out),
        Err(IdentError::LengthMismatch { .. })
    ));
}

#[test]
fn orders_the_data_cannot_support_are_rejected() {
    let (u, y) = good_record(30);
    match fit(&u, &y, 10, 10, 1) {
        Err(IdentError::TooFewSamples {
            samples: 30,
            parameters: 20,
            required,
            ..
        }) => {
            assert!(required > 30)
        }
        other => panic!("expected TooFewSamples, got {other:?}"),
    }
    assert!(matches!(
        fit(&u, &y, 0, 3, 1),
        Err(IdentError::InvalidModel(_))
    ));
    assert!(matches!(
        fit(&[], &[], 3, 3, 1),
        Err(IdentError::TooFewSamples { .. })
    ));
}

#[test]
fn constant_or_zero_input_has_no_excitation() {
    let (_, y) = good_record(300);
    let constant = vec![0.7; 300];
    assert!(matches!(
        fit(&constant, &y, 3, 3, 1),
        Err(IdentError::NoExcitation(_))
    ));
    let zero = vec![0.0; 300];
    assert!(matches!(
        fit(&zero, &y, 3, 3, 1),
        Err(IdentError::NoExcitation(_))
    ));
    assert!(matches!(
        arx(&zero, &y, 3, 3, 1),
        Err(IdentError::NoExcitation(_))
    ));
}

#[test]
fn constant_output_is_rejected() {
    let (u, _) = good_record(300);
    let y = vec![0.0; 300];
    assert!(matches!(
        fit(&u, &y, 3, 3, 1),
        Err(IdentError::ConstantOutput)
    ));
    assert!(matches!(
        fit_percent(&y, &y),
        Err(IdentError::ConstantOutput)
    ));
}

#[test]
fn over_parameterised_noise_free_data_is_not_identifiable() {
    // First-order system, noise-free, fitted with OE(3,3,1): pole-zero cancellations.
    let (u, _) = good_record(300);
    let mut y = vec![0.0; 300];
    simulate_tf(&[0.0, 0.5], &[1.0, -0.8], &u, &mut y).expect("valid model");
    assert!(matches!(
        fit(&u, &y, 3, 3, 1),
        Err(IdentError::NotIdentifiable(_))
    ));
}

#[test]
fn invalid_models_and_options_are_rejected() {
    let (u, y) = good_record(300);
    let mut model = oe(&u, &y, OeOrders::new(3, 3, 1), &OeOptions::default()).expect("fit");
    model.f[0] = 0.0;
    assert!(matches!(
        simulate(&model, &u),
        Err(IdentError::InvalidModel(_))
    ));
    model.f[0] = 1.0;
    model.b[2] = f64::NAN;
    assert!(matches!(
        simulate(&model, &u),
        Err(IdentError::NonFinite { signal: "b", .. })
    ));
    let bad = OeOptions {
        gradient_tol: f64::NAN,
        ..OeOptions::default()
    };
    assert!(matches!(
        oe(&u, &y, OeOrders::new(3, 3, 1), &bad),
        Err(IdentError::InvalidOptions(_))
    ));
}

#[test]
fn max_iterations_is_reported_not_hidden() {
    let (u, y) = good_record(300);
    let opts = OeOptions {
        max_iterations: 0,
        ..OeOptions::default()
    };
    let model = oe(&u, &y, OeOrders::new(3, 3, 1), &opts).expect("fit");
    assert_eq!(model.iterations, 0);
    assert_eq!(
        model.stop_reason,
        forcefuse::ident::StopReason::MaxIterations
    );
}
