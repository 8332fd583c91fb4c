//! Device protocol, serial readers, clock sync and the gait emulator.
