//! Rasteriser behaviour: coverage against the analytic projected area, depth order,
//! lighting, back faces, framing, determinism, bad input.

mod common;

use common::{flame, sphere, uv_sphere};
use hava_mesh::Mesh;
use hava_render::{
    CameraOptions, Colormap, ColourScale, FrontFaces, Lighting, RenderOptions, Renderer, RgbaImage,
};

const BACKGROUND: [u8; 4] = [0, 0, 0, 255];

fn options(width: u32, height: u32, supersample: u32) -> RenderOptions {
    RenderOptions {
        width,
        height,
        supersample,
        background: BACKGROUND,
        ..RenderOptions::default()
    }
}

fn covered(image: &RgbaImage) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for y in 0..image.height() {
        for x in 0..image.width() {
            if image.pixel(x, y) != BACKGROUND {
                out.push((x, y));
            }
        }
    }
    out
}

fn luminance(p: [u8; 4]) -> f32 {
    0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2])
}

/// A frame of four far-away points widens the template's bounding box so the camera sees
/// the test triangles small and whole; they are not part of any face.
fn with_frame(mut vertices: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Mesh {
    vertices.extend([
        [-2.0, -2.0, -1.0],
        [2.0, 2.0, -1.0],
        [-2.0, 2.0, 1.0],
        [2.0, -2.0, 1.0],
    ]);
    Mesh::new(vertices, faces).unwrap()
}

#[test]
fn triangle_covers_its_projected_area() {
    let vertices = vec![[-1.0, -0.8, 0.0], [1.2, -0.5, 0.0], [0.1, 1.1, 0.0]];
    let mesh = with_frame(vertices.clone(), vec![[0, 1, 2]]);
    let renderer = Renderer::new(&mesh, options(200, 160, 1)).unwrap();
    let image = renderer.render(&mesh.vertices).unwrap();
    let p: Vec<[f32; 2]> = vertices
        .iter()
        .map(|&v| renderer.camera().project(v).unwrap())
        .collect();
    let area = 0.5
        * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]))
            .abs();
    let perimeter: f32 = (0..3)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % 3]);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
        })
        .sum();
    let pixels = covered(&image);
    let count = pixels.len() as f32;
    // Pixel-centre sampling: the count differs from the area by at most about half a
    // pixel along the boundary.
    assert!(area > 1000.0, "triangle too small to test: {area}");
    assert!(
        (count - area).abs() <= 0.5 * perimeter,
        "covered {count} pixels, projected area {area}, perimeter {perimeter}"
    );
    // Every covered pixel centre lies inside the projected triangle.
    let edge = |a: [f32; 2], b: [f32; 2], q: [f32; 2]| {
        (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
    };
    for &(x, y) in &pixels {
        let q = [x as f32 + 0.5, y as f32 + 0.5];
        let e = [
            edge(p[0], p[1], q),
            edge(p[1], p[2], q),
            edge(p[2], p[0], q),
        ];
        let inside = e.iter().all(|&v| v >= -1e-3) || e.iter().all(|&v| v <= 1e-3);
        assert!(inside, "pixel ({x}, {y}) drawn outside the triangle");
    }
}

/// Two overlapping triangles, the near one coloured by the top of viridis (yellow, much
/// green), the far one by the bottom (purple, almost no green): the overlap must be
/// yellow whichever face comes first in the list.
#[test]
fn near_triangle_occludes_far_one_in_either_order() {
    let near = [[-1.0, -1.0, 0.5], [1.0, -1.0, 0.5], [0.0, 1.0, 0.5]];
    let far = [[-1.2, -0.9, -0.5], [1.2, -0.9, -0.5], [0.0, 1.2, -0.5]];
    let mut vertices = near.to_vec();
    vertices.extend(far);
    let values = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let scale = ColourScale::new(Colormap::Viridis, 0.0, 1.0).unwrap();
    let mut images = Vec::new();
    for faces in [vec![[0, 1, 2], [3, 4, 5]], vec![[3, 4, 5], [0, 1, 2]]] {
        let mesh = with_frame(vertices.clone(), faces);
        let settings = RenderOptions {
            front_faces: FrontFaces::CounterClockwise,
            ..options(160, 160, 1)
        };
        let renderer = Renderer::new(&mesh, settings).unwrap();
        let image = renderer
            .render_scalars(&mesh.vertices, &values, &scale)
            .unwrap();
        let centre = renderer.camera().project([0.0, -0.3, 0.5]).unwrap();
        let pixel = image.pixel(centre[0] as u32, centre[1] as u32);
        assert!(
            pixel[1] > 3 * pixel[2].max(1) / 2 && pixel[1] > 100,
            "overlap shows the far (purple) triangle: {pixel:?}"
        );
        // Where only the far triangle is, it shows.
        let far_only = renderer.camera().project([0.0, 1.1, -0.5]).unwrap();
        let pixel = image.pixel(far_only[0] as u32, far_only[1] as u32);
        assert!(
            pixel[2] > pixel[1],
            "far triangle missing where unoccluded: {pixel:?}"
        );
        images.push(image);
    }
    assert_eq!(images[0], images[1], "result depends on face order");
}

