//! The ARKit-52 blendshape names and how a blendshape head's shapes map onto them.

/// Apple's ARKit face blendshapes, in `ARFaceAnchor.BlendShapeLocation` order (the order
/// Unreal's Live Link Face uses for its CSV columns and UDP packets).
pub const ARKIT_NAMES: [&str; 52] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawLeft",
    "jawRight",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthLeft",
    "mouthRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

pub const ARKIT_COUNT: usize = ARKIT_NAMES.len();

/// The index of an ARKit name (exact, camelCase).
pub fn arkit_index(name: &str) -> Option<usize> {
    ARKIT_NAMES.iter().position(|n| *n == name)
}

/// The PascalCase spelling Live Link Face's CSV header uses (`EyeBlinkLeft`).
pub fn pascal_case(name: &str) -> String {
    let mut chars = name.chars();
    match chars.next() {
        Some(first) => first.to_uppercase().chain(chars).collect(),
        None => String::new(),
    }
}

/// The head shapes that make up the ARKit shape `arkit`, given the head's shape names:
/// the same name; else, for a `...Left`/`...Right` name, ICT's `..._L`/`..._R`; else both
/// halves of a shape the head splits (ICT's `browInnerUp_L` + `_R`, `cheekPuff_L` + `_R`).
/// Empty when the head lacks it (ICT has no `tongueOut`).
pub fn head_shapes_for(arkit: &str, head_names: &[&str]) -> Vec<usize> {
    let find = |n: &str| head_names.iter().position(|h| *h == n);
    if let Some(i) = find(arkit) {
        return vec![i];
    }
    for (suffix, side) in [("Left", "_L"), ("Right", "_R")] {
        if let Some(stem) = arkit.strip_suffix(suffix) {
            return find(&format!("{stem}{side}")).into_iter().collect();
        }
    }
    match (find(&format!("{arkit}_L")), find(&format!("{arkit}_R"))) {
        (Some(l), Some(r)) => vec![l, r],
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_fifty_two() {
        let mut sorted = ARKIT_NAMES.to_vec();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 52);
        assert_eq!(arkit_index("jawOpen"), Some(17));
        assert_eq!(arkit_index("tongueOut"), Some(51));
        assert_eq!(pascal_case("mouthSmileLeft"), "MouthSmileLeft");
    }

    #[test]
    fn ict_names_map_onto_arkit() {
        let ict = [
            "browInnerUp_L",
            "browInnerUp_R",
            "jawLeft",
            "mouthSmile_L",
            "jawOpen",
        ];
        assert_eq!(head_shapes_for("browInnerUp", &ict), vec![0, 1]);
        assert_eq!(head_shapes_for("jawLeft", &ict), vec![2]);
        assert_eq!(head_shapes_for("mouthSmileLeft", &ict), vec![3]);
        assert_eq!(
            head_shapes_for("mouthSmileRight", &ict),
            Vec::<usize>::new()
        );
        assert_eq!(head_shapes_for("jawOpen", &ict), vec![4]);
        assert!(head_shapes_for("tongueOut", &ict).is_empty());
    }
}
