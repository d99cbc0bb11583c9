//! The preview palette of the ICT head (assets/ict): eyes get an iris and a pupil where
//! the cornea is, the lips their tint, the skin stays skin.

use std::path::PathBuf;

use hava_mesh::BlendshapeHead;
use hava_render::head_colours;

fn head() -> BlendshapeHead {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/ict");
    BlendshapeHead::load(&dir).expect("assets/ict loads")
}

fn nearest(head: &BlendshapeHead, range: std::ops::RangeInclusive<u32>, p: [f32; 3]) -> usize {
    range
        .map(|i| i as usize)
        .min_by(|&a, &b| {
            let d = |i: usize| -> f32 {
                (0..3)
                    .map(|k| (head.mesh.vertices[i][k] - p[k]).powi(2))
                    .sum()
            };
            d(a).total_cmp(&d(b))
        })
        .unwrap()
}

fn reddish(c: [u8; 3]) -> bool {
    i32::from(c[0]) - i32::from(c[1]) > 60
}

#[test]
fn eyes_lips_and_skin_take_their_colours() {
    let head = head();
    // The upper and lower inner-lip midline vertices of the default face.
    let colours = head_colours(&head, &[13, 14]);
    assert_eq!(colours.len(), head.vertex_count());
    let v = &head.mesh.vertices;
    for side in ["left", "right"] {
        let ball = head.part(&format!("eyeball_{side}")).unwrap();
        // The most forward point of the eyeball is the pupil's centre: dark.
        let apex = ball
            .clone()
            .map(|i| i as usize)
            .max_by(|&a, &b| v[a][2].total_cmp(&v[b][2]))
            .unwrap();
        assert!(
            colours[apex].iter().all(|&c| c < 40),
            "{side} pupil {:?}",
            colours[apex]
        );
        // The side of the eyeball (its lowest x for one eye, highest for the other) is white.
        let outer = ball
            .map(|i| i as usize)
            .max_by(|&a, &b| {
                let s = |i: usize| if side == "left" { v[i][0] } else { -v[i][0] };
                s(a).total_cmp(&s(b))
            })
            .unwrap();
        assert!(
            colours[outer].iter().all(|&c| c > 200),
            "{side} sclera {:?}",
            colours[outer]
        );
    }
    let face = head.part("face").unwrap();
    let landmarks = head.landmarks(v);
    let lip = nearest(&head, face.clone(), landmarks[13]);
    assert!(reddish(colours[lip]), "lip {:?}", colours[lip]);
    // The forehead (the default face's vertex 10, its top) and the nose tip (1) are skin.
    for landmark in [10, 1] {
        let skin = nearest(&head, face.clone(), landmarks[landmark]);
        assert!(
            !reddish(colours[skin]),
            "landmark {landmark}: {:?}",
            colours[skin]
        );
    }
    let teeth = head.part("teeth").unwrap();
    let tooth = colours[*teeth.start() as usize];
    assert!(tooth.iter().all(|&c| c > 200), "teeth {tooth:?}");
}
