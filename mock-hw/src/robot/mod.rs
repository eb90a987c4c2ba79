//! The Fanuc R-J3iB robot emulator (issue 4).
