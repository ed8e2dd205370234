//! The LfGP play environment (under construction).
