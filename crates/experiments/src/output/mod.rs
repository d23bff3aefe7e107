//! What a run leaves for a person to look at, and how it is written.
//!
//! - [`rundir`]: a run directory's layout and the one atomic writer every file
//!   goes through;
//! - [`scene`]: the static picture of a run (the `U` map, the level set, the band,
//!   the field, the goal), shared by both drawings;
//! - [`figures`]: the PNG figures (plotters);
//! - [`compare`]: designs compared over seeds (interquartile means with
//!   bootstrap intervals, a table and three figures);
//! - [`record`]: the Rerun recording, with the layout it opens in and the viewer it
//!   streams to.

pub mod compare;
pub mod figures;
pub mod record;
pub mod rundir;
pub mod scene;