#[test]
fn sphere_lit_from_the_front_is_brighter_in_the_centre_than_at_the_silhouette() {
    let mesh = sphere();
    let renderer = Renderer::new(&mesh, options(256, 256, 1)).unwrap();
    let image = renderer.render(&mesh.vertices).unwrap();
    let camera = renderer.camera();
    let centre = camera.project([0.0, 0.0, 1.0]).unwrap();
    let centre_luma = luminance(image.pixel(centre[0] as u32, centre[1] as u32));
    // Points on the sphere 80 degrees from the view direction, all around the rim.
    let rim = 80f32.to_radians();
    let mut rim_luma = 0.0;
    let samples = 16;
    for k in 0..samples {
        let phi = 2.0 * std::f32::consts::PI * k as f32 / samples as f32;
        let p = [rim.sin() * phi.cos(), rim.sin() * phi.sin(), rim.cos()];
        let q = camera.project(p).unwrap();
        rim_luma += luminance(image.pixel(q[0] as u32, q[1] as u32)) / samples as f32;
    }
    assert!(
        centre_luma > 1.5 * rim_luma,
        "centre {centre_luma} not clearly brighter than the rim {rim_luma}"
    );
    // Smooth shading: neighbouring pixels across the lit front differ little.
    let (cx, cy) = (centre[0] as u32, centre[1] as u32);
    for dx in 1..6 {
        let a = luminance(image.pixel(cx + dx - 1, cy));
        let b = luminance(image.pixel(cx + dx, cy));
        assert!((a - b).abs() < 6.0, "banding at the centre: {a} vs {b}");
    }
}

/// Looking into a bowl (the back half of a sphere, open towards the camera) shows its
/// inside: back faces, drawn dark like a mouth cavity, not lit like skin.
#[test]
fn back_faces_are_drawn_dark() {
    let bowl = uv_sphere(1.0, [0.0; 3], 32, 64, |c| c[2] < 0.0);
    let renderer = Renderer::new(&bowl, options(200, 200, 1)).unwrap();
    let inside = renderer.render(&bowl.vertices).unwrap();
    let centre = inside.pixel(100, 100);
    assert_ne!(centre, BACKGROUND, "the bowl's inside is not drawn");
    let ball = sphere();
    let outside = Renderer::new(&ball, options(200, 200, 1))
        .unwrap()
        .render(&ball.vertices)
        .unwrap();
    let lit = outside.pixel(100, 100);
    assert!(
        luminance(centre) < 0.4 * luminance(lit),
        "inside {centre:?} not dark next to the outside {lit:?}"
    );
    let inside_colour = RenderOptions::default().inside_colour;
    assert!(centre[0] <= inside_colour[0] && centre[1] <= inside_colour[1]);
}

#[test]
fn meshes_wound_clockwise_are_lit_on_the_outside_too() {
    let mesh = sphere();
    let flipped = Mesh::new(
        mesh.vertices.clone(),
        mesh.faces.iter().map(|f| [f[0], f[2], f[1]]).collect(),
    )
    .unwrap();
    let a = Renderer::new(&mesh, options(96, 96, 1))
        .unwrap()
        .render(&mesh.vertices)
        .unwrap();
    let b = Renderer::new(&flipped, options(96, 96, 1))
        .unwrap()
        .render(&flipped.vertices)
        .unwrap();
    let (la, lb) = (luminance(a.pixel(48, 48)), luminance(b.pixel(48, 48)));
    assert!(
        (la - lb).abs() < 2.0,
        "flipped winding renders differently: {la} vs {lb}"
    );
}

