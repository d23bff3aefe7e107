//! The transition dataset: its file reads back exactly what was written, bad files
//! are refused naming the line and column, saving replaces a file only whole, and
//! a batch's steps are recorded as they happened.

use std::io::Cursor;

use boxworld::{Batch, BoxWorldConfig, DatasetError, Transitions};
use oracle::OracleConfig;
use proptest::prelude::*;
use shaping::ShapingConfig;

fn parse(text: &str) -> Result<Transitions, DatasetError> {
    Transitions::read_csv(Cursor::new(text), "data.csv")
}

proptest! {
    #[test]
    fn a_written_file_reads_back_the_same_numbers(
        d in 1_usize..4,
        rows in prop::collection::vec(prop::collection::vec(any::<f32>().prop_filter("finite", |x| x.is_finite()), 9), 0..20),
    ) {
        let mut data = Transitions::new(d);
        for r in &rows {
            data.push_batch(&r[..d], &r[3..3 + d], &r[6..6 + d]).unwrap();
        }
        let mut bytes = Vec::new();
        data.write_csv(&mut bytes).unwrap();
        let back = parse(std::str::from_utf8(&bytes).unwrap()).unwrap();
        prop_assert_eq!(back.dim(), d);
        prop_assert_eq!(back, data);
    }
}

#[test]
fn the_format_is_a_header_and_one_line_per_transition() {
    let mut data = Transitions::new(2);
    data.push_batch(&[0.1, 0.12], &[0.05, -0.02], &[0.1503, 0.0991]).unwrap();
    let mut bytes = Vec::new();
    data.write_csv(&mut bytes).unwrap();
    assert_eq!(String::from_utf8(bytes).unwrap(), "s0,s1,a0,a1,s0_next,s1_next\n0.1,0.12,0.05,-0.02,0.1503,0.0991\n");
    let read = parse("s0,s1,a0,a1,s0_next,s1_next\n0.1, 0.12,0.05,-0.02,0.1503,0.0991\n\n").unwrap();
    assert_eq!(read, data, "spaces around a value and blank lines are allowed");
}

#[test]
fn bad_files_are_refused_naming_the_line_and_column() {
    let cases = [
        ("", "data.csv:1: empty file"),
        ("x,y,ax,ay,x2,y2\n", "data.csv:1: the header must be"),
        ("s0,s1,a0,a1,s0_next\n", "data.csv:1: the header must be"),
        ("s0,s1,a0,a1,s0_next,s1_next\n0,0,0,0,0,0\n1,2,3\n", "data.csv:3: 3 values, expected 6"),
        ("s0,s1,a0,a1,s0_next,s1_next\n0,0,0,NaN,0,0\n", "data.csv:2: column a1: expected a finite number, got `NaN`"),
        ("s0,s1,a0,a1,s0_next,s1_next\n0,0,0,0,0,x\n", "data.csv:2: column s1_next: expected a finite number, got `x`"),
    ];
    for (text, expected) in cases {
        let e = parse(text).unwrap_err().to_string();
        assert!(e.starts_with(expected), "{text:?}: {e}");
    }
    let mut data = Transitions::new(2);
    let e = data.push_batch(&[0.0, 0.0], &[0.0], &[0.0, 0.0]).unwrap_err().to_string();
    assert!(e.contains("`a`"), "{e}");
    let e = data.push_batch(&[0.0, 0.0], &[0.0, 0.0], &[f32::INFINITY, 0.0]).unwrap_err().to_string();
    assert!(e.contains("`s_next`") && e.contains("inf"), "{e}");
    assert!(data.is_empty(), "a refused batch adds nothing");
    assert!(data.extend(&Transitions::new(3)).is_err());
    let e = Transitions::load(std::path::Path::new("/nonexistent/data.csv")).unwrap_err().to_string();
    assert!(e.starts_with("/nonexistent/data.csv:"), "{e}");
}

#[test]
fn saving_replaces_the_file_whole_and_leaves_nothing_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d0.csv");
    let mut data = Transitions::new(2);
    data.push_batch(&[0.5, 0.5], &[0.1, 0.0], &[0.6, 0.5]).unwrap();
    data.save(&path).unwrap();
    data.push_batch(&[0.6, 0.5], &[0.0, 0.1], &[0.6, 0.6]).unwrap();
    data.save(&path).unwrap();
    assert_eq!(Transitions::load(&path).unwrap(), data);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["d0.csv"]);
}

