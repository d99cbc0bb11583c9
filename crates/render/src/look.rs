//! How a blendshape head is painted in previews: one base colour per vertex from its
//! materials (skin, sclera, iris with a pupil, teeth, gums and tongue, lashes), with the
//! lips tinted so a viewer can read the mouth's shapes. ICT-FaceKit's own material
//! colours are grey placeholders for its Unreal shaders, so the palette is hava's.

use hava_mesh::BlendshapeHead;

use crate::raster::{dot, normalise, sub};

const SKIN: [u8; 3] = [222, 172, 148];
const LIPS: [u8; 3] = [190, 108, 104];
const SCLERA: [u8; 3] = [236, 232, 226];
const IRIS: [u8; 3] = [92, 112, 128];
const PUPIL: [u8; 3] = [16, 14, 14];
const TEETH: [u8; 3] = [236, 230, 214];
const GUMS_AND_TONGUE: [u8; 3] = [176, 78, 84];
const LASHES: [u8; 3] = [42, 32, 28];
/// ICT paints its mouth and eye sockets with the back of the head's skin material.
const MOUTH_INSIDE: [u8; 3] = [104, 44, 48];
const EYE_SOCKET: [u8; 3] = [190, 122, 116];

/// The palette colour of the material called `name` (ICT-FaceKit's names), or `None`
/// for one it does not know.
fn material_colour(name: &str) -> Option<[u8; 3]> {
    let name = name.to_ascii_lowercase();
    [
        ("face", SKIN),
        ("backhead", SKIN),
        ("sclera", SCLERA),
        ("iris", IRIS),
        ("teeth", TEETH),
        ("gums", GUMS_AND_TONGUE),
        ("lashes", LASHES),
    ]
    .into_iter()
    .find(|(key, _)| name.contains(key))
    .map(|(_, colour)| colour)
}

/// One base colour per vertex of `head` (see the module docs). `lip_landmarks` are the
/// head's landmark indices (the default face's vertices) that lie on the red of the lips;
/// face vertices nearer to one of them than to any other landmark take the lip colour,
/// blended over the last millimetre at the border.
pub fn head_colours(head: &BlendshapeHead, lip_landmarks: &[usize]) -> Vec<[u8; 3]> {
    let n = head.vertex_count();
    let mut material = vec![None::<usize>; n];
    for (face, &m) in head.mesh.faces.iter().zip(&head.triangle_material) {
        for &v in face {
            material[v as usize].get_or_insert(usize::from(m));
        }
    }
    let mut colours: Vec<[u8; 3]> = material
        .iter()
        .map(|m| {
            m.and_then(|m| head.materials.get(m)).map_or(SKIN, |m| {
                material_colour(&m.name).unwrap_or(m.colour.map(|c| (c * 255.0).round() as u8))
            })
        })
        .collect();
    for (part, colour) in [
        ("mouth_socket", MOUTH_INSIDE),
        ("eye_socket_left", EYE_SOCKET),
        ("eye_socket_right", EYE_SOCKET),
    ] {
        if let Some(range) = head.part(part) {
            for i in range {
                colours[i as usize] = colour;
            }
        }
    }
    paint_eyes(head, &mut colours);
    paint_lips(head, lip_landmarks, &mut colours);
    colours
}

/// Paints the iris and pupil onto each eyeball. ICT's sclera is a whole sphere whose
/// cornea bulges over the iris disc (transparent in its Unreal shading), so the colours go
/// by the angle from the eye's axis, through the eyeball's centre and the cornea's apex,
/// onto every vertex of the eyeball: the iris disc spans 22.5 degrees and its pupil 9
/// (measured on the asset's iris mesh, whose front surface ends there).
fn paint_eyes(head: &BlendshapeHead, colours: &mut [[u8; 3]]) {
    const IRIS_DEG: f32 = 22.5;
    const PUPIL_DEG: f32 = 9.0;
    const EDGE_DEG: f32 = 1.5;
    let v = &head.mesh.vertices;
    for side in ["left", "right"] {
        let Some(eyeball) = head.part(&format!("eyeball_{side}")) else {
            continue;
        };
        let ids: Vec<usize> = eyeball.map(|i| i as usize).collect();
        if ids.is_empty() {
            continue;
        }
        let mut centre = [0.0f32; 3];
        for &i in &ids {
            for k in 0..3 {
                centre[k] += v[i][k] / ids.len() as f32;
            }
        }
        // The cornea's apex: the eyeball's most forward point (+z faces the viewer).
        let apex = ids
            .iter()
            .map(|&i| v[i])
            .fold(centre, |a, p| if p[2] > a[2] { p } else { a });
        let axis = normalise(sub(apex, centre));
        for &i in &ids {
            let d = normalise(sub(v[i], centre));
            let angle = dot(d, axis).clamp(-1.0, 1.0).acos().to_degrees();
            let pupil = ((PUPIL_DEG + EDGE_DEG / 2.0 - angle) / EDGE_DEG).clamp(0.0, 1.0);
            let iris = ((IRIS_DEG + EDGE_DEG / 2.0 - angle) / EDGE_DEG).clamp(0.0, 1.0);
            let c = &mut colours[i];
            *c = mix(mix(*c, IRIS, iris), PUPIL, pupil);
        }
    }
}

/// `a` blended toward `b` by `t` in `[0, 1]`.
fn mix(a: [u8; 3], b: [u8; 3], t: f32) -> [u8; 3] {
    [0, 1, 2].map(|k| (f32::from(a[k]) * (1.0 - t) + f32::from(b[k]) * t).round() as u8)
}

/// Tints the face's lip vertices (see [`head_colours`]).
fn paint_lips(head: &BlendshapeHead, lip_landmarks: &[usize], colours: &mut [[u8; 3]]) {
    let Some(face) = head.part("face") else {
        return;
    };
    let points = head.landmarks(&head.mesh.vertices);
    let is_lip: Vec<bool> = (0..points.len())
        .map(|i| lip_landmarks.contains(&i))
        .collect();
    if !is_lip.iter().any(|&l| l) {
        return;
    }
    for i in face {
        let p = head.mesh.vertices[i as usize];
        let (mut lip, mut other) = (f32::INFINITY, f32::INFINITY);
        for (q, &on_lip) in points.iter().zip(&is_lip) {
            let d = sub(p, *q);
            let d = dot(d, d).sqrt();
            if on_lip {
                lip = lip.min(d);
            } else {
                other = other.min(d);
            }
        }
        // Metres: the blend spans 1 mm either side of the Voronoi border.
        let t = ((other - lip) / 0.002 + 0.5).clamp(0.0, 1.0);
        let c = &mut colours[i as usize];
        *c = mix(*c, LIPS, t);
    }
}
