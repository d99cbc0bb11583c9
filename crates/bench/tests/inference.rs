//! The inference benchmark on a small grid: it runs, checks the fast paths against candle
//! within the parity tests' bound, reports what it skipped, and sums the pipeline.

use hava_bench::mesh::Template;

#[test]
fn benchmark_runs_and_checks_itself() {
    let mut opts = hava_bench::inference::BenchOptions::standard().unwrap();
    opts.torch = false;
    opts.seconds = vec![0.05, 0.1];
    opts.candle_frames = 2;
    opts.meshes = vec![("small".into(), Template::grid(120).unwrap())];
    // The encoder costs seconds; its absence must be reported, not fatal.
    opts.whisper_cache_dir = None;
    let report = hava_bench::inference::run(&opts).unwrap();
    let m = &report.meshes[0];
    assert!(report.gemm_gflops.is_finite() && report.gemm_gflops > 0.0);
    assert!(
        m.max_abs_diff_vs_candle <= 1e-4,
        "{}",
        m.max_abs_diff_vs_candle
    );
    assert!(m.fast_rtf > 0.0 && m.candle_rtf > 0.0 && m.graph_conv_gflops > 0.0);
    assert_eq!(m.scaling.len(), 2);
    assert_eq!(m.scaling[0].workspace_bytes, m.scaling[1].workspace_bytes);
    assert!(m.torch.is_err());
    let s2 = &report.speech.stage2;
    assert!(
        s2.max_abs_diff_vs_candle <= 1e-4,
        "{}",
        s2.max_abs_diff_vs_candle
    );
    assert!(s2.fast_rtf > 0.0 && s2.candle_rtf > 0.0 && s2.gflops > 0.0);
    assert!(report.speech.whisper.is_err());
    let p = &m.pipeline;
    assert!(!p.includes_whisper);
    let parts = p.features_rtf + p.stage1_rtf + p.stage2_rtf + p.pose_rtf + p.export_rtf;
    assert!((p.end_to_end_rtf - parts).abs() <= 1e-12 * parts.max(1.0));
    assert!(p.pose_rtf > 0.0 && p.export_rtf > 0.0 && p.features_rtf > 0.0);
    assert!((p.frames_per_second * p.end_to_end_rtf - opts.fps as f64).abs() < 1e-6);
    let text = report.to_string();
    assert!(text.contains("GraphConv layers"), "{text}");
    assert!(
        text.contains("stage 2 (PsM)") && text.contains("end to end"),
        "{text}"
    );
}
