//! Offline evaluation of the method on recordings.
