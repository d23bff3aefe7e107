//! Every published run's `summary.json` (under `docs/results/`) reads as the typed
//! run summary the run writes today, and writes back as the same numbers.

use std::path::{Path, PathBuf};

use metrics::SummaryFile;

fn summaries(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            summaries(&path, out);
        } else if path.file_name().is_some_and(|n| n == "summary.json") {
            out.push(path);
        }
    }
}

#[test]
fn every_published_summary_loads_and_writes_back_the_same_numbers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
    let mut files = Vec::new();
    summaries(&root, &mut files);
    let (mut runs, mut surfaces) = (0, 0);
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        if value.get("rounds").is_some() {
            // A frontier loop's summary, which has its own format.
            continue;
        }
        if value.get("deployments").is_some() {
            // A surface run's, typed in `metrics::surface`.
            let summary: metrics::surface::SurfaceRunSummary =
                serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let again: serde_json::Value = serde_json::from_str(&serde_json::to_string(&summary).unwrap()).unwrap();
            assert_eq!(again, value, "{}", path.display());
            surfaces += 1;
            continue;
        }
        let file = SummaryFile::read(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(file.finished().is_some(), "{}: a published run is finished", path.display());
        let again: serde_json::Value = serde_json::from_str(&file.to_json()).unwrap();
        assert_eq!(again, value, "{}", path.display());
        runs += 1;
    }
    assert!(runs >= 150, "only {runs} published runs found under {}", root.display());
    assert!(surfaces >= 4, "only {surfaces} published surface runs found under {}", root.display());
}