fn assert_box_inside(mesh: &Mesh, camera_options: CameraOptions, width: u32, height: u32) {
    let renderer = Renderer::new(
        mesh,
        RenderOptions {
            camera: camera_options,
            ..options(width, height, 1)
        },
    )
    .unwrap();
    let bbox = mesh.bounding_box().unwrap();
    let mut reach = 0f32;
    for corner in 0..8 {
        let q = [0, 1, 2].map(|k| {
            if corner >> k & 1 == 1 {
                bbox.max[k]
            } else {
                bbox.min[k]
            }
        });
        let p = renderer
            .camera()
            .project(q)
            .expect("corner in front of the camera");
        assert!(
            (0.0..=width as f32).contains(&p[0]) && (0.0..=height as f32).contains(&p[1]),
            "{camera_options:?}: corner {q:?} projects outside the image at {p:?}"
        );
        let dx = (p[0] - 0.5 * width as f32).abs() / (0.5 * width as f32);
        let dy = (p[1] - 0.5 * height as f32).abs() / (0.5 * height as f32);
        reach = reach.max(dx).max(dy);
    }
    // Tight framing: some corner touches the margin (relative distance from the centre).
    let wanted = 1.0 - 2.0 * camera_options.margin;
    assert!(
        (reach - wanted).abs() < 0.01,
        "{camera_options:?}: the farthest corner reaches {reach} of the half image, not {wanted}"
    );
    // And the rendered mesh stays inside the image: no covered pixel on the border.
    let image = renderer.render(&mesh.vertices).unwrap();
    for x in 0..width {
        assert_eq!(image.pixel(x, 0), BACKGROUND);
        assert_eq!(image.pixel(x, height - 1), BACKGROUND);
    }
    for y in 0..height {
        assert_eq!(image.pixel(0, y), BACKGROUND);
        assert_eq!(image.pixel(width - 1, y), BACKGROUND);
    }
}

#[test]
fn framing_keeps_the_whole_bounding_box_in_view() {
    let elongated = uv_sphere(1.0, [0.3, -0.2, 0.1], 16, 32, |_| true);
    let elongated = Mesh::new(
        elongated
            .vertices
            .iter()
            .map(|p| [p[0] * 0.6, p[1] * 1.4, p[2]])
            .collect(),
        elongated.faces.clone(),
    )
    .unwrap();
    for (yaw, pitch) in [
        (0.0, 0.0),
        (35.0, 10.0),
        (-90.0, 0.0),
        (180.0, -30.0),
        (20.0, 89.0),
    ] {
        let camera = CameraOptions {
            yaw_deg: yaw,
            pitch_deg: pitch,
            ..CameraOptions::default()
        };
        assert_box_inside(&elongated, camera, 160, 120);
        assert_box_inside(&elongated, camera, 120, 160);
    }
}

#[test]
fn flame_is_framed_and_its_face_points_at_the_default_camera() {
    let Some(mesh) = flame("flame_is_framed_and_its_face_points_at_the_default_camera") else {
        return;
    };
    assert_box_inside(&mesh, CameraOptions::default(), 256, 256);
    let renderer = Renderer::new(&mesh, options(256, 256, 1)).unwrap();
    let image = renderer.render(&mesh.vertices).unwrap();
    // The nose tip (the vertex nearest the camera) is lit skin, not a back face.
    let nose = mesh
        .vertices
        .iter()
        .copied()
        .max_by(|a, b| a[2].total_cmp(&b[2]))
        .unwrap();
    let p = renderer.camera().project(nose).unwrap();
    let pixel = image.pixel(p[0] as u32, p[1] as u32);
    assert!(luminance(pixel) > 120.0, "nose tip is dark: {pixel:?}");
}

#[test]
fn the_camera_stays_put_when_the_head_moves() {
    let mesh = sphere();
    let renderer = Renderer::new(&mesh, options(128, 128, 1)).unwrap();
    let moved: Vec<[f32; 3]> = mesh
        .vertices
        .iter()
        .map(|p| [p[0] + 0.3, p[1], p[2]])
        .collect();
    let still = covered(&renderer.render(&mesh.vertices).unwrap());
    let shifted = covered(&renderer.render(&moved).unwrap());
    let mean_x =
        |px: &[(u32, u32)]| px.iter().map(|p| f64::from(p.0)).sum::<f64>() / px.len() as f64;
    assert!(
        mean_x(&shifted) > mean_x(&still) + 5.0,
        "moving the head did not move it on screen"
    );
}

#[test]
fn rendering_is_deterministic_across_runs_and_thread_counts() {
    let mesh = sphere();
    let values: Vec<f32> = mesh.vertices.iter().map(|p| p[1]).collect();
    let scale = ColourScale::new(Colormap::Turbo, -1.0, 1.0).unwrap();
    let renderer = Renderer::new(&mesh, options(200, 150, 2)).unwrap();
    let first = renderer
        .render_scalars(&mesh.vertices, &values, &scale)
        .unwrap();
    let second = renderer
        .render_scalars(&mesh.vertices, &values, &scale)
        .unwrap();
    assert_eq!(first.as_bytes(), second.as_bytes());
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| {
            renderer
                .render_scalars(&mesh.vertices, &values, &scale)
                .unwrap()
        });
    assert_eq!(first.as_bytes(), single.as_bytes());
    assert_eq!(first.encode_png(), single.encode_png());
}

