//! hava's colour maps against matplotlib's (scripts/fixtures/render_colormaps.py).

use std::path::PathBuf;

use hava_render::{Colormap, ColourBar, ColourScale, RgbaImage};

fn reference() -> serde_json::Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/render_colormaps/colormaps.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run scripts/fixtures/render_colormaps.py)",
            path.display()
        )
    });
    serde_json::from_str(&text).unwrap()
}

fn samples(name: &str) -> Vec<(f32, [u8; 3])> {
    let data = &reference()[name];
    let t = data["t"].as_array().unwrap();
    let rgb = data["rgb"].as_array().unwrap();
    t.iter()
        .zip(rgb)
        .map(|(t, c)| {
            let c = c.as_array().unwrap();
            (
                t.as_f64().unwrap() as f32,
                [0, 1, 2].map(|k| c[k].as_u64().unwrap() as u8),
            )
        })
        .collect()
}

#[test]
fn table_positions_and_endpoints_match_matplotlib_exactly() {
    for map in [Colormap::Viridis, Colormap::Turbo] {
        let reference = samples(map.name());
        // The first 256 samples sit at i / 255, where matplotlib returns entry i.
        for (i, &(t, expected)) in reference.iter().take(256).enumerate() {
            assert_eq!(map.rgb(t), expected, "{} at entry {i}", map.name());
        }
        assert_eq!(map.rgb(0.0), reference[0].1, "{} start", map.name());
        assert_eq!(map.rgb(1.0), reference[255].1, "{} end", map.name());
    }
}

/// Between table positions hava interpolates while matplotlib picks entry
/// floor(256 t): hava's colour must lie between the two table entries around t.
#[test]
fn colours_between_entries_lie_between_matplotlibs_neighbours() {
    for map in [Colormap::Viridis, Colormap::Turbo] {
        let reference = samples(map.name());
        let table: Vec<[u8; 3]> = reference.iter().take(256).map(|s| s.1).collect();
        for &(t, matplotlib) in &reference[256..] {
            let i = ((t * 255.0).floor() as usize).min(254);
            let (a, b) = (table[i], table[i + 1]);
            let ours = map.rgb(t);
            for k in 0..3 {
                let (lo, hi) = (a[k].min(b[k]), a[k].max(b[k]));
                assert!(
                    (lo..=hi).contains(&ours[k]),
                    "{} at t = {t}: {ours:?} outside entries {a:?}..{b:?}",
                    map.name()
                );
                // And within one table step of matplotlib's own pick.
                let step = i32::from(hi) - i32::from(lo);
                assert!((i32::from(ours[k]) - i32::from(matplotlib[k])).abs() <= step + 1);
            }
        }
    }
}

#[test]
fn colour_bar_runs_from_the_maps_end_at_the_top_to_its_start_at_the_bottom() {
    let scale = ColourScale::new(Colormap::Viridis, 0.0, 5.0).unwrap();
    let mut image = RgbaImage::new(200, 200, [255; 4]).unwrap();
    let bar = ColourBar::right_edge(200, 200, "mm", true);
    bar.draw(&mut image, &scale);
    let x = (bar.x + i64::from(bar.width) / 2) as u32;
    let top = image.pixel(x, bar.y as u32);
    let bottom = image.pixel(x, (bar.y + i64::from(bar.height) - 1) as u32);
    let end = Colormap::Viridis.rgb(1.0);
    let start = Colormap::Viridis.rgb(0.0);
    assert_eq!(&top[..3], &end[..]);
    assert_eq!(&bottom[..3], &start[..]);
    // Labels right of the bar: ink in the label column.
    let label_x0 = (bar.x + i64::from(bar.width) + 9) as u32;
    let ink = (label_x0..200)
        .flat_map(|x| (0..200).map(move |y| (x, y)))
        .filter(|&(x, y)| image.pixel(x, y) != [255; 4])
        .count();
    assert!(ink > 20, "no label text next to the colour bar");
}
