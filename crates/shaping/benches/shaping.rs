//! Batched oracle + vector-field reward throughput (issue 2): transitions per second.
fn main() {}