#[test]
fn supersampling_softens_edges() {
    let mesh = sphere();
    let hard = Renderer::new(&mesh, options(96, 96, 1))
        .unwrap()
        .render(&mesh.vertices)
        .unwrap();
    let soft = Renderer::new(&mesh, options(96, 96, 3))
        .unwrap()
        .render(&mesh.vertices)
        .unwrap();
    let partial = |image: &RgbaImage| {
        // Pixels mixing background and surface along the silhouette.
        (0..96)
            .flat_map(|y| (0..96).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = image.pixel(x, y);
                p != BACKGROUND && luminance(p) < 25.0
            })
            .count()
    };
    assert!(
        partial(&soft) > partial(&hard),
        "no blended edge pixels with supersampling"
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mesh = sphere();
    let renderer = Renderer::new(&mesh, options(64, 64, 1)).unwrap();
    assert!(renderer.render(&mesh.vertices[1..]).is_err());
    let mut nan = mesh.vertices.clone();
    nan[7][1] = f32::NAN;
    let message = renderer.render(&nan).unwrap_err().to_string();
    assert!(message.contains("vertex 7"), "{message}");
    let scale = ColourScale::new(Colormap::Viridis, 0.0, 1.0).unwrap();
    assert!(
        renderer
            .render_scalars(&mesh.vertices, &[0.5; 3], &scale)
            .is_err()
    );
    assert!(
        Renderer::new(
            &mesh,
            RenderOptions {
                supersample: 0,
                ..options(64, 64, 1)
            }
        )
        .is_err()
    );
    assert!(
        Renderer::new(
            &mesh,
            RenderOptions {
                supersample: 9,
                ..options(64, 64, 1)
            }
        )
        .is_err()
    );
    assert!(Renderer::new(&mesh, options(0, 64, 1)).is_err());
    assert!(Renderer::new(&mesh, options(100_000, 64, 1)).is_err());
    assert!(Renderer::new(&Mesh::default(), options(64, 64, 1)).is_err());
    let point = Mesh::new(vec![[1.0; 3]; 3], vec![[0, 1, 2]]).unwrap();
    assert!(Renderer::new(&point, options(64, 64, 1)).is_err());
    let camera = CameraOptions {
        fov_y_deg: 0.0,
        ..CameraOptions::default()
    };
    assert!(
        Renderer::new(
            &mesh,
            RenderOptions {
                camera,
                ..options(64, 64, 1)
            }
        )
        .is_err()
    );
}

#[test]
fn geometry_behind_the_camera_is_dropped_without_panicking() {
    let mesh = sphere();
    let renderer = Renderer::new(&mesh, options(64, 64, 1)).unwrap();
    let eye = renderer.camera().eye();
    // Move the sphere so it surrounds the camera: every triangle reaches behind it or is
    // seen from inside; either way rendering must succeed.
    let around: Vec<[f32; 3]> = mesh
        .vertices
        .iter()
        .map(|p| {
            [
                p[0] * 3.0 + eye[0],
                p[1] * 3.0 + eye[1],
                p[2] * 3.0 + eye[2],
            ]
        })
        .collect();
    let image = renderer.render(&around).unwrap();
    assert_eq!(image.width(), 64);
}

#[test]
fn vertex_colours_paint_the_surface_and_must_match_the_mesh() {
    let mesh = sphere();
    let colours: Vec<[u8; 3]> = mesh
        .vertices
        .iter()
        .map(|p| {
            if p[0] < 0.0 {
                [220, 30, 30]
            } else {
                [30, 30, 220]
            }
        })
        .collect();
    let renderer = Renderer::new(&mesh, options(96, 96, 1))
        .unwrap()
        .with_vertex_colours(colours)
        .unwrap();
    let image = renderer.render(&mesh.vertices).unwrap();
    let (left, right) = (image.pixel(30, 48), image.pixel(66, 48));
    assert!(left[0] > 2 * left[2], "left half is red: {left:?}");
    assert!(right[2] > 2 * right[0], "right half is blue: {right:?}");
    let err = Renderer::new(&mesh, options(96, 96, 1))
        .unwrap()
        .with_vertex_colours(vec![[0, 0, 0]; 3])
        .unwrap_err()
        .to_string();
    assert!(err.contains("3 vertex colours"), "{err}");
}

