//! The training-step benchmark on a small grid: it runs, the fused and composite gradients
//! agree, and the skipped twin is reported.

use hava_bench::mesh::Template;

#[test]
fn the_training_step_benchmark_runs_and_checks_itself() {
    let mut opts = hava_bench::train_step::TrainStepOptions::standard().unwrap();
    opts.template = Template::grid(120).unwrap();
    opts.frames = 2;
    opts.runs = 1;
    opts.torch = false;
    let report = hava_bench::train_step::run(&opts).unwrap();
    assert_eq!((report.vertices, report.frames), (120, 2));
    assert!(report.fused > std::time::Duration::ZERO);
    assert!(report.composite > std::time::Duration::ZERO);
    assert!(
        report.gradient_max_rel_diff < 1e-3,
        "fused and composite gradients differ by {}",
        report.gradient_max_rel_diff
    );
    assert!(report.torch.is_err(), "the twin was not asked for");
    let text = report.to_string();
    assert!(
        text.contains("fused FsM op") && text.contains("skipped"),
        "{text}"
    );
}
