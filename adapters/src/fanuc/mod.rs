//! Fanuc R-J3iB: simple_message over TCP and RS-232 (issue 4).
