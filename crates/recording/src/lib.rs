//! Session folders (see docs/recording-format.md).
