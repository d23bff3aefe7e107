//! The comparison of designs (`frontier-compare`) on hand-set seeds whose
//! answers are known: the interquartile mean and its interval in the table, the
//! gate of the headline comparison, unfinished runs named, and the three
//! figures drawn at their sizes.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use experiments::output::compare::{self, Source};
use experiments::run::run_to_dir;
use metrics::Scenario;
use serde_json::Value;

mod common;

/// A copy of the finished run `run` as `<runs>/pure-exploration/<design>/seed-<seed>`,
/// its simulator coverage and unsafe rate set to the given values.
fn seed_like(run: &Path, runs: &Path, design: &str, seed: u64, coverage: f64, unsafe_rate: f64) {
    let dir = runs.join("pure-exploration").join(design).join(format!("seed-{seed}"));
    common::copy_dir(run, &dir);
    let path = dir.join("summary.json");
    let mut summary: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    summary["simulator"]["coverage"] = coverage.into();
    summary["simulator"]["unsafe_rate"] = unsafe_rate.into();
    std::fs::write(&path, serde_json::to_vec_pretty(&summary).unwrap()).unwrap();
}

fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let info = decoder.read_info().unwrap();
    (info.info().width, info.info().height)
}

#[test]
fn the_comparison_gives_each_design_its_iqm_and_gates_the_headline() {
    let tmp = tempfile::tempdir().unwrap();
    let never = AtomicBool::new(false);
    let quiet = |_: &str| {};
    let options = common::options("compare", &never, &quiet, false);
    let run = tmp.path().join("one");
    run_to_dir(&common::tiny("vector_field", false), &run, &options).unwrap();
    let runs = tmp.path().join("runs");
    // The vector field: IQM of 0.1, 0.2, 0.3, 0.4 is the mean of 0.2 and 0.3.
    for (seed, c) in [(0, 0.1), (1, 0.2), (2, 0.3), (3, 0.4)] {
        seed_like(&run, &runs, "vector-field", seed, c, 0.01);
    }
    // A baseline with more coverage, but unsafe: it misses the gate.
    for seed in 0..3 {
        seed_like(&run, &runs, "state-intrinsic", seed, 0.9, 0.2);
    }
    // A safe baseline with less coverage, and one seed that never finished.
    for (seed, c) in [(0, 0.02), (1, 0.04), (2, 0.06)] {
        seed_like(&run, &runs, "count", seed, c, 0.0);
    }
    std::fs::create_dir_all(runs.join("pure-exploration/count/seed-7")).unwrap();
    // A design none of whose seeds has finished.
    std::fs::create_dir_all(runs.join("pure-exploration/apt/seed-0")).unwrap();

    let designs =
        compare::load(&[Source { label: String::new(), dir: runs.clone() }], Scenario::PureExploration).unwrap();
    let names: Vec<&str> = designs.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(names, ["vector-field", "state-intrinsic", "apt", "count"], "the results tables' order");
    let coverage = designs[0].interval(&metrics::table::COVERAGE).unwrap();
    assert!((coverage.estimate - 0.25).abs() < 1e-12, "{coverage:?}");
    assert!(coverage.lo >= 0.1 && coverage.hi <= 0.4 && coverage.lo < 0.25 && coverage.hi > 0.25, "{coverage:?}");
    assert_eq!(designs[3].seeds.len(), 3);
    assert_eq!(designs[3].unfinished.len(), 1);

    let table = compare::table(&designs, Scenario::PureExploration);
    assert!(table.contains("| vector-field | 4 (0–3) | 0.25 ["), "{table}");
    assert!(table.contains("| count | 3 (0–2) | 0.04 ["), "{table}");
    assert!(table.contains("Not finished, left out: count (1 run(s))"), "{table}");
    assert!(!table.contains("| apt |"), "a design without a finished seed has no row: {table}");
    assert!(table.contains("Not finished, left out: apt (1 run(s))"), "{table}");
    assert!(table.contains("| mean \\|v_t\\| |"), "a `|` in a label is escaped: {table}");
    assert!(table.contains("state-intrinsic 0.90 [0.90, 0.90]: misses the gate"), "{table}");
    assert!(table.contains("count 0.04 [0.02, 0.06]: below it, intervals apart"), "{table}");

    // A label goes before each design's name.
    let labelled =
        compare::load(&[Source { label: "u_mid-0.3".into(), dir: runs.clone() }], Scenario::PureExploration).unwrap();
    assert_eq!(labelled[0].name, "u_mid-0.3/vector-field");
    // Labelled runs (an ablation sweep's overlays) are compared with the default's.
    let ablations = compare::load(
        &[
            Source { label: "default".into(), dir: runs.clone() },
            Source { label: "u_mid-0.3".into(), dir: runs.clone() },
        ],
        Scenario::PureExploration,
    )
    .unwrap();
    let table = compare::table(&ablations, Scenario::PureExploration);
    assert!(table.contains("unsafe IQM ≤ 0.05): the default vector field 0.25 ["), "{table}");
    assert!(table.contains("u_mid-0.3/vector-field 0.25 ["), "{table}");
    assert!(table.contains("u_mid-0.3/count 0.04 [0.02, 0.06]: below it, intervals apart"), "{table}");
    assert!(!table.contains("default/vector-field 0.25"), "the reference is not compared with itself: {table}");
    let unlabelled_only =
        compare::load(&[Source { label: "x".into(), dir: runs.clone() }], Scenario::PureExploration).unwrap();
    let table = compare::table(&unlabelled_only, Scenario::PureExploration);
    assert!(table.contains("No finished run of `vector-field` or `default/vector-field`"), "{table}");

    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    compare::intervals_figure(&out.join("intervals.png"), &designs, Scenario::PureExploration).unwrap();
    compare::curves_figure(&out.join("curves.png"), &designs, Scenario::PureExploration).unwrap();
    assert!(compare::visitation_figure(&out.join("visitation.png"), &designs).unwrap().is_empty());
    let (w, h) = png_size(&out.join("intervals.png"));
    assert_eq!(w, 4 * 380 + 170, "one panel per metric after the names");
    assert!(h > 100);
    // A long name widens the names' column instead of running under the first panel.
    let mut long = designs.clone();
    long[0].name = "u_mid-0.3/potential-difference/vector-field".into();
    compare::intervals_figure(&out.join("long.png"), &long, Scenario::PureExploration).unwrap();
    let (w, _) = png_size(&out.join("long.png"));
    assert!(w > 4 * 380 + 170 + 100, "the names' column is {} px", w - 4 * 380);
    assert_eq!(png_size(&out.join("curves.png")), (4 * 440, 380 + 12 + 22), "three designs: one legend row");
    compare::curves_figure(&out.join("curves-6.png"), &ablations, Scenario::PureExploration).unwrap();
    assert_eq!(png_size(&out.join("curves-6.png")), (4 * 440, 380 + 12 + 2 * 22), "six designs: two legend rows");
    assert_eq!(png_size(&out.join("visitation.png")), (3 * 420, 420), "three finished designs in a row");
    // A design whose first seed kept only its summary is left out, and named.
    std::fs::remove_file(runs.join("pure-exploration/count/seed-0/eval/trajectories.csv")).unwrap();
    let designs = compare::load(&[Source { label: String::new(), dir: runs }], Scenario::PureExploration).unwrap();
    let left_out = compare::visitation_figure(&out.join("visitation.png"), &designs).unwrap();
    assert_eq!(left_out, ["count"]);
    assert_eq!(png_size(&out.join("visitation.png")), (2 * 420, 420));
}

#[test]
fn bad_arguments_are_refused_naming_them_before_any_output() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(empty.join("pure-exploration")).unwrap();
    let missing = tmp.path().join("missing");
    let cases: [(Vec<String>, &str); 4] = [
        (vec!["pure-exploration".into(), missing.display().to_string()], "is not a folder"),
        (vec!["pure-exploration".into(), format!("a/b={}", empty.display())], "may not contain `/`"),
        (vec!["pure-exploration".into(), empty.display().to_string()], "no finished pure-exploration run"),
        (vec!["pure-exploraton".into(), empty.display().to_string()], "pure-exploraton"),
    ];
    for (args, expected) in cases {
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-compare"))
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{args:?} was accepted");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: nothing is written before the arguments are checked");
    }
}
