//! gaitcast browser dashboard.
