//! What the pipeline leaves behind: `results.mcap` for Foxglove and the
//! results folder ([`results`]), floor maps ([`floors`]), pictures
//! ([`draw`]), how a stairway is drawn for a robot ([`drawing`]), and the
//! simulator's recordings ([`sim_recording`]).

pub mod draw;
pub mod drawing;
pub mod floors;
pub mod results;
pub mod sim_recording;
