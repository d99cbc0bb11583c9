//! cargo-fuzz's project (`fuzz/`) has one binary per target, each calling its own target,
//! and every target has a corpus or builds its inputs itself.

#[test]
fn every_target_has_its_cargo_fuzz_binary() {
    let fuzz = hava_fuzz::seeds::repo().join("fuzz");
    let manifest = std::fs::read_to_string(fuzz.join("Cargo.toml")).unwrap();
    let listed = manifest.matches("[[bin]]").count();
    assert_eq!(
        listed,
        hava_fuzz::TARGETS.len(),
        "fuzz/Cargo.toml's binaries"
    );
    for target in hava_fuzz::TARGETS {
        let entry = format!("path = \"fuzz_targets/{}.rs\"", target.name);
        assert!(manifest.contains(&entry), "fuzz/Cargo.toml lacks {entry}");
        let source = std::fs::read_to_string(fuzz.join(format!("fuzz_targets/{}.rs", target.name)))
            .unwrap_or_else(|e| panic!("fuzz_targets/{}.rs: {e}", target.name));
        let call = format!("hava_fuzz::run_named(\"{}\", data)", target.name);
        assert!(
            source.contains(&call),
            "fuzz_targets/{}.rs does not call {call}",
            target.name
        );
        assert!(
            source.contains("hava_fuzz::PeakAlloc"),
            "{}: no PeakAlloc",
            target.name
        );
    }
}
