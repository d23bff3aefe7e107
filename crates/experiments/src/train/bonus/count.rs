//! The pseudo-count bonus `scale / √N(s′)`.

/// Counts each visit to its cell (`cells`, one per position) in `visits` and adds
/// `scale / √N` to its reward.
pub(super) fn add(scale: f32, visits: &mut [u32], cells: &[usize], rewards: &mut [f32]) {
    for (r, &c) in rewards.iter_mut().zip(cells) {
        let v = &mut visits[c];
        *v += 1;
        *r += scale / (*v as f32).sqrt();
    }
}

#[cfg(test)]
mod tests {
    use super::super::BonusConfig;

    #[test]
    fn the_count_bonus_falls_as_one_over_the_root_of_the_visits_of_its_cell() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let bonus = BonusConfig::Count { cells: 4, scale: 0.5 }.build(&oracle).unwrap();
        let mut state = bonus.state(0);
        // Three visits to the cell of (0.1, 0.1), one to (0.9, 0.6), in order.
        let next = [0.1, 0.1, 0.12, 0.2, 0.9, 0.6, 0.05, 0.24];
        let mut rewards = [1.0; 4];
        bonus.add(&mut state, &next, 2, &mut rewards);
        let expected = [1.0 + 0.5, 1.0 + 0.5 / 2f32.sqrt(), 1.0 + 0.5, 1.0 + 0.5 / 3f32.sqrt()];
        for (r, e) in rewards.iter().zip(expected) {
            assert!((r - e).abs() < 1e-6, "{rewards:?}");
        }
        assert_eq!(state.visits[0], 3);
        assert_eq!(state.visits[2 * 4 + 3], 1, "(0.9, 0.6) is in column 3, row 2");
        assert_eq!(state.visits.iter().sum::<u32>(), 4);
        // The box's edge belongs to the last cell; other observation entries are ignored.
        let mut r = [0.0];
        bonus.add(&mut state, &[1.0, 1.0, 0.7], 3, &mut r);
        assert_eq!(state.visits[15], 1);
        // No bonus changes nothing.
        let none = BonusConfig::None.build(&oracle).unwrap();
        let mut r = [2.0];
        none.add(&mut none.state(0), &[0.5, 0.5], 2, &mut r);
        assert_eq!(r, [2.0]);
    }
}
