//! Figures render to real PNGs with the embedded font; bad input is refused with typed errors.

use std::collections::HashSet;
use std::path::PathBuf;

use forcefuse::metrics::psd_welch;
use forcefuse::report::{Colour, Figure, LegendPosition, Panel, ReportError, Series};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcefuse-report-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A figure shaped like the paper's Fig. 3/5: forces with phases, acceleration with a gap,
/// a log-scale PSD and a position panel with a dashed reference.
fn sample_figure() -> Figure {
    let h = 0.004;
    let t: Vec<f64> = (0..1500).map(|k| k as f64 * h).collect();
    let t_on = 2.5;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, 0.8).unwrap();
    let truth: Vec<f64> = t
        .iter()
        .map(|&ti| 40.0 * ((ti - t_on) / 0.15).clamp(0.0, 1.0))
        .collect();
    let sensor: Vec<f64> = t
        .iter()
        .zip(&truth)
        .map(|(&ti, f)| {
            f + 12.0 * (std::f64::consts::TAU * 1.3 * ti).sin() + noise.sample(&mut rng)
        })
        .collect();
    let observer: Vec<f64> = truth
        .iter()
        .map(|f| f + 0.3 * noise.sample(&mut rng))
        .collect();
    let mut accel: Vec<f64> = t
        .iter()
        .map(|&ti| 0.9 * (std::f64::consts::TAU * 1.3 * ti).cos())
        .collect();
    accel[600..640].iter_mut().for_each(|v| *v = f64::NAN); // a dropout
    let residual: Vec<f64> = sensor.iter().zip(&truth).map(|(s, f)| s - f).collect();
    let (freqs, psd_sensor) = psd_welch(&residual, h, 256).unwrap();
    let obs_err: Vec<f64> = observer.iter().zip(&truth).map(|(o, f)| o - f).collect();
    let (_, psd_observer) = psd_welch(&obs_err, h, 256).unwrap();
    let reference: Vec<f64> = t.iter().map(|&ti| 0.3 * ti.min(t_on)).collect();
    let position: Vec<f64> = t
        .iter()
        .map(|&ti| 0.3 * (ti - 0.02).clamp(0.0, t_on - 0.005))
        .collect();

    let phases = |p: Panel| {
        p.span(0.0, t_on - 0.25, "free", Colour::SKY)
            .span(t_on - 0.25, t_on + 0.25, "transition", Colour::ORANGE)
            .span(t_on + 0.25, 6.0, "contact", Colour::GREEN)
    };
    Figure::new("Contact along x: observer vs sensor", 2, 2)
        .panel(
            0,
            0,
            phases(Panel::new("Force, x", "t (s)", "F (N)"))
                .line(Series::new("sensor u − b", &t, &sensor))
                .line(Series::new("observer", &t, &observer))
                .line(
                    Series::new("true F", &t, &truth)
                        .colour(Colour::BLACK)
                        .dashed(),
                ),
        )
        .panel(
            0,
            1,
            phases(Panel::new("Tool acceleration", "t (s)", "a (m/s²)"))
                .line(Series::new("fused accelerometers", &t, &accel).width(1)),
        )
        .panel(
            1,
            0,
            Panel::new("PSD of the force error", "f (Hz)", "PSD (N²/Hz)")
                .log_y()
                .line(Series::new("u − m·a", &freqs, &psd_sensor))
                .line(Series::new("observer", &freqs, &psd_observer)),
        )
        .panel(
            1,
            1,
            Panel::new("Position", "t (s)", "p (m)")
                .legend(LegendPosition::LowerRight)
                .line(Series::new("reference", &t, &reference).dashed())
                .line(Series::new("measured", &t, &position)),
        )
}

fn colours_in(img: &image::RgbImage, x0: u32, y0: u32, x1: u32, y1: u32) -> HashSet<[u8; 3]> {
    let mut set = HashSet::new();
    for y in y0..y1 {
        for x in x0..x1 {
            set.insert(img.get_pixel(x, y).0);
        }
    }
    set
}

#[test]
fn renders_a_two_by_two_figure_that_is_not_blank() {
    let path = out_dir("grid").join("sample_figure.png");
    sample_figure().save_png(&path, 1200, 900).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1200, 900));

    let total = img.pixels().count() as f64;
    let non_white = img.pixels().filter(|p| p.0 != [255, 255, 255]).count() as f64;
    let ink = non_white / total;
    assert!(ink > 0.05 && ink < 0.7, "ink fraction {ink}");
    // Anti-aliased text, lines, spans and grid give many distinct colours in every panel.
    for (x0, y0) in [(0, 40), (600, 40), (0, 470), (600, 470)] {
        let n = colours_in(&img, x0, y0, x0 + 600, y0 + 430).len();
        assert!(n > 100, "panel at ({x0}, {y0}) has only {n} colours");
    }
    // The figure title is drawn: dark pixels in the top strip (the embedded font works).
    let dark_title = (0..1200)
        .flat_map(|x| (0..40).map(move |y| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 80))
        .count();
    assert!(dark_title > 300, "title pixels {dark_title}");
    // Series colours of the palette appear (blue sensor line in the force panel).
    let blue = colours_in(&img, 0, 40, 600, 470).contains(&[0, 114, 178]);
    assert!(blue, "no palette blue in the force panel");
    // FORCEFUSE_SAMPLE_FIGURE=path keeps a copy (how docs/img/sample_figure.png is made).
    if let Ok(keep) = std::env::var("FORCEFUSE_SAMPLE_FIGURE") {
        std::fs::copy(&path, keep).unwrap();
    }
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

