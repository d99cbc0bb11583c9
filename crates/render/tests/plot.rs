//! Line charts: axis ranges and ticks, series colours, text, log axes, determinism.

use hava_render::plot::{PALETTE, log_ticks, nice_step, nice_ticks};
use hava_render::{Chart, RgbaImage, Series};

const WHITE: [u8; 4] = [255, 255, 255, 255];

fn count_colour(image: &RgbaImage, colour: [u8; 3]) -> usize {
    let mut n = 0;
    for y in 0..image.height() {
        for x in 0..image.width() {
            if image.pixel(x, y)[..3] == colour {
                n += 1;
            }
        }
    }
    n
}

fn ink_in(image: &RgbaImage, x0: u32, y0: u32, x1: u32, y1: u32) -> usize {
    let mut n = 0;
    for y in y0..y1.min(image.height()) {
        for x in x0..x1.min(image.width()) {
            if image.pixel(x, y) != WHITE {
                n += 1;
            }
        }
    }
    n
}

/// Whether `step` is 1, 2 or 5 times a power of ten.
fn is_nice(step: f64) -> bool {
    let magnitude = 10f64.powf(step.log10().floor());
    let m = step / magnitude;
    [1.0, 2.0, 5.0, 10.0].iter().any(|&n| (m - n).abs() < 1e-6)
}

#[test]
fn ticks_are_nice_evenly_spaced_and_inside_the_range() {
    let ranges = [
        (0.0, 1.0),
        (0.0, 97.0),
        (-3.2, 7.9),
        (1e-4, 3.7e-4),
        (12345.0, 12399.0),
        (-0.05, 0.06),
        (0.0, 50.0),
        (3.0, 3.0),
    ];
    for (lo, hi) in ranges {
        let ticks = nice_ticks(lo, hi, 6);
        assert!((3..=11).contains(&ticks.len()), "[{lo}, {hi}]: {ticks:?}");
        let step = ticks[1] - ticks[0];
        assert!(is_nice(step), "[{lo}, {hi}]: step {step}");
        assert!((step - nice_step(lo, hi, 6)).abs() <= step * 1e-9);
        for pair in ticks.windows(2) {
            assert!(
                ((pair[1] - pair[0]) - step).abs() <= step * 1e-6,
                "{ticks:?}"
            );
        }
        if hi > lo {
            assert!(ticks[0] >= lo - step * 1e-9 && *ticks.last().unwrap() <= hi + step * 1e-9);
            // Nothing nice left out at either end.
            assert!(
                ticks[0] - step < lo && ticks.last().unwrap() + step > hi,
                "{ticks:?}"
            );
        }
    }
}

#[test]
fn auto_axes_enclose_the_data_on_nice_bounds() {
    let chart = Chart::new("t")
        .with_series(Series::from_xy("a", &[1.0, 50.0], &[0.013, 0.871]).unwrap())
        .with_series(Series::from_xy("b", &[3.0, 40.0, f64::NAN], &[-0.2, 0.4, 9.0]).unwrap());
    let (x, y) = chart.axes().unwrap();
    assert!(x.min <= 1.0 && x.max >= 50.0, "{x:?}");
    assert!(y.min <= -0.2 && y.max >= 0.871, "{y:?}");
    // The NaN point (with y = 9) is ignored, not stretched to.
    assert!(y.max < 2.0, "{y:?}");
    for axis in [&x, &y] {
        let step = axis.ticks[1] - axis.ticks[0];
        assert!(is_nice(step));
        assert!(((axis.min / step).round() * step - axis.min).abs() < step * 1e-9);
        assert!(((axis.max / step).round() * step - axis.max).abs() < step * 1e-9);
        assert_eq!(axis.ticks.first().copied(), Some(axis.min));
    }
}

#[test]
fn log_axis_spans_whole_decades_and_ticks_at_powers_of_ten() {
    let losses: Vec<f64> = (0..40).map(|e| 0.3 * 0.8f64.powi(e)).collect();
    let chart = Chart::new("loss")
        .log_y()
        .with_series(Series::from_values("train", &losses, 1.0, 1.0));
    let (_, y) = chart.axes().unwrap();
    let (lo, hi) = (losses[39], losses[0]);
    assert!(y.log && y.min <= lo && y.max >= hi);
    assert!(y.min.log10().fract().abs() < 1e-12);
    assert!(y.max.log10().fract().abs() < 1e-12);
    for t in &y.ticks {
        let exponent = t.log10();
        assert!(
            (exponent - exponent.round()).abs() < 1e-9,
            "tick {t} is not a power of ten"
        );
    }
    // Narrow ranges get 2x and 5x ticks too.
    let narrow = log_ticks(0.1, 1.0);
    assert!(
        narrow.iter().any(|&t| (t - 0.2).abs() < 1e-12)
            && narrow.iter().any(|&t| (t - 0.5).abs() < 1e-12)
    );
}

