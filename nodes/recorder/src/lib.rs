//! MCAP bags.
