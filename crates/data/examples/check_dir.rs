//! Prints `check`'s report for a folder: `cargo run -p hava-data --example check_dir DIR [--json]`.

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(dir) = args.next() else {
        eprintln!("usage: check_dir DIR [--json]");
        std::process::exit(2);
    };
    let report = hava_data::check(&dir);
    if args.next().as_deref() == Some("--json") {
        println!("{}", report.to_json());
    } else {
        println!("{report}");
    }
    std::process::exit(if report.is_ok() { 0 } else { 1 });
}