#[test]
fn framing_on_a_part_fills_the_picture_with_it() {
    let mesh = sphere();
    let whole = Renderer::new(&mesh, options(96, 96, 1)).unwrap();
    let bbox = mesh.bounding_box().unwrap();
    let centre = bbox.centre();
    let size = bbox.size();
    let quarter = hava_mesh::BoundingBox {
        min: [0, 1, 2].map(|k| centre[k] - 0.25 * size[k]),
        max: [0, 1, 2].map(|k| centre[k] + 0.25 * size[k]),
    };
    let close = Renderer::framed_on(&mesh, options(96, 96, 1), &quarter).unwrap();
    let far = covered(&whole.render(&mesh.vertices).unwrap()).len();
    let near = covered(&close.render(&mesh.vertices).unwrap()).len();
    assert!(
        near > far * 2,
        "framed on the middle: {near} px vs {far} px"
    );
}

/// A fan of thin triangles around a centre, all in one plane facing the camera: the
/// integer coverage rule gives every sample on a shared edge to exactly one of them, so no
/// background shows through the seams.
#[test]
fn shared_edges_leave_no_seams() {
    let spokes = 37;
    let mut vertices = vec![[0.0, 0.0, 0.0]];
    for k in 0..spokes {
        let a = 2.0 * std::f32::consts::PI * k as f32 / spokes as f32;
        vertices.push([a.cos(), a.sin(), 0.0]);
    }
    let faces = (0..spokes)
        .map(|k| [0, 1 + k, 1 + (k + 1) % spokes])
        .collect::<Vec<_>>();
    let mesh = with_frame(vertices, faces);
    for supersample in [1, 2, 3] {
        let renderer = Renderer::new(&mesh, options(211, 197, supersample)).unwrap();
        let image = renderer.render(&mesh.vertices).unwrap();
        let camera = renderer.camera();
        let centre = camera.project([0.0, 0.0, 0.0]).unwrap();
        let rim = camera.project([1.0, 0.0, 0.0]).unwrap();
        // Pixels well inside the inscribed circle of the polygon.
        let inner = 0.9 * (rim[0] - centre[0]) * (std::f32::consts::PI / spokes as f32).cos();
        let mut inside = 0;
        for y in 0..image.height() {
            for x in 0..image.width() {
                let (dx, dy) = (x as f32 + 0.5 - centre[0], y as f32 + 0.5 - centre[1]);
                if (dx * dx + dy * dy).sqrt() < inner {
                    inside += 1;
                    assert_ne!(
                        image.pixel(x, y),
                        BACKGROUND,
                        "seam at ({x}, {y}), supersample {supersample}"
                    );
                }
            }
        }
        assert!(inside > 1000, "only {inside} pixels tested");
    }
}

/// Dense meshes are lit per vertex (their triangles are a few pixels on screen), coarse
/// ones per pixel; on the same dense sphere the two lightings look alike.
#[test]
fn lighting_per_vertex_on_dense_meshes_looks_like_lighting_per_pixel() {
    let coarse = uv_sphere(1.0, [0.0; 3], 12, 24, |_| true);
    let dense = uv_sphere(1.0, [0.0; 3], 120, 240, |_| true);
    let renderer = |mesh: &Mesh, lighting: Lighting| {
        let options = RenderOptions {
            lighting,
            ..options(160, 160, 2)
        };
        Renderer::new(mesh, options).unwrap()
    };
    assert!(
        !renderer(&coarse, Lighting::Auto).lights_vertices(),
        "576 triangles on 160 px are lit per pixel"
    );
    let auto = renderer(&dense, Lighting::Auto);
    assert!(
        auto.lights_vertices(),
        "57,600 triangles on 160 px are lit per vertex"
    );
    assert!(!renderer(&dense, Lighting::PerPixel).lights_vertices());
    let per_vertex = auto.render(&dense.vertices).unwrap();
    let per_pixel = renderer(&dense, Lighting::PerPixel)
        .render(&dense.vertices)
        .unwrap();
    let (mut total, mut count, mut worst) = (0.0, 0, 0f32);
    for y in 0..160 {
        for x in 0..160 {
            let (a, b) = (per_pixel.pixel(x, y), per_vertex.pixel(x, y));
            assert_eq!(
                a == BACKGROUND,
                b == BACKGROUND,
                "coverage differs at ({x}, {y})"
            );
            if a == BACKGROUND {
                continue;
            }
            let d = (luminance(a) - luminance(b)).abs();
            total += d;
            worst = worst.max(d);
            count += 1;
        }
    }
    let mean = total / count as f32;
    assert!(count > 10_000, "{count} pixels compared");
    assert!(
        mean < 1.0 && worst < 8.0,
        "mean luminance difference {mean:.2} (worst {worst:.1})"
    );
}
