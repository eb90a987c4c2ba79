//! The ATI Net F/T box emulator (issue 3).