#[test]
fn a_batch_step_is_recorded_as_it_happened() {
    let oracle = OracleConfig::pure_exploration().build().unwrap();
    let reward = ShapingConfig::vector_field().build(2).unwrap();
    let mut batch = Batch::new(BoxWorldConfig::default(), oracle, reward, 4, 7).unwrap();
    let mut data = Transitions::new(2);
    let actions = [0.05_f32, 0.02, -0.01, 0.1, 0.0, 0.0, 0.1, -0.1];
    for _ in 0..3 {
        let before = batch.positions().to_vec();
        batch.step(&actions).unwrap();
        data.push_batch(&before, &actions, batch.final_obs()).unwrap();
    }
    assert_eq!(data.len(), 12);
    // The simulator's step: s' = clip(s + a + noise), the noise's deviation 0.01.
    for ((s, a), n) in data.states().iter().zip(data.actions()).zip(data.next_states()) {
        assert!((n - s - a).abs() < 0.06 || *n == 0.0 || *n == 1.0, "s {s}, a {a}, s' {n}");
    }
}

mod region_walk {
    use boxworld::{Batch, BoxWorldConfig, Dynamics, Rect, RegionWalk, TimeEmbedding};
    use glam::Vec2;
    use oracle::OracleConfig;
    use shaping::ShapingConfig;

    fn batch(seed: u64) -> Batch {
        let config = BoxWorldConfig { dynamics: Dynamics::Real, ..Default::default() };
        let oracle = OracleConfig::pure_exploration().build().unwrap();
        Batch::new(config, oracle, ShapingConfig::None.build(2).unwrap(), 16, seed).unwrap()
    }

    fn region() -> Vec<Rect> {
        vec![Rect { lo: [0.02, 0.02], hi: [0.25, 0.25] }, Rect { lo: [0.2, 0.02], hi: [0.9, 0.12] }]
    }

    #[test]
    fn the_walk_stays_in_its_region_and_is_seeded() {
        let mut walk = RegionWalk::new(region(), 0.1, 3).unwrap();
        let data = walk.collect(&mut batch(1), 200).unwrap();
        assert_eq!(data.len(), 16 * 200);
        // Every chosen step aims inside the region, or straight back into it.
        let inside = |p: &[f32]| walk.contains(Vec2::new(p[0], p[1]));
        let aimed = data
            .states()
            .chunks_exact(2)
            .zip(data.actions().chunks_exact(2))
            .filter(|(s, a)| inside(&[s[0] + a[0], s[1] + a[1]]))
            .count();
        assert!(aimed as f64 > 0.97 * data.len() as f64, "{aimed} of {} steps aimed inside", data.len());
        let ended = data.next_states().chunks_exact(2).filter(|p| inside(p)).count();
        assert!(ended as f64 > 0.9 * data.len() as f64, "{ended} of {} steps ended inside", data.len());
        // It explores the corridor, not only the start region.
        assert!(data.next_states().chunks_exact(2).any(|p| p[0] > 0.8), "the walk never reached the corridor's end");
        // The same seeds give the same data; another walk seed other data.
        let again = RegionWalk::new(region(), 0.1, 3).unwrap().collect(&mut batch(1), 200).unwrap();
        assert_eq!(again, data);
        let other = RegionWalk::new(region(), 0.1, 4).unwrap().collect(&mut batch(1), 200).unwrap();
        assert_ne!(other, data);
    }

    #[test]
    fn bad_regions_and_batches_are_refused_by_name() {
        let msg = |r: Vec<Rect>, l: f32| RegionWalk::new(r, l, 0).unwrap_err().to_string();
        assert!(msg(vec![], 0.1).contains("`region`"));
        assert!(msg(vec![Rect { lo: [0.5, 0.5], hi: [0.4, 0.9] }], 0.1).contains("`region[0]`"));
        assert!(msg(vec![Rect { lo: [0.0, 0.0], hi: [1.5, 0.5] }], 0.1).contains("`region[0]`"));
        assert!(msg(region(), 0.0).contains("`limit`"));
        let mut walk = RegionWalk::new(region(), 0.1, 0).unwrap();
        let config = BoxWorldConfig { time_embedding: TimeEmbedding::Linear, ..Default::default() };
        let oracle = OracleConfig::pure_exploration().build().unwrap();
        let mut timed = Batch::new(config, oracle, ShapingConfig::None.build(2).unwrap(), 2, 0).unwrap();
        assert!(walk.collect(&mut timed, 1).unwrap_err().to_string().contains("`time_embedding`"));
        assert!(walk.act(&[0.1, 0.1], &mut [0.0]).is_err());
    }
}