#[test]
fn series_colours_and_text_are_drawn() {
    let x: Vec<f64> = (0..200).map(|i| f64::from(i) / 60.0).collect();
    let predicted: Vec<f64> = x.iter().map(|t| 0.1 * t.sin()).collect();
    let truth: Vec<f64> = x.iter().map(|t| 0.1 * (t + 0.3).sin()).collect();
    let chart = Chart::new("head rotation")
        .x_label("time (s)")
        .y_label("|rotation| (rad)")
        .with_series(Series::from_xy("predicted", &x, &predicted).unwrap())
        .with_series(
            Series::from_xy("ground truth", &x, &truth)
                .unwrap()
                .dashed(),
        );
    let image = chart.render().unwrap();
    assert_eq!((image.width(), image.height()), (960, 540));
    let colours = chart.series_colours();
    assert_eq!(colours, vec![PALETTE[0], PALETTE[1]]);
    for colour in &colours {
        let n = count_colour(&image, *colour);
        assert!(n > 300, "series colour {colour:?} drawn on only {n} pixels");
    }
    // A dashed line covers fewer pixels than a solid one of the same shape.
    assert!(count_colour(&image, colours[1]) < count_colour(&image, colours[0]));
    // Title band, x label band, y label column: all have ink.
    assert!(ink_in(&image, 300, 0, 660, 30) > 50, "no title");
    assert!(ink_in(&image, 300, 510, 660, 540) > 50, "no x label");
    assert!(ink_in(&image, 0, 150, 25, 400) > 50, "no y label");
}

#[test]
fn charts_are_deterministic_bytes() {
    let build = || {
        Chart::new("loss")
            .log_y()
            .with_series(Series::from_values(
                "train",
                &[1.0, 0.5, 0.3, 0.2, 0.15],
                1.0,
                1.0,
            ))
            .with_series(Series::from_values(
                "val",
                &[1.1, 0.7, 0.5, 0.45, 0.44],
                1.0,
                1.0,
            ))
            .render()
            .unwrap()
            .encode_png()
    };
    assert_eq!(build(), build());
}

#[test]
fn charts_write_png_files_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("loss.png");
    Chart::new("loss")
        .with_series(Series::from_values("train", &[3.0, 2.0, 1.5], 0.0, 1.0))
        .save_png(&path)
        .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(leftovers.len(), 1, "temporary files left behind");
    let missing = dir.path().join("no/such/folder/loss.png");
    let message = Chart::new("loss")
        .with_series(Series::from_values("train", &[3.0, 2.0], 0.0, 1.0))
        .save_png(&missing)
        .unwrap_err()
        .to_string();
    assert!(message.contains("no/such/folder/loss.png"), "{message}");
}

#[test]
fn unplottable_charts_are_errors_and_gaps_are_not() {
    assert!(Chart::new("empty").render().is_err());
    let only_nan = Chart::new("nan").with_series(Series::from_values("a", &[f64::NAN], 0.0, 1.0));
    assert!(only_nan.render().is_err());
    let log_of_negative =
        Chart::new("neg")
            .log_y()
            .with_series(Series::from_values("a", &[-1.0, 0.0], 0.0, 1.0));
    assert!(
        log_of_negative
            .render()
            .unwrap_err()
            .to_string()
            .contains("log")
    );
    let with_gap = Chart::new("gap").log_y().with_series(Series::from_values(
        "a",
        &[1.0, f64::NAN, 0.0, 0.1, 0.01],
        0.0,
        1.0,
    ));
    assert!(with_gap.render().is_ok());
    let single = Chart::new("one").with_series(Series::from_values("a", &[2.0], 0.0, 1.0));
    assert!(count_colour(&single.render().unwrap(), PALETTE[0]) > 0);
    assert!(
        Chart::new("tiny")
            .size(10, 10)
            .with_series(Series::from_values("a", &[1.0, 2.0], 0.0, 1.0))
            .render()
            .is_err()
    );
    assert!(Series::from_xy("a", &[1.0], &[1.0, 2.0]).is_err());
    let mut fixed =
        Chart::new("fixed").with_series(Series::from_values("a", &[1.0, 2.0], 0.0, 1.0));
    fixed.y_range = Some([2.0, 1.0]);
    assert!(fixed.render().is_err());
}