#[test]
fn constant_nan_and_single_point_series_render() {
    let dir = out_dir("edge");
    let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
    let zero = vec![0.0; 100];
    let hundred = vec![100.0; 100];
    let mut holes = t.clone();
    holes.iter_mut().step_by(3).for_each(|v| *v = f64::NAN);
    let figure = Figure::new("", 1, 3)
        .panel(
            0,
            0,
            Panel::new("zero", "t (s)", "F (N)").line(Series::new("0", &t, &zero)),
        )
        .panel(
            0,
            1,
            Panel::new("constant, log", "t (s)", "PSD (N²/Hz)")
                .log_y()
                .line(Series::new("100", &t, &hundred)),
        )
        .panel(
            0,
            2,
            Panel::new("holes and a point", "t (s)", "x (m)")
                .line(Series::new("holes", &t, &holes))
                .line(Series::new("point", &[0.5], &[0.5])),
        );
    let path = dir.join("edge.png");
    figure.save_png(&path, 900, 300).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (900, 300));
    for x0 in [0, 300, 600] {
        assert!(colours_in(&img, x0, 0, x0 + 300, 300).len() > 30);
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_figures_are_refused_with_typed_errors() {
    let dir = out_dir("errors");
    let path = dir.join("never.png");
    let ok = || Panel::new("p", "t (s)", "F (N)").line(Series::new("s", &[0.0, 1.0], &[0.0, 1.0]));
    let err = |f: Figure, w, h| f.save_png(&path, w, h).unwrap_err();

    assert!(matches!(
        err(Figure::new("", 0, 1), 800, 600),
        ReportError::InvalidGrid { .. }
    ));
    assert!(matches!(
        err(Figure::new("t", 1, 1), 800, 600),
        ReportError::NoPanels(_)
    ));
    assert!(matches!(
        err(Figure::new("", 2, 2).panel(0, 0, ok()), 300, 600),
        ReportError::ImageTooSmall { .. }
    ));
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(1, 0, ok()), 800, 600),
        ReportError::PanelOutOfGrid { row: 1, .. }
    ));
    assert_eq!(
        err(
            Figure::new("", 1, 2).panel(0, 1, ok()).panel(0, 1, ok()),
            800,
            600
        ),
        ReportError::DuplicatePanel { row: 0, col: 1 }
    );
    let empty_panel = Panel::new("nothing", "t (s)", "F (N)");
    assert_eq!(
        err(Figure::new("", 1, 1).panel(0, 0, empty_panel), 800, 600),
        ReportError::EmptyPanel("nothing".into())
    );
    let empty = Panel::new("p", "t (s)", "F (N)").line(Series::new("e", &[], &[]));
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, empty), 800, 600),
        ReportError::EmptySeries { .. }
    ));
    let uneven = Panel::new("p", "t (s)", "F (N)").line(Series::new("u", &[0.0, 1.0], &[0.0]));
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, uneven), 800, 600),
        ReportError::LengthMismatch {
            x_len: 2,
            y_len: 1,
            ..
        }
    ));
    let nan = Panel::new("p", "t (s)", "F (N)").line(Series::new("n", &[0.0, 1.0], &[f64::NAN; 2]));
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, nan), 800, 600),
        ReportError::NoFiniteData { .. }
    ));
    let negative_log = Panel::new("p", "f (Hz)", "PSD").log_y().line(Series::new(
        "neg",
        &[0.0, 1.0],
        &[-1.0, 0.0],
    ));
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, negative_log), 800, 600),
        ReportError::NoFiniteData { .. }
    ));
    let bad_span = ok().span(2.0, 1.0, "backwards", Colour::GREY);
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, bad_span), 800, 600),
        ReportError::InvalidRange { what: "span", .. }
    ));
    let bad_log_range = ok().log_y().y_range(0.0, 1.0);
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, bad_log_range), 800, 600),
        ReportError::InvalidRange {
            what: "y range",
            ..
        }
    ));
    let huge =
        Panel::new("p", "t (s)", "F (N)").line(Series::new("h", &[0.0, 1.0], &[-1e308, 1e308]));
    assert!(matches!(
        err(Figure::new("", 1, 1).panel(0, 0, huge), 800, 600),
        ReportError::InvalidRange { .. }
    ));
    let not_png = Figure::new("", 1, 1)
        .panel(0, 0, ok())
        .save_png(dir.join("f.jpg"), 800, 600);
    assert!(matches!(not_png, Err(ReportError::NotPng(_))));
    let missing_dir =
        Figure::new("", 1, 1)
            .panel(0, 0, ok())
            .save_png(dir.join("no/such/dir/f.png"), 800, 600);
    assert!(
        matches!(missing_dir, Err(ReportError::Write { .. })),
        "{missing_dir:?}"
    );
    assert!(!path.exists(), "nothing is written on error");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn figures_render_from_several_threads() {
    let dir = out_dir("threads");
    let handles: Vec<_> = (0..3)
        .map(|i| {
            let path = dir.join(format!("t{i}.png"));
            std::thread::spawn(move || {
                let x: Vec<f64> = (0..50).map(f64::from).collect();
                let y: Vec<f64> = x.iter().map(|v| (v * 0.2 + i as f64).sin()).collect();
                Figure::new(format!("thread {i}"), 1, 1)
                    .panel(
                        0,
                        0,
                        Panel::new("sine", "t (s)", "y (-)").line(Series::new("y", &x, &y)),
                    )
                    .save_png(&path, 400, 300)
                    .map(|()| path)
            })
        })
        .collect();
    for h in handles {
        let path = h.join().unwrap().unwrap();
        assert_eq!(
            image::open(&path).unwrap().to_rgb8().dimensions(),
            (400, 300)
        );
    }
    std::fs::remove_dir_all(dir).ok();
}
