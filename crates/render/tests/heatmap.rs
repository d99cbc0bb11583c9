//! Error heatmaps: layout, colours from the fixed scale, legend, bad input.

mod common;

use common::{flame, sphere};
use hava_render::{
    Colormap, ColourScale, HeatmapOptions, HeatmapView, render_heatmap, save_heatmap,
};

fn options(views: Vec<HeatmapView>, size: u32) -> HeatmapOptions {
    let scale = ColourScale::new(Colormap::Viridis, 0.0, 10.0).unwrap();
    HeatmapOptions {
        views,
        view_size: size,
        supersample: 1,
        ..HeatmapOptions::new(scale, "mean vertex error", "mm")
    }
}

fn hue_close(pixel: [u8; 4], colour: [u8; 3]) -> bool {
    // Lighting scales the map colour; compare direction in RGB.
    let p = [0, 1, 2].map(|k| f32::from(pixel[k]));
    let c = colour.map(f32::from);
    let norm = |v: [f32; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let cos = (p[0] * c[0] + p[1] * c[1] + p[2] * c[2]) / (norm(p) * norm(c)).max(1e-6);
    cos > 0.99
}

#[test]
fn views_sit_side_by_side_coloured_by_the_fixed_scale() {
    let mesh = sphere();
    // Left half of the sphere (x < 0) at the scale's top, right half at its bottom.
    let values: Vec<f32> = mesh
        .vertices
        .iter()
        .map(|p| if p[0] < 0.0 { 10.0 } else { 0.0 })
        .collect();
    let views = vec![
        HeatmapView::new("front", 0.0, 0.0),
        HeatmapView::new("back", 180.0, 0.0),
    ];
    let size = 200;
    let image = render_heatmap(&mesh, &values, &options(views, size)).unwrap();
    assert!(
        image.width() > 2 * size,
        "no room for the legend: {}",
        image.width()
    );
    let top = Colormap::Viridis.rgb(1.0);
    let bottom = Colormap::Viridis.rgb(0.0);
    // Find the view row: the first row of pixels that is not background in view 0.
    let rows: Vec<u32> = (0..image.height())
        .filter(|&y| (0..size).any(|x| image.pixel(x, y) != [255; 4]))
        .collect();
    let mid_y = rows[rows.len() / 2];
    // Front view: the sphere's -x half is on the image's left.
    assert!(
        hue_close(image.pixel(size / 2 - 30, mid_y), top),
        "{:?}",
        image.pixel(size / 2 - 30, mid_y)
    );
    assert!(hue_close(image.pixel(size / 2 + 30, mid_y), bottom));
    // Back view: mirrored.
    assert!(hue_close(image.pixel(size + size / 2 - 30, mid_y), bottom));
    assert!(hue_close(image.pixel(size + size / 2 + 30, mid_y), top));
    // The colour bar holds both ends of the map exactly.
    let legend = (2 * size..image.width()).flat_map(|x| (0..image.height()).map(move |y| (x, y)));
    let mut has_top = false;
    let mut has_bottom = false;
    for (x, y) in legend {
        let p = image.pixel(x, y);
        has_top |= p[..3] == top;
        has_bottom |= p[..3] == bottom;
    }
    assert!(has_top && has_bottom, "colour bar lacks the map's ends");
}

#[test]
fn heatmap_of_flame_writes_a_png() {
    let Some(mesh) = flame("heatmap_of_flame_writes_a_png") else {
        return;
    };
    let values: Vec<f32> = mesh.vertices.iter().map(|p| 1000.0 * p[2].abs()).collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("errors.png");
    save_heatmap(
        &path,
        &mesh,
        &values,
        &options(HeatmapView::standard(), 160),
    )
    .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let reader = decoder.read_info().unwrap();
    assert!(reader.info().height > 160);
    assert!(reader.info().width > 3 * 160);
}

#[test]
fn heatmap_rejects_bad_input() {
    let mesh = sphere();
    let values = vec![1.0; mesh.vertices.len()];
    assert!(render_heatmap(&mesh, &values[1..], &options(HeatmapView::standard(), 100)).is_err());
    assert!(render_heatmap(&mesh, &values, &options(Vec::new(), 100)).is_err());
    // Missing values (NaN) are drawn grey, not an error.
    let mut with_nan = values.clone();
    with_nan[0] = f32::NAN;
    assert!(render_heatmap(&mesh, &with_nan, &options(HeatmapView::standard(), 100)).is_ok());
}
